// Frames and their pixel buffers.
//
// A Frame is a cheap handle: copying it shares the pixels (reference
// counted), so one grabbed frame can go to many consumers without a copy.
// Pixels are immutable once a frame is handed out.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/clock.h"

namespace iris::drivers {

enum class PixelFormat {
  kMono8,
  kMono16,  // little-endian, value in the low bits
  kRgb8,
  kBgr8,
  kYuyv,   // YUV 4:2:2, Y0 U Y1 V
  kMjpeg,  // one JPEG image; `size_bytes` varies per frame
  kBayerRggb8,
  kBayerBggr8,
  kBayerGrbg8,
  kBayerGbrg8,
};

inline constexpr PixelFormat kAllPixelFormats[] = {
    PixelFormat::kMono8,      PixelFormat::kMono16,     PixelFormat::kRgb8,
    PixelFormat::kBgr8,       PixelFormat::kYuyv,       PixelFormat::kMjpeg,
    PixelFormat::kBayerRggb8, PixelFormat::kBayerBggr8, PixelFormat::kBayerGrbg8,
    PixelFormat::kBayerGbrg8,
};

// "mono8", "mono16", "rgb8", "bgr8", "yuyv", "mjpeg", "bayer_rggb8", ...
std::string_view PixelFormatName(PixelFormat format);
absl::StatusOr<PixelFormat> ParsePixelFormat(std::string_view name);
// Bytes per pixel of a packed format; 0 for MJPEG (compressed).
int BytesPerPixel(PixelFormat format);
// Row stride without padding for `width` pixels; 0 for MJPEG.
int PackedStride(PixelFormat format, int width);

// Recycles pixel buffers so steady streaming allocates nothing. Buffers go
// back to the pool when the last Frame holding them is destroyed; the pool
// may die first (buffers are then simply freed). Thread-safe.
class BufferPool {
 public:
  // Keeps at most `max_free_buffers` idle buffers; more are freed.
  static std::shared_ptr<BufferPool> Create(size_t max_free_buffers = 8);

  // A buffer of at least `size_bytes` bytes, contents unspecified.
  std::shared_ptr<uint8_t> Acquire(size_t size_bytes);

  // Buffers currently handed out (held by frames) and idle in the pool.
  size_t OutstandingBuffers() const;
  size_t FreeBuffers() const;

 private:
  explicit BufferPool(size_t max_free_buffers) : max_free_(max_free_buffers) {}
  void Release(std::vector<uint8_t>* buffer);

  const size_t max_free_;
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<std::vector<uint8_t>>> free_;
  size_t outstanding_ = 0;
  std::weak_ptr<BufferPool> self_;
};

struct Frame {
  int width = 0;
  int height = 0;
  int stride = 0;  // bytes per row; 0 for MJPEG
  PixelFormat format = PixelFormat::kMono8;
  size_t size_bytes = 0;
  // Shared, read-only pixels. The deleter may return the buffer to a pool or
  // requeue a driver buffer.
  std::shared_ptr<const uint8_t> data;

  uint64_t sequence = 0;            // from the device; gaps mean dropped frames
  int64_t device_timestamp_ns = 0;  // the device's clock (backend-specific epoch)
  // When the frame reached the host: CLOCK_MONOTONIC (MonotonicNowNs), or the
  // Clock the source was given (clock.h).
  int64_t host_timestamp_ns = 0;

  std::span<const uint8_t> Bytes() const { return {data.get(), size_bytes}; }
  const uint8_t* Row(int y) const { return data.get() + size_t(y) * size_t(stride); }

  // A frame of `format` whose pixels are copied from `bytes`, laid out with
  // `stride` (PackedStride when 0). Checks that `bytes` is large enough.
  static absl::StatusOr<Frame> FromBytes(int width, int height, PixelFormat format,
                                         std::span<const uint8_t> bytes, int stride = 0,
                                         BufferPool* pool = nullptr);
};

}  // namespace iris::drivers
