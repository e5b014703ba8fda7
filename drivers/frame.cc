#include "iris/drivers/frame.h"

#include <fmt/format.h>

#include <array>
#include <cstring>
#include <utility>

#include "absl/status/status.h"

namespace iris::drivers {
namespace {

struct FormatName {
  PixelFormat format;
  std::string_view name;
  int bytes_per_pixel;
};

constexpr std::array<FormatName, 10> kFormats{{
    {PixelFormat::kMono8, "mono8", 1},
    {PixelFormat::kMono16, "mono16", 2},
    {PixelFormat::kRgb8, "rgb8", 3},
    {PixelFormat::kBgr8, "bgr8", 3},
    {PixelFormat::kYuyv, "yuyv", 2},
    {PixelFormat::kMjpeg, "mjpeg", 0},
    {PixelFormat::kBayerRggb8, "bayer_rggb8", 1},
    {PixelFormat::kBayerBggr8, "bayer_bggr8", 1},
    {PixelFormat::kBayerGrbg8, "bayer_grbg8", 1},
    {PixelFormat::kBayerGbrg8, "bayer_gbrg8", 1},
}};

const FormatName& Lookup(PixelFormat format) {
  for (const auto& entry : kFormats)
    if (entry.format == format) return entry;
  return kFormats[0];
}

}  // namespace

std::string_view PixelFormatName(PixelFormat format) { return Lookup(format).name; }

absl::StatusOr<PixelFormat> ParsePixelFormat(std::string_view name) {
  for (const auto& entry : kFormats)
    if (entry.name == name) return entry.format;
  std::string known;
  for (const auto& entry : kFormats)
    known += fmt::format("{}{}", known.empty() ? "" : ", ", entry.name);
  return absl::InvalidArgumentError(
      fmt::format("unknown pixel format '{}'; expected one of {}", name, known));
}

int BytesPerPixel(PixelFormat format) { return Lookup(format).bytes_per_pixel; }

int PackedStride(PixelFormat format, int width) { return BytesPerPixel(format) * width; }

std::shared_ptr<BufferPool> BufferPool::Create(size_t max_free_buffers) {
  std::shared_ptr<BufferPool> pool(new BufferPool(max_free_buffers));
  pool->self_ = pool;
  return pool;
}

std::shared_ptr<uint8_t> BufferPool::Acquire(size_t size_bytes) {
  std::unique_ptr<std::vector<uint8_t>> buffer;
  {
    std::lock_guard lock(mutex_);
    // First fit among the idle buffers: frames of one stream share one size.
    for (auto it = free_.begin(); it != free_.end(); ++it) {
      if ((*it)->size() >= size_bytes) {
        buffer = std::move(*it);
        free_.erase(it);
        break;
      }
    }
    ++outstanding_;
  }
  if (!buffer) buffer = std::make_unique<std::vector<uint8_t>>();
  if (buffer->size() < size_bytes) buffer->resize(size_bytes);
  std::vector<uint8_t>* raw = buffer.release();
  std::weak_ptr<BufferPool> weak_pool = self_;
  return std::shared_ptr<uint8_t>(raw->data(), [raw, weak_pool](uint8_t*) {
    if (auto pool = weak_pool.lock()) {
      pool->Release(raw);
    } else {
      delete raw;
    }
  });
}

void BufferPool::Release(std::vector<uint8_t>* buffer) {
  std::unique_ptr<std::vector<uint8_t>> owned(buffer);
  std::lock_guard lock(mutex_);
  --outstanding_;
  if (free_.size() < max_free_) free_.push_back(std::move(owned));
}

size_t BufferPool::OutstandingBuffers() const {
  std::lock_guard lock(mutex_);
  return outstanding_;
}

size_t BufferPool::FreeBuffers() const {
  std::lock_guard lock(mutex_);
  return free_.size();
}

absl::StatusOr<Frame> Frame::FromBytes(int width, int height, PixelFormat format,
                                       std::span<const uint8_t> bytes, int stride,
                                       BufferPool* pool) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("frame size must be positive, got {}x{}", width, height));
  }
  Frame frame;
  frame.width = width;
  frame.height = height;
  frame.format = format;
  if (format == PixelFormat::kMjpeg) {
    frame.stride = 0;
    frame.size_bytes = bytes.size();
  } else {
    frame.stride = stride > 0 ? stride : PackedStride(format, width);
    if (frame.stride < PackedStride(format, width)) {
      return absl::InvalidArgumentError(fmt::format("stride {} is less than a {} row of {} pixels",
                                                    frame.stride, PixelFormatName(format), width));
    }
    frame.size_bytes = size_t(frame.stride) * size_t(height);
    if (bytes.size() < frame.size_bytes) {
      return absl::InvalidArgumentError(fmt::format("a {}x{} {} frame needs {} bytes, got {}",
                                                    width, height, PixelFormatName(format),
                                                    frame.size_bytes, bytes.size()));
    }
  }
  std::shared_ptr<uint8_t> buffer;
  if (pool != nullptr) {
    buffer = pool->Acquire(frame.size_bytes);
  } else {
    buffer =
        std::shared_ptr<uint8_t>(new uint8_t[frame.size_bytes], std::default_delete<uint8_t[]>());
  }
  if (frame.size_bytes > 0) std::memcpy(buffer.get(), bytes.data(), frame.size_bytes);
  frame.data = std::move(buffer);
  frame.host_timestamp_ns = MonotonicNowNs();
  return frame;
}

}  // namespace iris::drivers
