#include "iris/drivers/v4l2/testing/emulated_v4l2.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <set>
#include <thread>
#include <tuple>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/frame.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::drivers::v4l2 {
namespace {

constexpr size_t kPageSize = 4096;
constexpr int kFirstFd = 1000;
constexpr int kJpegQuality = 90;
constexpr double kAutoExposureUs = 10000;  // what the emulated auto exposure settles on
constexpr double kGainStepDb = 0.1;
constexpr int64_t kFocusHuntPeriodNs = 1'300'000'000;

size_t PageAlign(size_t n) { return (n + kPageSize - 1) / kPageSize * kPageSize; }

struct FourccInfo {
  uint32_t fourcc;
  int bytes_per_pixel;  // 0: compressed or planar (see SizeImage)
  std::optional<PixelFormat> format;
  const char* description;
};

constexpr FourccInfo kFourccs[] = {
    {V4L2_PIX_FMT_YUYV, 2, PixelFormat::kYuyv, "YUYV 4:2:2"},
    {V4L2_PIX_FMT_MJPEG, 0, PixelFormat::kMjpeg, "Motion-JPEG"},
    {V4L2_PIX_FMT_JPEG, 0, PixelFormat::kMjpeg, "JFIF JPEG"},
    {V4L2_PIX_FMT_GREY, 1, PixelFormat::kMono8, "8-bit Greyscale"},
    {V4L2_PIX_FMT_Y16, 2, PixelFormat::kMono16, "16-bit Greyscale"},
    {V4L2_PIX_FMT_RGB24, 3, PixelFormat::kRgb8, "24-bit RGB 8-8-8"},
    {V4L2_PIX_FMT_BGR24, 3, PixelFormat::kBgr8, "24-bit BGR 8-8-8"},
    {V4L2_PIX_FMT_SRGGB8, 1, PixelFormat::kBayerRggb8, "8-bit Bayer RGRG/GBGB"},
    {V4L2_PIX_FMT_SBGGR8, 1, PixelFormat::kBayerBggr8, "8-bit Bayer BGBG/GRGR"},
    {V4L2_PIX_FMT_SGRBG8, 1, PixelFormat::kBayerGrbg8, "8-bit Bayer GRGR/BGBG"},
    {V4L2_PIX_FMT_SGBRG8, 1, PixelFormat::kBayerGbrg8, "8-bit Bayer GBGB/RGRG"},
    {V4L2_PIX_FMT_NV12, 0, std::nullopt, "Y/UV 4:2:0"},
};

const FourccInfo* LookupFourcc(uint32_t fourcc) {
  for (const FourccInfo& info : kFourccs)
    if (info.fourcc == fourcc) return &info;
  return nullptr;
}

bool IsCompressed(uint32_t fourcc) {
  return fourcc == V4L2_PIX_FMT_MJPEG || fourcc == V4L2_PIX_FMT_JPEG;
}

template <size_t N>
void CopyString(__u8 (&out)[N], std::string_view text) {
  std::memset(out, 0, N);
  std::memcpy(out, text.data(), std::min(text.size(), N - 1));
}

int64_t NowNs() { return MonotonicNowNs(); }

timeval TimevalOf(int64_t ns) {
  timeval tv{};
  tv.tv_sec = time_t(ns / 1'000'000'000);
  tv.tv_usec = suseconds_t((ns % 1'000'000'000) / 1000);
  return tv;
}

int64_t PeriodNs(const v4l2_fract& interval) {
  if (interval.denominator == 0) return 1'000'000'000 / 30;
  return std::max<int64_t>(
      1, int64_t(interval.numerator) * 1'000'000'000 / int64_t(interval.denominator));
}

// A driver buffer's memory: page-aligned, shared with its mappings so that it
// outlives REQBUFS(0) (orphaned) and an unplug while mapped.
struct Memory {
  explicit Memory(size_t size)
      : length(PageAlign(size)),
        data(static_cast<uint8_t*>(std::aligned_alloc(kPageSize, length))) {
    std::memset(data, 0, length);
  }
  ~Memory() { std::free(data); }
  Memory(const Memory&) = delete;
  Memory& operator=(const Memory&) = delete;

  const size_t length;
  uint8_t* const data;
};

enum class BufferState { kDequeued, kQueued, kFilling, kDone };

struct Buffer {
  std::shared_ptr<Memory> memory;
  uint32_t offset = 0;
  uint32_t length = 0;  // the plane's size (sizeimage at REQBUFS)
  BufferState state = BufferState::kDequeued;
  uint32_t bytesused = 0;
  uint32_t sequence = 0;
  uint32_t flags = 0;  // V4L2_BUF_FLAG_ERROR
  int64_t timestamp_ns = 0;
};

struct File;

struct Device {
  EmulatedDeviceSpec spec;
  std::shared_ptr<const sim::SimScene> scene;  // immutable; null for a metadata node
  bool unplugged = false;

  uint32_t fourcc = 0;
  int width = 0;
  int height = 0;
  uint32_t bytesperline = 0;
  uint32_t sizeimage = 0;
  v4l2_fract interval{1, 30};
  std::map<uint32_t, int32_t> controls;
  int64_t focus_hunt_origin_ns = 0;

  std::vector<Buffer> buffers;
  std::deque<uint32_t> queued;  // oldest first
  std::deque<uint32_t> done;
  const File* owner = nullptr;
  bool streaming = false;
  uint64_t generation = 0;  // changes at every STREAMON and STREAMOFF
  uint32_t next_sequence = 0;
  int64_t next_due_ns = 0;
  std::thread producer;
  std::map<std::pair<int, int>, std::shared_ptr<const sim::Renderer>> renderers;
  uint64_t captured = 0;
  uint64_t dropped = 0;

  const EmulatedControl* Control(uint32_t id) const {
    for (const EmulatedControl& c : spec.controls)
      if (c.id == id) return &c;
    return nullptr;
  }
  std::optional<int32_t> Value(uint32_t id) const {
    auto it = controls.find(id);
    if (it == controls.end()) return std::nullopt;
    return it->second;
  }
  bool AutoFocusOn() const { return Value(V4L2_CID_FOCUS_AUTO).value_or(0) != 0; }
  bool AutoExposureOn() const {
    auto mode = Value(V4L2_CID_EXPOSURE_AUTO);
    return mode && *mode != V4L2_EXPOSURE_MANUAL;
  }
  const EmulatedFormat* Format(uint32_t code) const {
    for (const EmulatedFormat& f : spec.formats)
      if (f.fourcc == code) return &f;
    return nullptr;
  }
};

struct File {
  std::shared_ptr<Device> device;
  bool nonblocking = false;
  int refs = 1;  // the descriptor and one per mapping
};

struct Mapping {
  void* address = nullptr;
  size_t length = 0;
  std::shared_ptr<Memory> memory;
  std::shared_ptr<File> file;
  const Device* device = nullptr;
};

// Rounds and clamps as the kernel's control framework does for integers.
int32_t RoundToRange(int64_t value, const EmulatedControl& c) {
  value = std::clamp<int64_t>(value, c.minimum, c.maximum);
  const int64_t step = std::max(1, c.step);
  value = c.minimum + (value - c.minimum + step / 2) / step * step;
  return int32_t(std::min<int64_t>(value, c.maximum));
}

void NearestSize(const EmulatedFormat& format, int* width, int* height) {
  if (format.stepwise) {
    const auto& s = *format.stepwise;
    auto snap = [](int v, int lo, int hi, int step) {
      v = std::clamp(v, lo, hi);
      step = std::max(1, step);
      return std::min(hi, lo + (v - lo + step / 2) / step * step);
    };
    *width = snap(*width, s.min_width, s.max_width, s.step_width);
    *height = snap(*height, s.min_height, s.max_height, s.step_height);
    return;
  }
  // v4l2_find_nearest_size: the least |dw| + |dh|.
  // In 64 bits: a client may ask for any int size (v4l2_ioctl_fuzzer asked
  // for 1111639235 wide, whose distances overflowed an int).
  int best = -1;
  int64_t best_error = 0;
  for (size_t i = 0; i < format.sizes.size(); ++i) {
    const int64_t error = std::abs(int64_t(format.sizes[i].first) - *width) +
                          std::abs(int64_t(format.sizes[i].second) - *height);
    if (best < 0 || error < best_error) {
      best = int(i);
      best_error = error;
    }
  }
  *width = format.sizes[size_t(best)].first;
  *height = format.sizes[size_t(best)].second;
}

bool OffersSize(const EmulatedFormat& format, int width, int height) {
  int w = width, h = height;
  NearestSize(format, &w, &h);
  return w == width && h == height;
}

void Layout(const EmulatedDeviceSpec& spec, uint32_t fourcc, int width, int height,
            uint32_t* bytesperline, uint32_t* sizeimage) {
  const FourccInfo* info = LookupFourcc(fourcc);
  if (IsCompressed(fourcc)) {
    *bytesperline = 0;
    *sizeimage = uint32_t(width * height * 2);
    return;
  }
  if (fourcc == V4L2_PIX_FMT_NV12) {
    *bytesperline = uint32_t(width);
    *sizeimage = uint32_t(width * height * 3 / 2);
    return;
  }
  const int align = std::max(1, spec.bytesperline_align);
  const int row = width * info->bytes_per_pixel;
  *bytesperline = uint32_t((row + align - 1) / align * align);
  *sizeimage = *bytesperline * uint32_t(height);
}

// The sim scene at another size: a scaler, so the intrinsics scale.
sim::SimScene SceneAt(const sim::SimScene& native, int width, int height) {
  sim::SimScene scene = native;
  const double sx = double(width) / native.camera.width;
  const double sy = double(height) / native.camera.height;
  scene.camera.width = width;
  scene.camera.height = height;
  scene.camera.params[0] *= sx;
  scene.camera.params[1] *= sy;
  scene.camera.params[2] = (native.camera.params[2] + 0.5) * sx - 0.5;
  scene.camera.params[3] = (native.camera.params[3] + 0.5) * sy - 0.5;
  scene.format = PixelFormat::kMono8;
  scene.disconnect_after_frames = 0;
  return scene;
}

// Renderers take a while to build (every pixel's ray through the lens) and
// are immutable: one per scene and size for the whole process, so that
// fresh emulations and replugged devices start streaming at once.
std::shared_ptr<const sim::Renderer> CachedRenderer(const std::string& scene_uri,
                                                    const sim::SimScene& native, int width,
                                                    int height) {
  static std::mutex mutex;
  static auto* const cache =
      new std::map<std::tuple<std::string, int, int>, std::shared_ptr<const sim::Renderer>>;
  const auto key = std::make_tuple(scene_uri, width, height);
  {
    std::lock_guard lock(mutex);
    auto it = cache->find(key);
    if (it != cache->end()) return it->second;
  }
  auto created = sim::Renderer::Create(SceneAt(native, width, height));
  if (!created.ok()) return nullptr;
  std::shared_ptr<const sim::Renderer> renderer = *std::move(created);
  std::lock_guard lock(mutex);
  return cache->emplace(key, std::move(renderer)).first->second;
}

struct FillJob {
  std::shared_ptr<Memory> memory;
  uint32_t fourcc = 0;
  int width = 0;
  int height = 0;
  uint32_t bytesperline = 0;
  uint64_t sequence = 0;
  sim::Exposure exposure;
};

// Renders and encodes one frame into `job.memory`; bytesused, or nullopt for
// a frame that failed (flagged V4L2_BUF_FLAG_ERROR).
std::optional<uint32_t> Fill(const sim::Renderer& renderer, const FillJob& job) {
  Frame mono = renderer.Render(job.sequence, job.exposure);
  uint8_t* out = job.memory->data;
  if (job.fourcc == V4L2_PIX_FMT_NV12) {
    for (int y = 0; y < job.height; ++y)
      std::memcpy(out + size_t(y) * job.width, mono.Row(y), size_t(job.width));
    std::memset(out + size_t(job.width) * job.height, 128, size_t(job.width) * job.height / 2);
    return uint32_t(job.width * job.height * 3 / 2);
  }
  const FourccInfo* info = LookupFourcc(job.fourcc);
  Frame encoded = mono;
  if (*info->format != PixelFormat::kMono8) {
    auto converted = EncodeAs(mono, *info->format, kJpegQuality);
    if (!converted.ok()) return std::nullopt;
    encoded = *std::move(converted);
  }
  if (IsCompressed(job.fourcc)) {
    if (encoded.size_bytes > job.memory->length) return std::nullopt;
    std::memcpy(out, encoded.data.get(), encoded.size_bytes);
    return uint32_t(encoded.size_bytes);
  }
  const size_t row = size_t(PackedStride(encoded.format, encoded.width));
  for (int y = 0; y < job.height; ++y) {
    std::memcpy(out + size_t(y) * job.bytesperline, encoded.Row(y), row);
  }
  return job.bytesperline * uint32_t(job.height);
}

}  // namespace

struct EmulatedV4l2::State {
  mutable std::mutex mutex;
  std::condition_variable changed;
  std::map<std::string, std::shared_ptr<Device>, std::less<>> nodes;  // plugged in
  std::map<std::string, EmulatedDeviceSpec, std::less<>> specs;       // ever added
  std::set<std::string, std::less<>> denied;
  std::map<int, std::shared_ptr<File>> files;
  std::vector<Mapping> mappings;
  int next_fd = kFirstFd;
  int bad_munmaps = 0;

  using Joins = std::vector<std::thread>;

  // --- devices ---------------------------------------------------------

  static absl::StatusOr<std::shared_ptr<Device>> MakeDevice(const EmulatedDeviceSpec& spec) {
    auto device = std::make_shared<Device>();
    device->spec = spec;
    device->focus_hunt_origin_ns = NowNs();
    for (const EmulatedControl& c : spec.controls) device->controls[c.id] = c.default_value;
    if (spec.metadata_node) return device;
    if (spec.formats.empty()) {
      return absl::InvalidArgumentError(fmt::format("emulated {} has no formats", spec.path));
    }
    for (const EmulatedFormat& f : spec.formats) {
      if (LookupFourcc(f.fourcc) == nullptr) {
        return absl::InvalidArgumentError(
            fmt::format("the emulation cannot produce fourcc 0x{:08x}", f.fourcc));
      }
      if (f.sizes.empty() && !f.stepwise) {
        return absl::InvalidArgumentError(
            fmt::format("emulated {}: a format without sizes", spec.path));
      }
      if (f.fps.empty()) {
        return absl::InvalidArgumentError(
            fmt::format("emulated {}: a format without frame rates", spec.path));
      }
    }
    auto uri = ParseCameraUri(spec.scene_uri);
    if (!uri.ok()) return uri.status();
    auto scene = sim::SceneFromUri(*uri);
    if (!scene.ok()) return scene.status();
    device->scene = std::make_shared<const sim::SimScene>(*std::move(scene));
    const EmulatedFormat& first = spec.formats.front();
    device->fourcc = first.fourcc;
    if (first.stepwise) {
      device->width = first.stepwise->max_width;
      device->height = first.stepwise->max_height;
    } else {
      device->width = first.sizes.front().first;
      device->height = first.sizes.front().second;
    }
    Layout(spec, device->fourcc, device->width, device->height, &device->bytesperline,
           &device->sizeimage);
    device->interval = {1, uint32_t(first.fps.front())};
    return device;
  }

  // Ends streaming: every buffer goes back to the application.
  void StopStreaming(Device& device, Joins& joins) {
    if (device.producer.joinable()) joins.push_back(std::move(device.producer));
    device.streaming = false;
    ++device.generation;
    for (Buffer& b : device.buffers) b.state = BufferState::kDequeued;
    device.queued.clear();
    device.done.clear();
    changed.notify_all();
  }

  // Drops the queue's buffers; mapped ones live on in their mappings.
  static void FreeBuffers(Device& device) {
    device.buffers.clear();
    device.queued.clear();
    device.done.clear();
  }

  void Unref(const std::shared_ptr<File>& file, Joins& joins) {
    if (--file->refs > 0) return;
    Device& device = *file->device;
    if (device.owner == file.get()) {
      StopStreaming(device, joins);
      FreeBuffers(device);
      device.owner = nullptr;
    }
  }

  // --- the producer: one per streaming device -------------------------

  void Produce(std::shared_ptr<Device> device, uint64_t generation) {
    std::unique_lock lock(mutex);
    while (device->generation == generation && !device->unplugged) {
      const int64_t period = PeriodNs(device->interval);
      const int64_t now = NowNs();
      if (now < device->next_due_ns) {
        changed.wait_for(lock, std::chrono::nanoseconds(device->next_due_ns - now));
        continue;
      }
      // Frames that fell due while we were late are lost.
      const int64_t missed = (now - device->next_due_ns) / period;
      device->next_sequence += uint32_t(missed);
      device->dropped += uint64_t(missed);
      // Stamped when the sensor finished it, not when rendering did.
      const int64_t captured_ns = device->next_due_ns + missed * period;
      device->next_due_ns = captured_ns + period;
      const uint32_t sequence = device->next_sequence++;
      if (device->queued.empty()) {
        ++device->dropped;
        continue;
      }
      const uint32_t index = device->queued.front();
      device->queued.pop_front();
      Buffer& buffer = device->buffers[index];
      buffer.state = BufferState::kFilling;
      FillJob job;
      job.memory = buffer.memory;
      job.fourcc = device->fourcc;
      job.width = device->width;
      job.height = device->height;
      job.bytesperline = device->bytesperline;
      job.sequence = sequence;
      job.exposure.exposure_us =
          device->AutoExposureOn()
              ? kAutoExposureUs
              : device->Value(V4L2_CID_EXPOSURE_ABSOLUTE).value_or(100) * 100.0;
      job.exposure.gain_db = device->Value(V4L2_CID_GAIN).value_or(0) * kGainStepDb;
      std::shared_ptr<const sim::Renderer> renderer =
          device->renderers[{device->width, device->height}];
      lock.unlock();

      if (renderer == nullptr) {
        renderer = CachedRenderer(device->spec.scene_uri, *device->scene, job.width, job.height);
      }
      const std::optional<uint32_t> used =
          renderer ? Fill(*renderer, job) : std::optional<uint32_t>();

      lock.lock();
      if (renderer) device->renderers[{job.width, job.height}] = renderer;
      // Stopped meanwhile: the buffer went back with the others.
      if (device->generation != generation || index >= device->buffers.size() ||
          device->buffers[index].memory != job.memory ||
          device->buffers[index].state != BufferState::kFilling) {
        continue;
      }
      Buffer& filled = device->buffers[index];
      filled.state = BufferState::kDone;
      filled.bytesused = used.value_or(0);
      filled.flags = used ? 0 : V4L2_BUF_FLAG_ERROR;
      filled.sequence = sequence;
      filled.timestamp_ns = captured_ns;
      device->done.push_back(index);
      ++device->captured;
      changed.notify_all();
    }
  }

  // --- ioctls ------------------------------------------------------------

  static void FillBuffer(const Device& device, uint32_t index, v4l2_buffer* out,
                         const std::vector<Mapping>& mappings) {
    const Buffer& b = device.buffers[index];
    out->index = index;
    out->type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    out->memory = V4L2_MEMORY_MMAP;
    out->length = b.length;
    out->m.offset = b.offset;
    out->bytesused =
        b.state == BufferState::kDone || b.state == BufferState::kDequeued ? b.bytesused : 0;
    out->field = V4L2_FIELD_NONE;
    out->sequence = b.sequence;
    out->timestamp = TimevalOf(b.timestamp_ns);
    out->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF | b.flags;
    if (b.state == BufferState::kQueued || b.state == BufferState::kFilling) {
      out->flags |= V4L2_BUF_FLAG_QUEUED;
    }
    if (b.state == BufferState::kDone) out->flags |= V4L2_BUF_FLAG_DONE;
    for (const Mapping& m : mappings) {
      if (m.memory == b.memory) out->flags |= V4L2_BUF_FLAG_MAPPED;
    }
  }

  int32_t HuntedFocus(const Device& device, const EmulatedControl& focus) const {
    const double phase = double((NowNs() - device.focus_hunt_origin_ns) % kFocusHuntPeriodNs) /
                         double(kFocusHuntPeriodNs);
    const double mid = 0.5 * (focus.minimum + focus.maximum);
    const double amplitude = 0.3 * (focus.maximum - focus.minimum);
    return RoundToRange(std::lround(mid + amplitude * std::sin(2 * M_PI * phase)), focus);
  }

  uint32_t ControlFlags(const Device& device, const EmulatedControl& c) const {
    uint32_t flags = c.flags;
    if (c.id == V4L2_CID_EXPOSURE_ABSOLUTE && device.AutoExposureOn()) {
      flags |= V4L2_CTRL_FLAG_INACTIVE;
    }
    if (c.id == V4L2_CID_FOCUS_ABSOLUTE && device.AutoFocusOn()) {
      flags |= V4L2_CTRL_FLAG_INACTIVE | V4L2_CTRL_FLAG_VOLATILE;
    }
    return flags;
  }

  int TryFormat(const Device& device, v4l2_format* f) const {
    if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    v4l2_pix_format& pix = f->fmt.pix;
    const EmulatedFormat* format = device.Format(pix.pixelformat);
    if (format == nullptr) format = &device.spec.formats.front();  // never EINVAL
    int width = int(pix.width), height = int(pix.height);
    NearestSize(*format, &width, &height);
    const uint32_t priv = pix.priv;
    pix = {};
    pix.pixelformat = format->fourcc;
    pix.width = uint32_t(width);
    pix.height = uint32_t(height);
    pix.field = V4L2_FIELD_NONE;
    pix.colorspace = V4L2_COLORSPACE_SRGB;
    pix.priv = priv;
    Layout(device.spec, pix.pixelformat, width, height, &pix.bytesperline, &pix.sizeimage);
    return 0;
  }

  // One handler per request, with the lock held. `video` is false for a
  // metadata node; `file` is the caller's open file.

  static int QueryCap(const Device& device, bool video, v4l2_capability* cap) {
    *cap = {};
    CopyString(cap->driver, device.spec.driver);
    CopyString(cap->card, device.spec.card);
    CopyString(cap->bus_info, device.spec.bus_info);
    cap->version = (6 << 16) | (1 << 8);
    cap->device_caps =
        (video ? V4L2_CAP_VIDEO_CAPTURE : V4L2_CAP_META_CAPTURE) | V4L2_CAP_STREAMING;
    // The whole device's, as uvcvideo reports: video and metadata.
    cap->capabilities =
        V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING | V4L2_CAP_DEVICE_CAPS;
    return 0;
  }

  static int EnumFmt(const Device& device, bool video, v4l2_fmtdesc* desc) {
    if (!video || desc->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (desc->index >= device.spec.formats.size()) return EINVAL;
    const uint32_t index = desc->index;
    const uint32_t code = device.spec.formats[index].fourcc;
    *desc = {};
    desc->index = index;
    desc->type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    desc->pixelformat = code;
    desc->flags = IsCompressed(code) ? V4L2_FMT_FLAG_COMPRESSED : 0;
    CopyString(desc->description, LookupFourcc(code)->description);
    return 0;
  }

  static int EnumFrameSizes(const Device& device, bool video, v4l2_frmsizeenum* size) {
    const EmulatedFormat* format = video ? device.Format(size->pixel_format) : nullptr;
    if (format == nullptr) return EINVAL;
    if (format->stepwise) {
      if (size->index != 0) return EINVAL;
      size->type = V4L2_FRMSIZE_TYPE_STEPWISE;
      const auto& s = *format->stepwise;
      size->stepwise = {uint32_t(s.min_width),  uint32_t(s.max_width),  uint32_t(s.step_width),
                        uint32_t(s.min_height), uint32_t(s.max_height), uint32_t(s.step_height)};
      return 0;
    }
    if (size->index >= format->sizes.size()) return EINVAL;
    size->type = V4L2_FRMSIZE_TYPE_DISCRETE;
    size->discrete = {uint32_t(format->sizes[size->index].first),
                      uint32_t(format->sizes[size->index].second)};
    return 0;
  }

  static int EnumFrameIntervals(const Device& device, bool video, v4l2_frmivalenum* interval) {
    const EmulatedFormat* format = video ? device.Format(interval->pixel_format) : nullptr;
    if (format == nullptr || !OffersSize(*format, int(interval->width), int(interval->height))) {
      return EINVAL;
    }
    if (interval->index >= format->fps.size()) return EINVAL;
    interval->type = V4L2_FRMIVAL_TYPE_DISCRETE;
    interval->discrete = {1, uint32_t(format->fps[interval->index])};
    return 0;
  }

  static int GFmt(const Device& device, bool video, v4l2_format* f) {
    if (!video || f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    f->fmt.pix = {};
    f->fmt.pix.pixelformat = device.fourcc;
    f->fmt.pix.width = uint32_t(device.width);
    f->fmt.pix.height = uint32_t(device.height);
    f->fmt.pix.field = V4L2_FIELD_NONE;
    f->fmt.pix.colorspace = V4L2_COLORSPACE_SRGB;
    f->fmt.pix.bytesperline = device.bytesperline;
    f->fmt.pix.sizeimage = device.sizeimage;
    return 0;
  }

  // VIDIOC_TRY_FMT (`set` false) and VIDIOC_S_FMT.
  int SFmt(Device& device, bool video, bool set, v4l2_format* f) const {
    if (!video) return EINVAL;
    if (int err = TryFormat(device, f); err != 0) return err;
    if (!set) return 0;
    if (!device.buffers.empty()) return EBUSY;  // vb2_is_busy
    device.fourcc = f->fmt.pix.pixelformat;
    device.width = int(f->fmt.pix.width);
    device.height = int(f->fmt.pix.height);
    device.bytesperline = f->fmt.pix.bytesperline;
    device.sizeimage = f->fmt.pix.sizeimage;
    const EmulatedFormat* format = device.Format(device.fourcc);
    const int fps = int(std::lround(1.0 / (PeriodNs(device.interval) * 1e-9)));
    if (std::find(format->fps.begin(), format->fps.end(), fps) == format->fps.end()) {
      device.interval = {1, uint32_t(format->fps.front())};
    }
    return 0;
  }

  // VIDIOC_G_PARM (`set` false) and VIDIOC_S_PARM.
  static int Parm(Device& device, bool video, bool set, v4l2_streamparm* parm) {
    if (!video || parm->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (set) {
      if (!device.spec.timeperframe) return ENOTTY;
      const v4l2_fract asked = parm->parm.capture.timeperframe;
      const EmulatedFormat* format = device.Format(device.fourcc);
      if (asked.numerator != 0 && asked.denominator != 0) {
        const double asked_s = double(asked.numerator) / asked.denominator;
        int best = format->fps.front();
        for (int fps : format->fps) {
          if (std::abs(1.0 / fps - asked_s) < std::abs(1.0 / best - asked_s)) best = fps;
        }
        device.interval = {1, uint32_t(best)};
      } else {
        device.interval = {1, uint32_t(format->fps.front())};
      }
    }
    parm->parm.capture = {};
    parm->parm.capture.capability = device.spec.timeperframe ? V4L2_CAP_TIMEPERFRAME : 0;
    parm->parm.capture.timeperframe = device.interval;
    parm->parm.capture.readbuffers = 0;
    return 0;
  }

  static int ReqBufs(Device& device, const File* file, bool video, v4l2_requestbuffers* req) {
    if (!video || req->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (req->memory != V4L2_MEMORY_MMAP) return EINVAL;
    req->capabilities = V4L2_BUF_CAP_SUPPORTS_MMAP | V4L2_BUF_CAP_SUPPORTS_ORPHANED_BUFS;
    if (device.owner != nullptr && device.owner != file) return EBUSY;
    if (device.streaming) return EBUSY;
    FreeBuffers(device);  // still-mapped buffers are orphaned
    if (req->count == 0) {
      device.owner = nullptr;
      return 0;
    }
    const uint32_t count = std::clamp<uint32_t>(req->count, uint32_t(device.spec.min_buffers),
                                                uint32_t(device.spec.max_buffers));
    uint32_t offset = 0;
    for (uint32_t i = 0; i < count; ++i) {
      Buffer b;
      b.memory = std::make_shared<Memory>(device.sizeimage);
      b.offset = offset;
      b.length = device.sizeimage;
      offset += uint32_t(b.memory->length);
      device.buffers.push_back(std::move(b));
    }
    device.owner = file;
    req->count = count;
    return 0;
  }

  int QueryBuf(const Device& device, bool video, v4l2_buffer* b) const {
    if (!video || b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (b->index >= device.buffers.size()) return EINVAL;
    FillBuffer(device, b->index, b, mappings);
    return 0;
  }

  int QBuf(Device& device, const File* file, bool video, v4l2_buffer* b) const {
    if (!video || b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (b->memory != V4L2_MEMORY_MMAP) return EINVAL;
    if (device.owner != nullptr && device.owner != file) return EBUSY;
    if (b->index >= device.buffers.size()) return EINVAL;
    Buffer& buffer = device.buffers[b->index];
    if (buffer.state != BufferState::kDequeued) return EINVAL;  // already queued
    buffer.state = BufferState::kQueued;
    buffer.flags = 0;
    device.queued.push_back(b->index);
    FillBuffer(device, b->index, b, mappings);
    return 0;
  }

  // Blocks on `lock` until a buffer is done, unless the file is nonblocking.
  int DQBuf(std::unique_lock<std::mutex>& lock, Device& device, const File& file, bool video,
            v4l2_buffer* b) {
    if (!video || b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (b->memory != V4L2_MEMORY_MMAP) return EINVAL;
    if (device.owner != nullptr && device.owner != &file) return EBUSY;
    while (true) {
      if (device.unplugged) return ENODEV;
      if (!device.streaming) return EINVAL;
      if (!device.done.empty()) break;
      if (file.nonblocking) return EAGAIN;
      changed.wait(lock);
    }
    const uint32_t index = device.done.front();
    device.done.pop_front();
    device.buffers[index].state = BufferState::kDequeued;
    FillBuffer(device, index, b, mappings);
    return 0;
  }

  int StreamOn(Device& device, const std::shared_ptr<File>& file, bool video, const int* type) {
    if (!video || *type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (device.owner == nullptr || device.buffers.empty()) return EINVAL;  // no REQBUFS
    if (device.owner != file.get()) return EBUSY;
    if (device.streaming) return 0;
    device.streaming = true;
    const uint64_t generation = ++device.generation;
    device.next_sequence = 0;
    device.next_due_ns = NowNs() + PeriodNs(device.interval);
    device.producer =
        std::thread([this, shared = file->device, generation] { Produce(shared, generation); });
    return 0;
  }

  int StreamOff(Device& device, const File* file, bool video, const int* type, Joins& joins) {
    if (!video || *type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
    if (device.owner != nullptr && device.owner != file) return EBUSY;
    StopStreaming(device, joins);
    return 0;
  }

  int QueryCtrl(const Device& device, v4l2_queryctrl* q) const {
    const EmulatedControl* found = nullptr;
    if (q->id & V4L2_CTRL_FLAG_NEXT_CTRL) {
      const uint32_t after = q->id & ~(V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND);
      for (const EmulatedControl& c : device.spec.controls) {
        if (c.id > after && (found == nullptr || c.id < found->id)) found = &c;
      }
    } else {
      found = device.Control(q->id);
    }
    if (found == nullptr) return EINVAL;
    *q = {};
    q->id = found->id;
    q->type = found->type;
    CopyString(q->name, found->name);
    q->minimum = found->minimum;
    q->maximum = found->maximum;
    q->step = found->type == V4L2_CTRL_TYPE_MENU ? 1 : found->step;
    q->default_value = found->default_value;
    q->flags = ControlFlags(device, *found);
    return 0;
  }

  static int QueryMenu(const Device& device, v4l2_querymenu* menu) {
    const EmulatedControl* c = device.Control(menu->id);
    if (c == nullptr || c->type != V4L2_CTRL_TYPE_MENU) return EINVAL;
    const int32_t item = int32_t(menu->index);
    if (item < c->minimum || item > c->maximum) return EINVAL;
    if (item < 64 && (c->menu_skip & (uint64_t(1) << item))) return EINVAL;
    const uint32_t id = menu->id, index = menu->index;
    *menu = {};
    menu->id = id;
    menu->index = index;
    // v4l2_querymenu is packed: no reference to its name.
    __u8 name[sizeof(menu->name)];
    CopyString(name, size_t(item) < c->menu_names.size() ? c->menu_names[size_t(item)]
                                                         : fmt::format("Item {}", item));
    std::memcpy(&menu->name, name, sizeof(name));
    return 0;
  }

  int GCtrl(Device& device, v4l2_control* ctl) const {
    const EmulatedControl* c = device.Control(ctl->id);
    if (c == nullptr) return EINVAL;
    ctl->value = c->id == V4L2_CID_FOCUS_ABSOLUTE && device.AutoFocusOn() ? HuntedFocus(device, *c)
                                                                          : device.controls[c->id];
    return 0;
  }

  int SCtrl(Device& device, v4l2_control* ctl) const {
    const EmulatedControl* c = device.Control(ctl->id);
    if (c == nullptr) return EINVAL;
    if (c->flags & V4L2_CTRL_FLAG_READ_ONLY) return EACCES;
    int32_t value = ctl->value;
    switch (c->type) {
      case V4L2_CTRL_TYPE_BOOLEAN:
        value = value != 0;
        break;
      case V4L2_CTRL_TYPE_MENU:
        if (value < c->minimum || value > c->maximum) return ERANGE;
        if (value < 64 && (c->menu_skip & (uint64_t(1) << value))) return EINVAL;
        break;
      default:
        value = RoundToRange(value, *c);
        break;
    }
    if (c->id == V4L2_CID_FOCUS_AUTO && value == 0 && device.AutoFocusOn()) {
      // The lens stays where the autofocus left it.
      if (const EmulatedControl* focus = device.Control(V4L2_CID_FOCUS_ABSOLUTE)) {
        device.controls[focus->id] = HuntedFocus(device, *focus);
      }
    }
    device.controls[c->id] = value;
    ctl->value = value;
    return 0;
  }

  int Ioctl(std::unique_lock<std::mutex>& lock, int fd, unsigned long request, void* arg,
            Joins& joins) {
    auto it = files.find(fd);
    if (it == files.end()) return EBADF;
    std::shared_ptr<File> file = it->second;  // keeps the device while DQBUF waits
    Device& device = *file->device;
    if (device.unplugged) return ENODEV;
    const bool video = !device.spec.metadata_node;

    switch (request) {
      case VIDIOC_QUERYCAP:
        return QueryCap(device, video, static_cast<v4l2_capability*>(arg));
      case VIDIOC_ENUM_FMT:
        return EnumFmt(device, video, static_cast<v4l2_fmtdesc*>(arg));
      case VIDIOC_ENUM_FRAMESIZES:
        return EnumFrameSizes(device, video, static_cast<v4l2_frmsizeenum*>(arg));
      case VIDIOC_ENUM_FRAMEINTERVALS:
        return EnumFrameIntervals(device, video, static_cast<v4l2_frmivalenum*>(arg));
      case VIDIOC_G_FMT:
        return GFmt(device, video, static_cast<v4l2_format*>(arg));
      case VIDIOC_TRY_FMT:
      case VIDIOC_S_FMT:
        return SFmt(device, video, request == VIDIOC_S_FMT, static_cast<v4l2_format*>(arg));
      case VIDIOC_G_PARM:
      case VIDIOC_S_PARM:
        return Parm(device, video, request == VIDIOC_S_PARM, static_cast<v4l2_streamparm*>(arg));
      case VIDIOC_REQBUFS:
        return ReqBufs(device, file.get(), video, static_cast<v4l2_requestbuffers*>(arg));
      case VIDIOC_QUERYBUF:
        return QueryBuf(device, video, static_cast<v4l2_buffer*>(arg));
      case VIDIOC_QBUF:
        return QBuf(device, file.get(), video, static_cast<v4l2_buffer*>(arg));
      case VIDIOC_DQBUF:
        return DQBuf(lock, device, *file, video, static_cast<v4l2_buffer*>(arg));
      case VIDIOC_STREAMON:
        return StreamOn(device, file, video, static_cast<const int*>(arg));
      case VIDIOC_STREAMOFF:
        return StreamOff(device, file.get(), video, static_cast<const int*>(arg), joins);
      case VIDIOC_QUERYCTRL:
        return QueryCtrl(device, static_cast<v4l2_queryctrl*>(arg));
      case VIDIOC_QUERYMENU:
        return QueryMenu(device, static_cast<v4l2_querymenu*>(arg));
      case VIDIOC_G_CTRL:
        return GCtrl(device, static_cast<v4l2_control*>(arg));
      case VIDIOC_S_CTRL:
        return SCtrl(device, static_cast<v4l2_control*>(arg));
      default:
        return ENOTTY;
    }
  }

  int Events(int fd, short requested) const {
    auto it = files.find(fd);
    if (it == files.end()) return POLLNVAL;
    const Device& device = *it->second->device;
    int events;
    if (device.unplugged) {
      events = POLLERR | POLLHUP | POLLPRI;
    } else if (device.spec.metadata_node || !device.streaming) {
      events = POLLERR;
    } else {
      events = device.done.empty() ? 0 : POLLIN | POLLRDNORM;
    }
    return events & (requested | POLLERR | POLLHUP | POLLNVAL);
  }
};

EmulatedDeviceSpec WebcamSpec(std::string path, std::string scene_uri) {
  EmulatedDeviceSpec spec;
  spec.path = std::move(path);
  spec.scene_uri = std::move(scene_uri);
  spec.formats = {
      {V4L2_PIX_FMT_YUYV, {{640, 480}, {320, 240}}, std::nullopt, {30, 15}},
      {V4L2_PIX_FMT_MJPEG, {{640, 480}, {1280, 960}}, std::nullopt, {30, 15}},
      {V4L2_PIX_FMT_GREY, {{640, 480}}, std::nullopt, {60, 30}},
      {V4L2_PIX_FMT_Y16, {{640, 480}}, std::nullopt, {30}},
      {V4L2_PIX_FMT_SRGGB8, {{640, 480}}, std::nullopt, {30}},
      {V4L2_PIX_FMT_SBGGR8, {{640, 480}}, std::nullopt, {30}},
      {V4L2_PIX_FMT_SGRBG8, {{640, 480}}, std::nullopt, {30}},
      {V4L2_PIX_FMT_SGBRG8, {{640, 480}}, std::nullopt, {30}},
      {V4L2_PIX_FMT_NV12, {{640, 480}}, std::nullopt, {30}},
  };
  EmulatedControl exposure_auto;
  exposure_auto.id = V4L2_CID_EXPOSURE_AUTO;
  exposure_auto.type = V4L2_CTRL_TYPE_MENU;
  exposure_auto.name = "Auto Exposure";
  exposure_auto.minimum = 0;
  exposure_auto.maximum = 3;
  exposure_auto.default_value = V4L2_EXPOSURE_APERTURE_PRIORITY;
  exposure_auto.menu_skip = (1u << V4L2_EXPOSURE_AUTO) | (1u << V4L2_EXPOSURE_SHUTTER_PRIORITY);
  exposure_auto.menu_names = {"Auto Mode", "Manual Mode", "Shutter Priority Mode",
                              "Aperture Priority Mode"};
  spec.controls = {
      exposure_auto,
      {V4L2_CID_EXPOSURE_ABSOLUTE, V4L2_CTRL_TYPE_INTEGER, "Exposure Time, Absolute", 3, 2047, 1,
       100},
      {V4L2_CID_GAIN, V4L2_CTRL_TYPE_INTEGER, "Gain", 0, 255, 1, 0},
      {V4L2_CID_FOCUS_AUTO, V4L2_CTRL_TYPE_BOOLEAN, "Focus, Automatic Continuous", 0, 1, 1, 1},
      {V4L2_CID_FOCUS_ABSOLUTE, V4L2_CTRL_TYPE_INTEGER, "Focus, Absolute", 0, 250, 5, 0},
  };
  return spec;
}

EmulatedDeviceSpec MetadataNodeSpec(std::string path) {
  EmulatedDeviceSpec spec;
  spec.path = std::move(path);
  spec.metadata_node = true;
  spec.formats.clear();
  return spec;
}

std::shared_ptr<EmulatedV4l2> EmulatedV4l2::Create() {
  return std::shared_ptr<EmulatedV4l2>(new EmulatedV4l2());
}

EmulatedV4l2::EmulatedV4l2() : state_(std::make_unique<State>()) {}

EmulatedV4l2::~EmulatedV4l2() {
  State::Joins joins;
  {
    std::lock_guard lock(state_->mutex);
    std::set<Device*> devices;
    for (auto& [path, device] : state_->nodes) devices.insert(device.get());
    for (auto& [fd, file] : state_->files) devices.insert(file->device.get());
    for (Device* device : devices) state_->StopStreaming(*device, joins);
  }
  for (std::thread& thread : joins) thread.join();
}

absl::Status EmulatedV4l2::AddDevice(EmulatedDeviceSpec spec) {
  auto device = State::MakeDevice(spec);
  if (!device.ok()) return device.status();
  std::lock_guard lock(state_->mutex);
  if (state_->specs.count(spec.path)) {
    return absl::InvalidArgumentError(fmt::format("emulated {} exists already", spec.path));
  }
  state_->nodes[spec.path] = *device;
  state_->specs[spec.path] = std::move(spec);
  return absl::OkStatus();
}

void EmulatedV4l2::Unplug(std::string_view path) {
  State::Joins joins;
  {
    std::lock_guard lock(state_->mutex);
    auto it = state_->nodes.find(path);
    if (it == state_->nodes.end()) return;
    it->second->unplugged = true;
    state_->StopStreaming(*it->second, joins);
    state_->nodes.erase(it);
  }
  for (std::thread& thread : joins) thread.join();
}

absl::Status EmulatedV4l2::Replug(std::string_view path) {
  std::lock_guard lock(state_->mutex);
  auto spec = state_->specs.find(path);
  if (spec == state_->specs.end()) {
    return absl::NotFoundError(fmt::format("no emulated device was ever at {}", path));
  }
  if (state_->nodes.count(path)) {
    return absl::FailedPreconditionError(fmt::format("emulated {} is plugged in", path));
  }
  auto device = State::MakeDevice(spec->second);
  if (!device.ok()) return device.status();
  state_->nodes[spec->first] = *device;
  return absl::OkStatus();
}

void EmulatedV4l2::SetAccessDenied(std::string_view path, bool denied) {
  std::lock_guard lock(state_->mutex);
  if (denied) {
    state_->denied.insert(std::string(path));
  } else {
    state_->denied.erase(std::string(path));
  }
}

EmulatedV4l2::QueueState EmulatedV4l2::Queue(std::string_view path) const {
  std::lock_guard lock(state_->mutex);
  QueueState queue;
  auto it = state_->nodes.find(path);
  if (it == state_->nodes.end()) return queue;
  const Device& device = *it->second;
  queue.buffers = int(device.buffers.size());
  for (const Buffer& b : device.buffers) {
    queue.queued += b.state == BufferState::kQueued || b.state == BufferState::kFilling;
    queue.done += b.state == BufferState::kDone;
    queue.dequeued += b.state == BufferState::kDequeued;
  }
  for (const Mapping& m : state_->mappings) queue.mapped += m.device == &device;
  queue.streaming = device.streaming;
  queue.frames_captured = device.captured;
  queue.frames_dropped = device.dropped;
  return queue;
}

std::optional<int32_t> EmulatedV4l2::ControlValue(std::string_view path, uint32_t id) const {
  std::lock_guard lock(state_->mutex);
  auto it = state_->nodes.find(path);
  if (it == state_->nodes.end()) return std::nullopt;
  return it->second->Value(id);
}

bool EmulatedV4l2::IsInsideMapping(const void* data, size_t size) const {
  std::lock_guard lock(state_->mutex);
  const auto* begin = static_cast<const uint8_t*>(data);
  for (const Mapping& m : state_->mappings) {
    const auto* start = static_cast<const uint8_t*>(m.address);
    if (begin >= start && begin + size <= start + m.length) return true;
  }
  return false;
}

int EmulatedV4l2::OpenFiles() const {
  std::lock_guard lock(state_->mutex);
  return int(state_->files.size());
}

int EmulatedV4l2::Mappings() const {
  std::lock_guard lock(state_->mutex);
  return int(state_->mappings.size());
}

int EmulatedV4l2::BadMunmaps() const {
  std::lock_guard lock(state_->mutex);
  return state_->bad_munmaps;
}

int EmulatedV4l2::Open(const char* path, int flags) {
  std::lock_guard lock(state_->mutex);
  if (state_->denied.count(std::string_view(path))) {
    errno = EACCES;
    return -1;
  }
  auto it = state_->nodes.find(std::string_view(path));
  if (it == state_->nodes.end()) {
    errno = ENOENT;
    return -1;
  }
  auto file = std::make_shared<File>();
  file->device = it->second;
  file->nonblocking = (flags & O_NONBLOCK) != 0;
  const int fd = state_->next_fd++;
  state_->files[fd] = std::move(file);
  return fd;
}

int EmulatedV4l2::Close(int fd) {
  State::Joins joins;
  {
    std::lock_guard lock(state_->mutex);
    auto it = state_->files.find(fd);
    if (it == state_->files.end()) {
      errno = EBADF;
      return -1;
    }
    std::shared_ptr<File> file = std::move(it->second);
    state_->files.erase(it);
    state_->Unref(file, joins);
  }
  for (std::thread& thread : joins) thread.join();
  return 0;
}

int EmulatedV4l2::Ioctl(int fd, unsigned long request, void* arg) {
  State::Joins joins;
  int err;
  {
    std::unique_lock lock(state_->mutex);
    err = state_->Ioctl(lock, fd, request, arg, joins);
  }
  for (std::thread& thread : joins) thread.join();
  if (err != 0) {
    errno = err;
    return -1;
  }
  return 0;
}

void* EmulatedV4l2::Mmap(void* /*addr*/, size_t length, int prot, int flags, int fd, off_t offset) {
  std::lock_guard lock(state_->mutex);
  auto it = state_->files.find(fd);
  if (it == state_->files.end()) {
    errno = EBADF;
    return MAP_FAILED;
  }
  const std::shared_ptr<File>& file = it->second;
  Device& device = *file->device;
  if (device.unplugged) {
    errno = ENODEV;
    return MAP_FAILED;
  }
  // vb2_mmap: a capture buffer needs a shared, readable mapping.
  if (!(flags & MAP_SHARED) || !(prot & PROT_READ) || length == 0) {
    errno = EINVAL;
    return MAP_FAILED;
  }
  for (const Buffer& b : device.buffers) {
    if (off_t(b.offset) != offset) continue;
    if (length > b.memory->length) break;
    Mapping mapping;
    mapping.address = b.memory->data;
    mapping.length = length;
    mapping.memory = b.memory;
    mapping.file = file;
    mapping.device = &device;
    ++file->refs;
    state_->mappings.push_back(std::move(mapping));
    return b.memory->data;
  }
  errno = EINVAL;
  return MAP_FAILED;
}

int EmulatedV4l2::Munmap(void* addr, size_t length) {
  State::Joins joins;
  {
    std::lock_guard lock(state_->mutex);
    auto& mappings = state_->mappings;
    auto it = std::find_if(mappings.begin(), mappings.end(), [&](const Mapping& m) {
      return m.address == addr && m.length == length;
    });
    if (it == mappings.end()) {
      ++state_->bad_munmaps;
      errno = EINVAL;
      return -1;
    }
    std::shared_ptr<File> file = std::move(it->file);
    mappings.erase(it);  // the memory goes with its last mapping
    state_->Unref(file, joins);
  }
  for (std::thread& thread : joins) thread.join();
  return 0;
}

int EmulatedV4l2::Poll(pollfd* fds, nfds_t nfds, int timeout_ms) {
  std::unique_lock lock(state_->mutex);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (true) {
    int ready = 0;
    for (nfds_t i = 0; i < nfds; ++i) {
      fds[i].revents = short(state_->Events(fds[i].fd, fds[i].events));
      ready += fds[i].revents != 0;
    }
    if (ready > 0 || timeout_ms == 0) return ready;
    if (timeout_ms < 0) {
      state_->changed.wait(lock);
    } else if (state_->changed.wait_until(lock, deadline) == std::cv_status::timeout) {
      for (nfds_t i = 0; i < nfds; ++i) {
        fds[i].revents = short(state_->Events(fds[i].fd, fds[i].events));
        ready += fds[i].revents != 0;
      }
      return ready;
    }
  }
}

std::vector<std::string> EmulatedV4l2::ListDeviceNodes() {
  std::lock_guard lock(state_->mutex);
  std::vector<std::string> paths;
  for (const auto& [path, device] : state_->nodes) paths.push_back(path);
  // By number, as the kernel's names are: /dev/video2 before /dev/video10.
  std::sort(paths.begin(), paths.end(), [](const std::string& a, const std::string& b) {
    return a.size() != b.size() ? a.size() < b.size() : a < b;
  });
  return paths;
}

}  // namespace iris::drivers::v4l2
