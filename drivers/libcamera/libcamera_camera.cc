#include "libcamera_camera.h"

#include <fmt/format.h>
#include <libcamera/control_ids.h>
#include <libcamera/controls.h>
#include <libcamera/framebuffer.h>
#include <libcamera/framebuffer_allocator.h>
#include <libcamera/property_ids.h>
#include <libcamera/request.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <vector>

#include "compat.h"
#include "iris/drivers/libcamera/libcamera_formats.h"

namespace iris::drivers::libcam {
namespace {

namespace lc = ::libcamera;
namespace lc_controls = ::libcamera::controls;

std::string Errno(int error) { return std::strerror(error < 0 ? -error : error); }

std::optional<double> ScalarOf(const lc::ControlValue& value) {
  if (value.isNone() || value.isArray()) return std::nullopt;
  switch (value.type()) {
    case lc::ControlTypeBool:
      return value.get<bool>() ? 1.0 : 0.0;
    case lc::ControlTypeByte:
      return double(value.get<uint8_t>());
    case lc::ControlTypeInteger32:
      return double(value.get<int32_t>());
    case lc::ControlTypeInteger64:
      return double(value.get<int64_t>());
    case lc::ControlTypeFloat:
      return double(value.get<float>());
    default:
      return std::nullopt;
  }
}

const lc::ControlInfo* FindInfo(const lc::ControlInfoMap& infos, const lc::ControlId& id) {
  auto it = infos.find(&id);
  return it == infos.end() ? nullptr : &it->second;
}

enum class Kind { kExposure, kAutoExposure, kGain, kFrameRate, kAutoFocus, kFocus };

struct ControlSpec {
  ControlInfo info;
  Kind kind;
};

std::vector<ControlSpec> DiscoverControls(const lc::ControlInfoMap& infos) {
  std::vector<ControlSpec> found;
  auto scalar = [](const lc::ControlValue& v, double fallback) {
    return ScalarOf(v).value_or(fallback);
  };
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::ExposureTime)) {
    const double min = scalar(c->min(), 1), max = scalar(c->max(), 1e6);
    found.push_back({{std::string(controls::kExposureUs), min, max, 0, scalar(c->def(), min), "us"},
                     Kind::kExposure});
  }
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::AeEnable)) {
    found.push_back({{std::string(controls::kAutoExposure), 0, 1, 1, scalar(c->def(), 1), ""},
                     Kind::kAutoExposure});
  }
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::AnalogueGain)) {
    const double min = GainDbFromAnalogueGain(scalar(c->min(), 1));
    const double max = GainDbFromAnalogueGain(scalar(c->max(), 1));
    found.push_back({{std::string(controls::kGainDb), min, max, 0,
                      GainDbFromAnalogueGain(scalar(c->def(), 1)), "dB"},
                     Kind::kGain});
  }
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::FrameDurationLimits)) {
    const double shortest_us = scalar(c->min(), 1e6 / 30), longest_us = scalar(c->max(), 1e6);
    found.push_back(
        {{std::string(controls::kFrameRate), FpsFromFrameDurationUs(int64_t(longest_us)),
          FpsFromFrameDurationUs(int64_t(shortest_us)), 0,
          FpsFromFrameDurationUs(int64_t(shortest_us)), "fps"},
         Kind::kFrameRate});
  }
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::AfMode)) {
    const double mode = scalar(c->def(), double(lc_controls::AfModeManual));
    found.push_back({{std::string(controls::kAutoFocus), 0, 1, 1,
                      mode == double(lc_controls::AfModeManual) ? 0.0 : 1.0, ""},
                     Kind::kAutoFocus});
  }
  if (const lc::ControlInfo* c = FindInfo(infos, lc_controls::LensPosition)) {
    const double min = scalar(c->min(), 0), max = scalar(c->max(), 0);
    found.push_back({{std::string(controls::kFocus), min, max, 0, scalar(c->def(), min), "dioptre"},
                     Kind::kFocus});
  }
  return found;
}

absl::Status StatusFromErrno(int error, std::string_view what) {
  const std::string message = fmt::format("{}: {}", what, Errno(error));
  switch (error < 0 ? -error : error) {
    case EBUSY:
      return absl::UnavailableError(message + " (in use by another process or FrameSource)");
    case ENODEV:
      return absl::UnavailableError(message + " (the camera was unplugged)");
    case EACCES:
    case EPERM:
      return absl::PermissionDeniedError(message);
    case EINVAL:
    case ERANGE:
      return absl::InvalidArgumentError(message);
    case ENOMEM:
      return absl::ResourceExhaustedError(message);
    default:
      return absl::InternalError(message);
  }
}

// What a Frame needs to give its Request back: the camera while it streams,
// and the controls to send with the next request. One per Start.
struct RequestLink {
  std::mutex mutex;
  std::shared_ptr<lc::Camera> camera;  // set while streaming
  lc::ControlList pending{lc_controls::controls};
};

// Queues `request` again if the stream still runs. Any thread.
void Requeue(RequestLink& link, lc::Request* request) {
  std::lock_guard lock(link.mutex);
  if (link.camera == nullptr) return;  // stopped: the request is not touched again
  request->reuse(lc::Request::ReuseBuffers);
  if (!link.pending.empty()) {
    request->controls().merge(link.pending);
    link.pending.clear();
  }
  link.camera->queueRequest(request);
}

// The deleter of a zero-copy Frame's pixels.
struct RequestReturn {
  std::shared_ptr<RequestLink> link;
  lc::Request* request;
  std::shared_ptr<compat::MappedPlanes> mapping;  // the pixels stay mapped until here

  void operator()(const uint8_t* /*pixels*/) const { Requeue(*link, request); }
};

void RescaleRowToMono16(const uint8_t* in, int width, int bits, uint8_t* out) {
  const int up = 16 - bits;
  const int down = bits - up;
  const uint32_t mask = (1u << bits) - 1;
  for (int x = 0; x < width; ++x) {
    const uint32_t v = (uint32_t(in[2 * x]) | uint32_t(in[2 * x + 1]) << 8) & mask;
    const uint32_t scaled = (v << up) | (down > 0 ? v >> down : 0);
    out[2 * x] = uint8_t(scaled & 0xFF);
    out[2 * x + 1] = uint8_t(scaled >> 8);
  }
}

class LibcameraSource final : public FrameSource {
 public:
  LibcameraSource(std::shared_ptr<ManagerHandle> manager, std::shared_ptr<lc::Camera> camera,
                  CameraInfo info, SourceOptions options)
      : manager_(std::move(manager)),
        camera_(std::move(camera)),
        info_(std::move(info)),
        options_(options),
        controls_(DiscoverControls(camera_->controls())),
        pool_(BufferPool::Create(4)),
        link_(std::make_shared<RequestLink>()) {
    camera_->requestCompleted.connect(this, &LibcameraSource::OnRequestCompleted);
    camera_->disconnected.connect(this, &LibcameraSource::OnDisconnected);
    for (const ControlSpec& spec : controls_) values_[spec.info.name] = spec.info.default_value;
  }

  ~LibcameraSource() override {
    Stop();
    camera_->requestCompleted.disconnect(this);
    camera_->disconnected.disconnect(this);
    camera_->release();
  }

  const CameraInfo& Info() const override { return info_; }

  absl::Status Start(const StreamConfig& config) override {
    Stop();
    if (disconnected_.load()) return LostError();
    absl::StatusOr<Configured> configured = Configure(config);
    if (!configured.ok()) return configured.status();
    absl::StatusOr<StreamBuffers> buffers = AllocateBuffers(configured->stream);
    if (!buffers.ok()) return buffers.status();
    if (absl::Status status = StartCamera(); !status.ok()) return status;
    AdoptStream(*configured, *std::move(buffers));
    for (const std::unique_ptr<lc::Request>& request : requests_) {
      if (int error = camera_->queueRequest(request.get()); error < 0) {
        Stop();
        return StatusFromErrno(error, fmt::format("queueing a request on camera {}", info_.uri));
      }
    }
    return absl::OkStatus();
  }

  StreamConfig ActiveConfig() const override {
    std::lock_guard lock(control_mutex_);
    return active_;
  }

  absl::StatusOr<Frame> Grab(absl::Duration timeout) override {
    if (!started_) {
      return absl::FailedPreconditionError(
          fmt::format("Grab() before Start() on camera {}", info_.uri));
    }
    const auto deadline = std::chrono::steady_clock::now() + absl::ToChronoNanoseconds(timeout);
    while (true) {
      Completed completed;
      {
        std::unique_lock lock(done_mutex_);
        done_cv_.wait_until(lock, deadline, [this] { return !done_.empty() || disconnected_; });
        if (disconnected_) return LostError();
        if (done_.empty()) {
          return absl::DeadlineExceededError(fmt::format("no frame from camera {} within {}",
                                                         info_.uri, absl::FormatDuration(timeout)));
        }
        completed = done_.front();
        done_.pop_front();
      }
      lc::Request* request = completed.request;
      if (request->status() == lc::Request::RequestCancelled) continue;  // being stopped
      std::optional<Frame> frame = ToFrame(request, completed.host_ns);
      if (frame) return *std::move(frame);
    }
  }

  void Stop() override {
    if (!started_) return;
    started_ = false;
    {
      std::lock_guard lock(link_->mutex);
      link_->camera.reset();  // frames let go of their requests from now on
    }
    camera_->stop();  // completes what is queued, cancelled
    {
      std::lock_guard lock(done_mutex_);
      done_.clear();
    }
    requests_.clear();
    mappings_.clear();  // frames hold their own mapping
    if (allocator_ != nullptr) allocator_->free(stream_);
    allocator_.reset();
    stream_ = nullptr;
  }

  std::vector<ControlInfo> Controls() const override {
    std::vector<ControlInfo> infos;
    for (const ControlSpec& spec : controls_) infos.push_back(spec.info);
    return infos;
  }

  absl::StatusOr<double> GetControl(std::string_view name) const override {
    if (FindSpec(name) == nullptr) return UnknownControlError(name, Controls());
    std::lock_guard lock(control_mutex_);
    auto it = values_.find(std::string(name));
    return it != values_.end() ? it->second : 0.0;
  }

  absl::Status SetControl(std::string_view name, double value) override {
    const ControlSpec* spec = FindSpec(name);
    if (spec == nullptr) return UnknownControlError(name, Controls());
    if (absl::Status status = CheckControlRange(spec->info, value); !status.ok()) return status;
    if (spec->info.step == 1 && value != 0 && value != 1) {
      return absl::OutOfRangeError(
          fmt::format("control {} = {}: expected 0 or 1", spec->info.name, value));
    }
    if (disconnected_.load()) return LostError();
    const lc::ControlInfoMap& infos = camera_->controls();
    const bool has_ae = FindInfo(infos, lc_controls::AeEnable) != nullptr;
    std::lock_guard control_lock(control_mutex_);
    std::lock_guard lock(link_->mutex);
    lc::ControlList& pending = link_->pending;
    switch (spec->kind) {
      case Kind::kExposure:
        pending.set(lc_controls::ExposureTime, int32_t(std::lround(value)));
        if (has_ae) pending.set(lc_controls::AeEnable, false);
        break;
      case Kind::kAutoExposure:
        pending.set(lc_controls::AeEnable, value == 1);
        break;
      case Kind::kGain:
        pending.set(lc_controls::AnalogueGain, float(AnalogueGainFromGainDb(value)));
        if (has_ae) pending.set(lc_controls::AeEnable, false);
        break;
      case Kind::kFrameRate: {
        const int64_t duration_us = FrameDurationUsFromFps(value);
        pending.set(lc_controls::FrameDurationLimits, {duration_us, duration_us});
        active_.fps = value;
        break;
      }
      case Kind::kAutoFocus:
        pending.set(lc_controls::AfMode, int32_t(value == 1 ? lc_controls::AfModeContinuous
                                                            : lc_controls::AfModeManual));
        break;
      case Kind::kFocus:
        pending.set(lc_controls::AfMode, int32_t(lc_controls::AfModeManual));
        pending.set(lc_controls::LensPosition, float(value));
        values_[std::string(controls::kAutoFocus)] = 0;
        break;
    }
    if ((spec->kind == Kind::kExposure || spec->kind == Kind::kGain) && has_ae) {
      values_[std::string(controls::kAutoExposure)] = 0;
    }
    values_[spec->info.name] = value;
    return absl::OkStatus();
  }

  std::map<std::string, uint64_t> Statistics() const override {
    return {{"frames_delivered", frames_delivered_.load()},
            {"failed_frames", failed_frames_.load()},
            {"config_adjusted", configs_adjusted_.load()},
            {"disconnected", disconnected_.load() ? 1u : 0u},
            {"cameras_added", manager_->cameras_added()},
            {"cameras_removed", manager_->cameras_removed()}};
  }

 private:
  struct Completed {
    lc::Request* request = nullptr;
    int64_t host_ns = 0;
  };

  // A configuration the camera has taken.
  struct Configured {
    std::unique_ptr<lc::CameraConfiguration> configuration;
    const LibcameraFormatInfo* format = nullptr;  // what libcamera granted
    lc::Stream* stream = nullptr;
    int width = 0, height = 0, stride = 0;
  };

  // The stream's buffers, mapped, each in a request of its own.
  struct StreamBuffers {
    std::unique_ptr<lc::FrameBufferAllocator> allocator;
    std::vector<std::unique_ptr<lc::Request>> requests;
    std::map<const lc::FrameBuffer*, std::shared_ptr<compat::MappedPlanes>> mappings;
  };

  // Start, step 1: the role's configuration with the asked format and size,
  // validated (an adjustment fails under exact=1) and applied.
  absl::StatusOr<Configured> Configure(const StreamConfig& config) {
    std::unique_ptr<lc::CameraConfiguration> configuration =
        compat::GenerateConfiguration(*camera_, options_.role);
    if (configuration == nullptr || configuration->empty()) {
      return absl::FailedPreconditionError(
          fmt::format("camera {} has no configuration for the requested role", info_.uri));
    }
    compat::KeepSensorOrientation(*configuration);
    lc::StreamConfiguration& stream_config = configuration->at(0);
    std::vector<LibcameraFormat> offered;
    for (const lc::PixelFormat& f : stream_config.formats().pixelformats()) {
      offered.push_back({f.fourcc(), f.modifier()});
    }
    absl::StatusOr<const LibcameraFormatInfo*> chosen = ChooseLibcameraFormat(
        config.format, offered,
        {stream_config.pixelFormat.fourcc(), stream_config.pixelFormat.modifier()}, info_.uri);
    if (!chosen.ok()) return chosen.status();
    stream_config.pixelFormat =
        lc::PixelFormat((*chosen)->format.fourcc, (*chosen)->format.modifier);
    if (config.width > 0) stream_config.size.width = unsigned(config.width);
    if (config.height > 0) stream_config.size.height = unsigned(config.height);
    if (options_.buffers > 0) stream_config.bufferCount = unsigned(options_.buffers);

    const lc::CameraConfiguration::Status validation = configuration->validate();
    if (validation == lc::CameraConfiguration::Invalid) {
      return absl::InvalidArgumentError(
          fmt::format("camera {} cannot stream {}; libcamera rejects the configuration {}",
                      info_.uri, (*chosen)->name, stream_config.toString()));
    }
    const LibcameraFormat granted{stream_config.pixelFormat.fourcc(),
                                  stream_config.pixelFormat.modifier()};
    const LibcameraFormatInfo* format = FindLibcameraFormat(granted);
    const std::string adjustment = DescribeAdjustment(
        config, granted, int(stream_config.size.width), int(stream_config.size.height));
    if (format == nullptr) {
      return absl::InvalidArgumentError(fmt::format(
          "camera {}: libcamera adjusted the configuration to {}, which Iris does not take; it "
          "offers {}",
          info_.uri, stream_config.toString(), DescribeOffered(offered)));
    }
    if (validation == lc::CameraConfiguration::Adjusted && !adjustment.empty()) {
      if (options_.exact) {
        return absl::InvalidArgumentError(
            fmt::format("camera {} cannot stream as asked (exact=1): libcamera adjusted {}",
                        info_.uri, adjustment));
      }
      ++configs_adjusted_;
    }
    if (int error = camera_->configure(configuration.get()); error < 0) {
      return StatusFromErrno(
          error, fmt::format("configuring camera {} as {}", info_.uri, stream_config.toString()));
    }
    Configured configured;
    configured.format = format;
    configured.stream = stream_config.stream();
    configured.width = int(stream_config.size.width);
    configured.height = int(stream_config.size.height);
    configured.stride = int(stream_config.stride);
    configured.configuration = std::move(configuration);
    return configured;
  }

  // Start, step 2: allocates, maps and wraps the configured stream's buffers.
  absl::StatusOr<StreamBuffers> AllocateBuffers(lc::Stream* stream) {
    StreamBuffers buffers;
    buffers.allocator = std::make_unique<lc::FrameBufferAllocator>(camera_);
    if (int error = buffers.allocator->allocate(stream); error < 0) {
      return StatusFromErrno(error, fmt::format("allocating buffers for camera {}", info_.uri));
    }
    for (const std::unique_ptr<lc::FrameBuffer>& buffer : buffers.allocator->buffers(stream)) {
      absl::StatusOr<std::shared_ptr<compat::MappedPlanes>> mapped =
          compat::MappedPlanes::Map(*buffer);
      if (!mapped.ok()) return mapped.status();
      buffers.mappings[buffer.get()] = *std::move(mapped);
      std::unique_ptr<lc::Request> request = camera_->createRequest(buffers.requests.size());
      if (request == nullptr || request->addBuffer(stream, buffer.get()) < 0) {
        return absl::InternalError(fmt::format("camera {}: cannot make a request", info_.uri));
      }
      buffers.requests.push_back(std::move(request));
    }
    return buffers;
  }

  // Start, step 3: starts the camera with the controls set while stopped.
  absl::Status StartCamera() {
    lc::ControlList start_controls(camera_->controls());
    {
      std::lock_guard control_lock(control_mutex_);
      std::lock_guard lock(link_->mutex);
      start_controls.merge(link_->pending);  // controls set while stopped
      link_->pending.clear();
    }
    if (int error = camera_->start(&start_controls); error < 0) {
      return StatusFromErrno(error, fmt::format("starting camera {}", info_.uri));
    }
    return absl::OkStatus();
  }

  // Start, step 4: the started stream becomes this source's, with a new
  // request link; the requests are queued next.
  void AdoptStream(const Configured& configured, StreamBuffers buffers) {
    auto link = std::make_shared<RequestLink>();
    link->camera = camera_;
    {
      std::lock_guard lock(done_mutex_);
      done_.clear();
    }
    stream_ = configured.stream;
    format_ = configured.format;
    width_ = configured.width;
    height_ = configured.height;
    stride_ = configured.stride;
    allocator_ = std::move(buffers.allocator);
    requests_ = std::move(buffers.requests);
    mappings_ = std::move(buffers.mappings);
    {
      std::lock_guard lock(control_mutex_);
      {
        // Controls set since StartCamera took them go with the next request.
        std::lock_guard old_lock(link_->mutex);
        link->pending.merge(link_->pending);
        link_->pending.clear();
      }
      link_ = std::move(link);
      active_ = {format_->delivers, width_, height_, 0};
      if (auto it = values_.find(std::string(controls::kFrameRate)); it != values_.end()) {
        active_.fps = it->second;
      }
    }
    started_ = true;
    sequence_high_ = 0;
    last_sequence_low_.reset();
  }

  absl::Status LostError() const {
    return absl::UnavailableError(
        fmt::format("camera {} was disconnected (libcamera); reopen it", info_.uri));
  }

  const ControlSpec* FindSpec(std::string_view name) const {
    for (const ControlSpec& spec : controls_) {
      if (spec.info.name == name) return &spec;
    }
    return nullptr;
  }

  // libcamera's threads: record, wake Grab, nothing else.
  void OnRequestCompleted(lc::Request* request) {
    {
      std::lock_guard lock(done_mutex_);
      done_.push_back({request, MonotonicNowNs()});
    }
    done_cv_.notify_one();
  }

  void OnDisconnected() {
    {
      std::lock_guard lock(done_mutex_);
      disconnected_ = true;
    }
    done_cv_.notify_all();
  }

  // The frame of a completed request, or nullopt when it failed (requeued).
  std::optional<Frame> ToFrame(lc::Request* request, int64_t host_ns) {
    const lc::FrameBuffer* buffer = request->findBuffer(stream_);
    auto mapping = buffer != nullptr ? mappings_.find(buffer) : mappings_.end();
    if (buffer == nullptr || mapping == mappings_.end() ||
        buffer->metadata().status != lc::FrameMetadata::FrameSuccess ||
        buffer->metadata().planes().empty() || mapping->second->size() == 0) {
      ++failed_frames_;
      Requeue(*link_, request);
      return std::nullopt;
    }
    const lc::FrameMetadata& metadata = buffer->metadata();
    const uint8_t* pixels = mapping->second->plane(0);
    const size_t mapped = mapping->second->plane_length(0);
    const size_t used = std::min<size_t>(metadata.planes()[0].bytesused, mapped);

    Frame frame;
    frame.width = width_;
    frame.height = height_;
    frame.format = format_->delivers;
    // FrameMetadata::sequence is 32 bits; it wraps after years, but cheaply handled.
    if (last_sequence_low_ && metadata.sequence < *last_sequence_low_) sequence_high_ += 1ULL << 32;
    last_sequence_low_ = metadata.sequence;
    frame.sequence = sequence_high_ | metadata.sequence;
    frame.device_timestamp_ns =
        request->metadata().get(lc_controls::SensorTimestamp).value_or(int64_t(metadata.timestamp));
    frame.host_timestamp_ns = host_ns;
    RecordMetadata(request->metadata());

    if (format_->delivers == PixelFormat::kMjpeg) {
      frame.stride = 0;
      frame.size_bytes = used;
    } else {
      const size_t row = size_t(format_->bytes_per_pixel) * size_t(width_);
      const size_t needed = size_t(stride_) * size_t(height_ - 1) + row;
      if (used < needed || stride_ < int(row)) {
        ++failed_frames_;
        Requeue(*link_, request);
        return std::nullopt;
      }
      if (format_->conversion != Conversion::kNone) {
        frame.stride = PackedStride(format_->delivers, width_);
        frame.size_bytes = size_t(frame.stride) * size_t(height_);
        std::shared_ptr<uint8_t> out = pool_->Acquire(frame.size_bytes);
        for (int y = 0; y < height_; ++y) {
          const uint8_t* in_row = pixels + size_t(y) * size_t(stride_);
          uint8_t* out_row = out.get() + size_t(y) * size_t(frame.stride);
          if (format_->conversion == Conversion::kRescale16) {
            RescaleRowToMono16(in_row, width_, format_->significant_bits, out_row);
          } else {
            for (int x = 0; x < width_; ++x) std::memcpy(out_row + 3 * x, in_row + 4 * x, 3);
          }
        }
        frame.data = std::move(out);
        Requeue(*link_, request);
        ++frames_delivered_;
        return frame;
      }
      frame.stride = stride_;
      frame.size_bytes = std::min(used, size_t(stride_) * size_t(height_));
    }
    std::shared_ptr<RequestLink> link;
    {
      std::lock_guard lock(control_mutex_);
      link = link_;
    }
    frame.data = std::shared_ptr<const uint8_t>(
        pixels, RequestReturn{std::move(link), request, mapping->second});
    ++frames_delivered_;
    return frame;
  }

  // The values the frame was taken with, for GetControl.
  void RecordMetadata(const lc::ControlList& metadata) {
    std::lock_guard lock(control_mutex_);
    if (auto exposure = metadata.get(lc_controls::ExposureTime)) {
      values_[std::string(controls::kExposureUs)] = *exposure;
    }
    if (auto gain = metadata.get(lc_controls::AnalogueGain)) {
      values_[std::string(controls::kGainDb)] = GainDbFromAnalogueGain(*gain);
    }
    if (auto duration = metadata.get(lc_controls::FrameDuration)) {
      values_[std::string(controls::kFrameRate)] = FpsFromFrameDurationUs(*duration);
    }
    if (auto position = metadata.get(lc_controls::LensPosition)) {
      values_[std::string(controls::kFocus)] = *position;
    }
  }

  // Declared first, destroyed last: the manager outlives the camera.
  const std::shared_ptr<ManagerHandle> manager_;
  const std::shared_ptr<lc::Camera> camera_;
  const CameraInfo info_;
  const SourceOptions options_;
  const std::vector<ControlSpec> controls_;
  std::shared_ptr<BufferPool> pool_;

  // The grabber thread's (Start, Grab, Stop).
  bool started_ = false;
  lc::Stream* stream_ = nullptr;
  const LibcameraFormatInfo* format_ = nullptr;
  int width_ = 0, height_ = 0, stride_ = 0;
  std::unique_ptr<lc::FrameBufferAllocator> allocator_;
  std::vector<std::unique_ptr<lc::Request>> requests_;
  std::map<const lc::FrameBuffer*, std::shared_ptr<compat::MappedPlanes>> mappings_;
  uint64_t sequence_high_ = 0;
  std::optional<uint32_t> last_sequence_low_;

  // Guards link_ (the pointer), active_ and values_.
  mutable std::mutex control_mutex_;
  std::shared_ptr<RequestLink> link_;
  StreamConfig active_;
  std::map<std::string, double> values_;  // last set, or from the latest frame's metadata

  // Filled by libcamera's threads.
  std::mutex done_mutex_;
  std::condition_variable done_cv_;
  std::deque<Completed> done_;
  std::atomic<bool> disconnected_{false};

  std::atomic<uint64_t> frames_delivered_{0};
  std::atomic<uint64_t> failed_frames_{0};
  std::atomic<uint64_t> configs_adjusted_{0};
};

}  // namespace

CameraInfo DescribeCamera(lc::Camera& camera, lc::StreamRole role) {
  CameraInfo info;
  info.uri = "libcamera:" + camera.id();
  info.backend = "libcamera";
  info.model = camera.properties().get(lc::properties::Model).value_or(camera.id());
  info.serial = camera.id();  // libcamera has no serial numbers; the id is stable
  double max_fps = 0;
  if (const lc::ControlInfo* limits =
          FindInfo(camera.controls(), lc_controls::FrameDurationLimits)) {
    if (std::optional<double> shortest = ScalarOf(limits->min())) {
      max_fps = FpsFromFrameDurationUs(int64_t(*shortest));
    }
  }
  std::unique_ptr<lc::CameraConfiguration> configuration =
      compat::GenerateConfiguration(camera, role);
  if (configuration == nullptr || configuration->empty()) return info;
  const lc::StreamFormats& formats = configuration->at(0).formats();
  for (const lc::PixelFormat& pixel_format : formats.pixelformats()) {
    const LibcameraFormatInfo* known =
        FindLibcameraFormat({pixel_format.fourcc(), pixel_format.modifier()});
    if (known == nullptr) continue;
    lc::Size largest = formats.range(pixel_format).max;
    for (const lc::Size& size : formats.sizes(pixel_format)) {
      if (uint64_t(size.width) * size.height > uint64_t(largest.width) * largest.height) {
        largest = size;
      }
    }
    auto same =
        std::find_if(info.formats.begin(), info.formats.end(),
                     [&](const FormatDescriptor& f) { return f.format == known->delivers; });
    if (same == info.formats.end()) {
      info.formats.push_back({known->delivers, int(largest.width), int(largest.height), max_fps});
    }
  }
  return info;
}

absl::StatusOr<std::unique_ptr<FrameSource>> MakeLibcameraSource(
    std::shared_ptr<ManagerHandle> manager, std::shared_ptr<lc::Camera> camera, std::string uri,
    SourceOptions options) {
  if (int error = camera->acquire(); error < 0) {
    return StatusFromErrno(error, fmt::format("acquiring camera {}", uri));
  }
  CameraInfo info = DescribeCamera(*camera, options.role);
  info.uri = std::move(uri);
  return std::make_unique<LibcameraSource>(std::move(manager), std::move(camera), std::move(info),
                                           options);
}

}  // namespace iris::drivers::libcam
