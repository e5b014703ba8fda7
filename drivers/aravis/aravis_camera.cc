#include "aravis_camera.h"

#include <fmt/format.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <mutex>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include "errors.h"
#include "iris/drivers/aravis/frame_ids.h"
#include "iris/drivers/aravis/pixel_formats.h"

namespace iris::drivers::aravis {
namespace {

// How often a blocked Grab looks whether the camera was lost.
constexpr absl::Duration kPopSlice = absl::Milliseconds(50);

int64_t RealtimeNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// Events Aravis signals from its own threads (the GigE Vision heartbeat).
// The handlers only record them; Grab acts on them.
struct DeviceEvents {
  std::atomic<bool> control_lost{false};
};

void OnControlLost(ArvDevice* /*device*/, gpointer data) {
  (*static_cast<std::shared_ptr<DeviceEvents>*>(data))->control_lost = true;
}

void DeleteDeviceEvents(gpointer data, GClosure* /*closure*/) {
  delete static_cast<std::shared_ptr<DeviceEvents>*>(data);
}

// What a Frame needs to give its buffer back: the stream it came from while
// that stream runs. One per stream (a restart makes a new one, so an old
// frame never lands in a new stream of another payload size).
struct StreamLink {
  std::mutex mutex;
  ArvStream* stream = nullptr;  // a reference of its own while running; null once stopped
};

// The deleter of a zero-copy Frame's pixels.
struct BufferReturn {
  std::shared_ptr<StreamLink> link;
  ArvBuffer* buffer;

  void operator()(const uint8_t* /*pixels*/) const {
    std::lock_guard lock(link->mutex);
    if (link->stream != nullptr) {
      arv_stream_push_buffer(link->stream, buffer);  // the stream takes the reference
    } else {
      g_object_unref(buffer);
    }
  }
};

// Adds a stream's counters to `stats`.
void AddStreamStatistics(ArvStream* stream, std::map<std::string, uint64_t>* stats) {
  guint64 completed = 0, failures = 0, underruns = 0;
  arv_stream_get_statistics(stream, &completed, &failures, &underruns);
  (*stats)["completed_buffers"] += completed;
  (*stats)["failures"] += failures;
  (*stats)["underruns"] += underruns;
  if (ARV_IS_GV_STREAM(stream)) {
    guint64 resent = 0, missing = 0;
    arv_gv_stream_get_statistics(ARV_GV_STREAM(stream), &resent, &missing);
    (*stats)["resent_packets"] += resent;
    (*stats)["missing_packets"] += missing;
  }
  // Aravis's other counters under their own names; skip the ones above.
  static constexpr std::string_view kAlreadyThere[] = {
      "n_completed_buffers", "n_failures", "n_underruns", "n_resent_packets", "n_missing_packets"};
  const guint n = arv_stream_get_n_infos(stream);
  for (guint i = 0; i < n; ++i) {
    const char* name = arv_stream_get_info_name(stream, i);
    if (name == nullptr || arv_stream_get_info_type(stream, i) != G_TYPE_UINT64) continue;
    if (std::find(std::begin(kAlreadyThere), std::end(kAlreadyThere), name) !=
        std::end(kAlreadyThere)) {
      continue;
    }
    (*stats)[name] += arv_stream_get_info_uint64(stream, i);
  }
}

enum class ControlKind {
  kNumber,           // a Float or Integer feature
  kAutoEnum,         // Off (0) / Continuous (1)
  kTriggerMode,      // TriggerMode Off (0) / On with TriggerSource Software (1)
  kTriggerSoftware,  // a command
};

struct FeatureControl {
  ControlInfo info;
  ControlKind kind = ControlKind::kNumber;
  std::string feature;
  bool is_float = true;
};

// --- GenICam feature access; callers serialise (GenICam is not thread-safe).

bool HasFeature(ArvCamera* camera, const char* feature) {
  GErrorPtr error;
  const bool available = arv_camera_is_feature_available(camera, feature, error.out());
  return available && !error;
}

bool IsFloatFeature(ArvCamera* camera, const char* feature) {
  ArvGcNode* node = arv_device_get_feature(arv_camera_get_device(camera), feature);
  return node != nullptr && ARV_IS_GC_FLOAT(node);
}

bool IsIntegerFeature(ArvCamera* camera, const char* feature) {
  ArvGcNode* node = arv_device_get_feature(arv_camera_get_device(camera), feature);
  return node != nullptr && ARV_IS_GC_INTEGER(node);
}

// The first of `features` the camera has.
std::optional<std::string> FirstFeature(ArvCamera* camera,
                                        std::initializer_list<const char*> features) {
  for (const char* feature : features) {
    if (HasFeature(camera, feature)) return std::string(feature);
  }
  return std::nullopt;
}

// Reads the bounds (and step for integers) of a kNumber control.
void ReadBounds(ArvCamera* camera, FeatureControl* control) {
  GErrorPtr error;
  if (control->is_float) {
    double min = 0, max = 0;
    arv_camera_get_float_bounds(camera, control->feature.c_str(), &min, &max, error.out());
    if (!error) {
      control->info.min = min;
      control->info.max = max;
    }
  } else {
    gint64 min = 0, max = 0;
    arv_camera_get_integer_bounds(camera, control->feature.c_str(), &min, &max, error.out());
    if (!error) {
      control->info.min = double(min);
      control->info.max = double(max);
    }
    const gint64 step =
        arv_camera_get_integer_increment(camera, control->feature.c_str(), error.out());
    control->info.step = !error && step > 1 ? double(step) : 0;
  }
}

std::optional<FeatureControl> NumberControl(ArvCamera* camera, std::string_view name,
                                            std::initializer_list<const char*> features,
                                            std::string_view unit) {
  std::optional<std::string> feature = FirstFeature(camera, features);
  if (!feature) return std::nullopt;
  FeatureControl control;
  control.info.name = std::string(name);
  control.info.unit = std::string(unit);
  control.kind = ControlKind::kNumber;
  control.feature = *feature;
  control.is_float = IsFloatFeature(camera, feature->c_str());
  if (!control.is_float && !IsIntegerFeature(camera, feature->c_str())) return std::nullopt;
  ReadBounds(camera, &control);
  GErrorPtr error;
  control.info.default_value =
      control.is_float ? arv_camera_get_float(camera, feature->c_str(), error.out())
                       : double(arv_camera_get_integer(camera, feature->c_str(), error.out()));
  if (error) control.info.default_value = control.info.min;
  return control;
}

FeatureControl BinaryControl(std::string_view name, ControlKind kind, std::string feature,
                             double default_value) {
  FeatureControl control;
  control.info = {std::string(name), 0, 1, 1, default_value, ""};
  control.kind = kind;
  control.feature = std::move(feature);
  return control;
}

std::vector<FeatureControl> DiscoverControls(ArvCamera* camera) {
  std::vector<FeatureControl> found;
  auto add = [&found](std::optional<FeatureControl> control) {
    if (control) found.push_back(std::move(*control));
  };
  add(NumberControl(camera, controls::kExposureUs, {"ExposureTime", "ExposureTimeAbs"}, "us"));
  if (HasFeature(camera, "ExposureAuto")) {
    GErrorPtr error;
    const char* mode = arv_camera_get_string(camera, "ExposureAuto", error.out());
    const bool is_auto = !error && mode != nullptr && std::string_view(mode) != "Off";
    found.push_back(
        BinaryControl(controls::kAutoExposure, ControlKind::kAutoEnum, "ExposureAuto", is_auto));
  }
  if (HasFeature(camera, "Gain")) {
    add(NumberControl(camera, controls::kGainDb, {"Gain"}, "dB"));
  } else {
    add(NumberControl(camera, "gain_raw", {"GainRaw"}, ""));
  }
  add(NumberControl(camera, controls::kFrameRate,
                    {"AcquisitionFrameRate", "AcquisitionFrameRateAbs"}, "fps"));
  if (HasFeature(camera, "TriggerMode")) {
    found.push_back(
        BinaryControl(controls::kTriggerMode, ControlKind::kTriggerMode, "TriggerMode", 0));
  }
  if (HasFeature(camera, "TriggerSoftware")) {
    found.push_back(BinaryControl(controls::kTriggerSoftware, ControlKind::kTriggerSoftware,
                                  "TriggerSoftware", 0));
  }
  return found;
}

// The camera's pixel formats: PFNC values and names, in the same order.
struct AvailableFormats {
  std::vector<uint32_t> values;
  std::vector<std::string> names;
};

AvailableFormats ReadAvailableFormats(ArvCamera* camera) {
  AvailableFormats formats;
  GErrorPtr error;
  guint n = 0;
  GFreePtr<gint64> values(arv_camera_dup_available_pixel_formats(camera, &n, error.out()));
  if (error || values == nullptr) return formats;
  for (guint i = 0; i < n; ++i) formats.values.push_back(uint32_t(values.get()[i]));
  guint n_names = 0;
  GFreePtr<const char*> names(
      arv_camera_dup_available_pixel_formats_as_strings(camera, &n_names, error.out()));
  for (guint i = 0; i < n; ++i) {
    const char* name = !error && names != nullptr && i < n_names ? names.get()[i] : nullptr;
    formats.names.push_back(name != nullptr ? name : fmt::format("0x{:08X}", formats.values[i]));
  }
  return formats;
}

// "Mono8 (mono8), Mono12Packed (not supported), ..."
std::string DescribeOffered(const AvailableFormats& formats) {
  std::string text;
  for (size_t i = 0; i < formats.values.size(); ++i) {
    const GenicamPixelFormat* known = FindGenicamFormat(formats.values[i]);
    text += fmt::format("{}{} ({})", text.empty() ? "" : ", ", formats.names[i],
                        known != nullptr ? PixelFormatName(known->delivers) : "not supported");
  }
  return text.empty() ? "no pixel formats" : text;
}

// The process's open Aravis cameras by model and serial, so that listings can
// describe them without opening them a second time (which a GigE Vision
// camera refuses, slowly).
struct OpenCameraTable {
  std::mutex mutex;
  std::multimap<std::pair<std::string, std::string>, CameraInfo> cameras;
};

OpenCameraTable& OpenCameras() {
  static OpenCameraTable* const table = new OpenCameraTable;
  return *table;
}

class AravisSource final : public FrameSource {
 public:
  AravisSource(GObjectPtr<ArvCamera> camera, CameraInfo info, StreamOptions options)
      : info_(std::move(info)),
        options_(options),
        is_gv_(arv_camera_is_gv_device(camera.get())),
        events_(std::make_shared<DeviceEvents>()),
        camera_(std::move(camera)),
        controls_(DiscoverControls(camera_.get())),
        unwrapper_(arv_camera_is_uv_device(camera_.get())
                       ? FrameIdUnwrapper::IdWidth::k64Bit
                       : FrameIdUnwrapper::IdWidth::k16BitSkipZero),
        pool_(BufferPool::Create(4)),
        link_(std::make_shared<StreamLink>()) {
    control_lost_handler_ = g_signal_connect_data(
        arv_camera_get_device(camera_.get()), "control-lost", G_CALLBACK(OnControlLost),
        new std::shared_ptr<DeviceEvents>(events_), DeleteDeviceEvents, GConnectFlags(0));
    std::lock_guard lock(control_mutex_);
    active_ = ReadActiveConfigLocked();
    std::lock_guard table_lock(OpenCameras().mutex);
    table_entry_ = OpenCameras().cameras.emplace(std::pair(info_.model, info_.serial), info_);
  }

  ~AravisSource() override {
    Stop();
    {
      std::lock_guard table_lock(OpenCameras().mutex);
      OpenCameras().cameras.erase(table_entry_);
    }
    // A handler running now keeps its data until it returns (GClosure).
    g_signal_handler_disconnect(arv_camera_get_device(camera_.get()), control_lost_handler_);
  }

  const CameraInfo& Info() const override { return info_; }

  absl::Status Start(const StreamConfig& config) override {
    Stop();
    if (events_->control_lost) return LostError();
    std::lock_guard lock(control_mutex_);
    ArvCamera* camera = camera_.get();
    if (absl::Status status = ApplyFormatLocked(config); !status.ok()) return status;
    if (config.fps > 0) {
      if (absl::Status status = SetFrameRateLocked(config.fps); !status.ok()) return status;
    }
    GErrorPtr error;
    if (is_gv_ && options_.packet_size > 0) {
      arv_camera_gv_set_packet_size(camera, options_.packet_size, error.out());
      if (error) {
        return StatusFromGError(error.get(), fmt::format("setting packet size {} on camera {}",
                                                         options_.packet_size, info_.uri));
      }
    }
    const guint payload = arv_camera_get_payload(camera, error.out());
    if (error || payload == 0) {
      return error ? StatusFromGError(error.get(), Where("reading the payload size of"))
                   : absl::InternalError(
                         fmt::format("camera {} reports a payload of 0 bytes", info_.uri));
    }
    GObjectPtr<ArvStream> stream = GObjectPtr<ArvStream>::Adopt(
        arv_camera_create_stream(camera, nullptr, nullptr, error.out()));
    if (!stream) return StatusFromGError(error.get(), Where("creating a stream from"));
    if (ARV_IS_GV_STREAM(stream.get())) {
      // Aravis leaves the socket at the system's default receive buffer
      // (about 200 kB on Linux), less than one frame of most cameras: a
      // burst overflows it. Room for a few frames (the kernel caps it at
      // net.core.rmem_max).
      const guint64 socket_buffer = std::min<guint64>(guint64(payload) * 4, 64u << 20);
      g_object_set(stream.get(), "packet-resend",
                   options_.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS
                                          : ARV_GV_STREAM_PACKET_RESEND_NEVER,
                   "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
                   gint(socket_buffer), nullptr);
    }
    for (int i = 0; i < options_.buffers; ++i) {
      arv_stream_push_buffer(stream.get(), arv_buffer_new_allocate(payload));
    }
    arv_camera_set_acquisition_mode(camera, ARV_ACQUISITION_MODE_CONTINUOUS, error.out());
    error.clear();  // not every camera has AcquisitionMode; Continuous is the default
    arv_camera_start_acquisition(camera, error.out());
    if (error) return StatusFromGError(error.get(), Where("starting acquisition on"));

    active_ = ReadActiveConfigLocked();
    auto link = std::make_shared<StreamLink>();
    link->stream = ARV_STREAM(g_object_ref(stream.get()));
    {
      std::lock_guard stats_lock(stats_mutex_);
      link_ = std::move(link);
    }
    stream_ = std::move(stream);
    streaming_ = true;
    unwrapper_.Reset();
    return absl::OkStatus();
  }

  StreamConfig ActiveConfig() const override {
    std::lock_guard lock(control_mutex_);
    return active_;
  }

  absl::StatusOr<Frame> Grab(absl::Duration timeout) override {
    if (!streaming_) {
      return absl::FailedPreconditionError(
          fmt::format("Grab() before Start() on camera {}", info_.uri));
    }
    // On the monotonic clock: a wall clock set back must not stretch the wait.
    const int64_t deadline_ns = MonotonicClock()->DeadlineNs(timeout);
    while (true) {
      if (events_->control_lost) return LostError();
      const absl::Duration left = absl::Nanoseconds(deadline_ns - MonotonicNowNs());
      if (left <= absl::ZeroDuration()) {
        return absl::DeadlineExceededError(fmt::format("no frame from camera {} within {}",
                                                       info_.uri, absl::FormatDuration(timeout)));
      }
      ArvBuffer* buffer = arv_stream_timeout_pop_buffer(
          stream_.get(), guint64(absl::ToInt64Microseconds(std::min(left, kPopSlice))));
      if (buffer == nullptr) continue;
      if (arv_buffer_get_status(buffer) != ARV_BUFFER_STATUS_SUCCESS) {
        Reject(buffer);  // incomplete: never handed on
        continue;
      }
      std::optional<absl::StatusOr<Frame>> frame = ToFrame(buffer);
      if (frame) return *std::move(frame);
    }
  }

  void Stop() override {
    if (!streaming_) return;
    streaming_ = false;
    {
      std::lock_guard lock(control_mutex_);
      // A lost camera would only time out (seconds per command).
      if (!events_->control_lost) {
        GErrorPtr error;
        arv_camera_stop_acquisition(camera_.get(), error.out());
      }
    }
    ArvStream* released = nullptr;
    {
      std::lock_guard stats_lock(stats_mutex_);
      std::lock_guard lock(link_->mutex);
      if (link_->stream != nullptr) AddStreamStatistics(link_->stream, &closed_stream_stats_);
      released = std::exchange(link_->stream, nullptr);
    }
    if (released != nullptr) g_object_unref(released);
    // Frees the buffers still queued; frames handed out keep theirs.
    stream_.reset();
  }

  std::vector<ControlInfo> Controls() const override {
    std::lock_guard lock(control_mutex_);
    std::vector<ControlInfo> infos;
    for (const FeatureControl& control : controls_) infos.push_back(control.info);
    return infos;
  }

  absl::StatusOr<double> GetControl(std::string_view name) const override {
    std::lock_guard lock(control_mutex_);
    const FeatureControl* control = FindControlLocked(name);
    if (control == nullptr) return UnknownControlError(name, InfosLocked());
    if (events_->control_lost) return LostError();
    return ReadLocked(*control);
  }

  absl::Status SetControl(std::string_view name, double value) override {
    std::lock_guard lock(control_mutex_);
    const FeatureControl* control = FindControlLocked(name);
    if (control == nullptr) return UnknownControlError(name, InfosLocked());
    if (absl::Status status = CheckControlRange(control->info, value); !status.ok()) return status;
    if (control->kind != ControlKind::kNumber && value != 0 && value != 1) {
      return absl::OutOfRangeError(
          fmt::format("control {} = {}: expected 0 or 1", control->info.name, value));
    }
    if (events_->control_lost) return LostError();
    absl::Status status = WriteLocked(*control, value);
    if (status.ok()) {
      for (FeatureControl& c : controls_) {
        if (c.kind == ControlKind::kNumber) ReadBounds(camera_.get(), &c);
      }
    }
    return status;
  }

  std::map<std::string, uint64_t> Statistics() const override {
    std::map<std::string, uint64_t> stats;
    {
      std::lock_guard stats_lock(stats_mutex_);
      stats = closed_stream_stats_;
      std::lock_guard lock(link_->mutex);
      if (link_->stream != nullptr) AddStreamStatistics(link_->stream, &stats);
    }
    stats["frames_delivered"] = frames_delivered_.load();
    stats["buffers_rejected"] = buffers_rejected_.load();
    stats["control_lost"] = events_->control_lost ? 1 : 0;
    return stats;
  }

 private:
  std::string Where(std::string_view doing) const {
    return fmt::format("{} camera {}", doing, info_.uri);
  }

  absl::Status LostError() const {
    return absl::UnavailableError(fmt::format(
        "camera {} stopped answering (Aravis lost its control channel); reopen it", info_.uri));
  }

  void Reject(ArvBuffer* buffer) {
    ++buffers_rejected_;
    arv_stream_push_buffer(stream_.get(), buffer);
  }

  // The frame of a complete buffer, taking the buffer; nullopt when the
  // buffer holds no usable image (rejected and requeued).
  std::optional<absl::StatusOr<Frame>> ToFrame(ArvBuffer* buffer) {
    size_t size = 0;
    const auto* pixels = static_cast<const uint8_t*>(arv_buffer_get_image_data(buffer, &size));
    const int width = arv_buffer_get_image_width(buffer);
    const int height = arv_buffer_get_image_height(buffer);
    const uint32_t pfnc = uint32_t(arv_buffer_get_image_pixel_format(buffer));
    const GenicamPixelFormat* format = FindGenicamFormat(pfnc);
    if (format == nullptr) {
      Reject(buffer);
      return absl::StatusOr<Frame>(absl::FailedPreconditionError(
          fmt::format("camera {} sent pixel format 0x{:08X}, which Iris does not take (was "
                      "PixelFormat changed by another application?)",
                      info_.uri, pfnc)));
    }
    gint x_padding = 0, y_padding = 0;
    arv_buffer_get_image_padding(buffer, &x_padding, &y_padding);
    const int packed = PackedStride(format->delivers, width);
    const int stride = packed + std::max(x_padding, 0);
    const size_t needed = height > 0 ? size_t(stride) * size_t(height - 1) + size_t(packed) : 0;
    if (pixels == nullptr || width <= 0 || height <= 0 || size < needed) {
      Reject(buffer);
      return std::nullopt;
    }

    Frame frame;
    frame.width = width;
    frame.height = height;
    frame.format = format->delivers;
    frame.sequence = unwrapper_.Next(arv_buffer_get_frame_id(buffer));
    frame.device_timestamp_ns = int64_t(arv_buffer_get_timestamp(buffer));
    // Aravis stamps arrival in wall-clock time; move it onto CLOCK_MONOTONIC.
    frame.host_timestamp_ns = ArrivalOnMonotonicClock(
        MonotonicNowNs(), RealtimeNowNs(), int64_t(arv_buffer_get_system_timestamp(buffer)));

    if (NeedsRescale(*format)) {
      frame.stride = packed;
      frame.size_bytes = size_t(packed) * size_t(height);
      std::shared_ptr<uint8_t> out = pool_->Acquire(frame.size_bytes);
      for (int y = 0; y < height; ++y) {
        RescaleToMono16(pixels + size_t(y) * size_t(stride), size_t(width),
                        format->significant_bits, out.get() + size_t(y) * size_t(packed));
      }
      frame.data = std::move(out);
      arv_stream_push_buffer(stream_.get(), buffer);
    } else {
      frame.stride = stride;
      frame.size_bytes = std::min(size, size_t(stride) * size_t(height));
      std::shared_ptr<StreamLink> link;
      {
        std::lock_guard stats_lock(stats_mutex_);
        link = link_;
      }
      frame.data = std::shared_ptr<const uint8_t>(pixels, BufferReturn{std::move(link), buffer});
    }
    ++frames_delivered_;
    return absl::StatusOr<Frame>(std::move(frame));
  }

  StreamConfig ReadActiveConfigLocked() const {
    ArvCamera* camera = camera_.get();
    StreamConfig config;
    GErrorPtr error;
    const GenicamPixelFormat* format =
        FindGenicamFormat(uint32_t(arv_camera_get_pixel_format(camera, error.out())));
    if (!error && format != nullptr) config.format = format->delivers;
    gint x = 0, y = 0, width = 0, height = 0;
    arv_camera_get_region(camera, &x, &y, &width, &height, error.out());
    if (!error) {
      config.width = width;
      config.height = height;
    }
    if (const FeatureControl* rate = FindControlLocked(controls::kFrameRate)) {
      absl::StatusOr<double> fps = ReadLocked(*rate);
      if (fps.ok()) config.fps = *fps;
    }
    return config;
  }

  absl::Status ApplyFormatLocked(const StreamConfig& config) {
    ArvCamera* camera = camera_.get();
    const AvailableFormats available = ReadAvailableFormats(camera);
    GErrorPtr error;
    const uint32_t current = uint32_t(arv_camera_get_pixel_format(camera, error.out()));
    const GenicamPixelFormat* chosen = nullptr;
    if (config.format) {
      std::vector<const GenicamPixelFormat*> candidates =
          FormatsDelivering(*config.format, available.values);
      if (candidates.empty()) {
        return absl::InvalidArgumentError(fmt::format("camera {} cannot deliver {}; it offers {}",
                                                      info_.uri, PixelFormatName(*config.format),
                                                      DescribeOffered(available)));
      }
      chosen = candidates.front();
      for (const GenicamPixelFormat* candidate : candidates) {
        if (candidate->pfnc == current) chosen = candidate;  // no change needed
      }
    } else {
      chosen = FindGenicamFormat(current);
      for (size_t i = 0; chosen == nullptr && i < available.values.size(); ++i) {
        chosen = FindGenicamFormat(available.values[i]);
      }
      if (chosen == nullptr) {
        return absl::FailedPreconditionError(
            fmt::format("camera {} offers no pixel format Iris takes: {}", info_.uri,
                        DescribeOffered(available)));
      }
    }
    if (chosen->pfnc != current) {
      arv_camera_set_pixel_format(camera, ArvPixelFormat(chosen->pfnc), error.out());
      if (error) {
        return StatusFromGError(error.get(), fmt::format("setting PixelFormat {} on camera {}",
                                                         chosen->name, info_.uri));
      }
    }
    if (config.width <= 0 && config.height <= 0) return absl::OkStatus();

    gint x = 0, y = 0, width = 0, height = 0;
    arv_camera_get_region(camera, &x, &y, &width, &height, error.out());
    gint min_w = 0, max_w = 0, min_h = 0, max_h = 0;
    arv_camera_get_width_bounds(camera, &min_w, &max_w, error.out());
    arv_camera_get_height_bounds(camera, &min_h, &max_h, error.out());
    const gint step_w = std::max(arv_camera_get_width_increment(camera, nullptr), 1);
    const gint step_h = std::max(arv_camera_get_height_increment(camera, nullptr), 1);
    if (error) return StatusFromGError(error.get(), Where("reading the image size of"));
    const int want_w = config.width > 0 ? config.width : width;
    const int want_h = config.height > 0 ? config.height : height;
    if (want_w < min_w || want_w > max_w || want_h < min_h || want_h > max_h) {
      return absl::InvalidArgumentError(fmt::format(
          "camera {} cannot stream {}x{}; width {}..{} (step {}), height {}..{} (step {})",
          info_.uri, want_w, want_h, min_w, max_w, step_w, min_h, max_h, step_h));
    }
    // Onto the camera's grid; the granted size shows in ActiveConfig().
    const int grid_w = min_w + (want_w - min_w) / step_w * step_w;
    const int grid_h = min_h + (want_h - min_h) / step_h * step_h;
    arv_camera_set_region(camera, 0, 0, grid_w, grid_h, error.out());
    if (error) {
      return StatusFromGError(error.get(), fmt::format("setting the image to {}x{} on camera {}",
                                                       grid_w, grid_h, info_.uri));
    }
    return absl::OkStatus();
  }

  absl::Status SetFrameRateLocked(double fps) {
    const FeatureControl* rate = FindControlLocked(controls::kFrameRate);
    if (rate == nullptr) {
      return absl::InvalidArgumentError(fmt::format(
          "camera {} has no frame-rate feature (AcquisitionFrameRate); stream with fps 0",
          info_.uri));
    }
    if (absl::Status status = CheckControlRange(rate->info, fps); !status.ok()) return status;
    return WriteLocked(*rate, fps);
  }

  const FeatureControl* FindControlLocked(std::string_view name) const {
    for (const FeatureControl& control : controls_) {
      if (control.info.name == name) return &control;
    }
    return nullptr;
  }

  std::vector<ControlInfo> InfosLocked() const {
    std::vector<ControlInfo> infos;
    for (const FeatureControl& control : controls_) infos.push_back(control.info);
    return infos;
  }

  std::string GetStringLocked(const char* feature, GErrorPtr& error) const {
    const char* value = arv_camera_get_string(camera_.get(), feature, error.out());
    return value != nullptr ? value : "";
  }

  absl::StatusOr<double> ReadLocked(const FeatureControl& control) const {
    ArvCamera* camera = camera_.get();
    const char* feature = control.feature.c_str();
    GErrorPtr error;
    double value = 0;
    switch (control.kind) {
      case ControlKind::kNumber:
        value = control.is_float ? arv_camera_get_float(camera, feature, error.out())
                                 : double(arv_camera_get_integer(camera, feature, error.out()));
        break;
      case ControlKind::kAutoEnum:
        value = GetStringLocked(feature, error) == "Off" ? 0 : 1;
        break;
      case ControlKind::kTriggerMode:
        SelectFrameStartLocked();
        value = GetStringLocked(feature, error) == "On" ? 1 : 0;
        break;
      case ControlKind::kTriggerSoftware:
        return 0.0;  // a command, not a state
    }
    if (error) {
      return StatusFromGError(error.get(), fmt::format("reading {} ({}) on camera {}",
                                                       control.info.name, feature, info_.uri));
    }
    return value;
  }

  // TriggerMode and TriggerSource are per trigger; Iris drives FrameStart.
  void SelectFrameStartLocked() const {
    if (!HasFeature(camera_.get(), "TriggerSelector")) return;
    GErrorPtr ignored;
    arv_camera_set_string(camera_.get(), "TriggerSelector", "FrameStart", ignored.out());
  }

  absl::Status WriteLocked(const FeatureControl& control, double value) {
    ArvCamera* camera = camera_.get();
    const char* feature = control.feature.c_str();
    GErrorPtr error;
    switch (control.kind) {
      case ControlKind::kNumber:
        if (control.info.name == controls::kFrameRate &&
            HasFeature(camera, "AcquisitionFrameRateEnable")) {
          arv_camera_set_boolean(camera, "AcquisitionFrameRateEnable", TRUE, error.out());
          error.clear();
        }
        if (control.is_float) {
          arv_camera_set_float(camera, feature, value, error.out());
        } else {
          arv_camera_set_integer(camera, feature, gint64(std::llround(value)), error.out());
        }
        break;
      case ControlKind::kAutoEnum:
        arv_camera_set_string(camera, feature, value == 1 ? "Continuous" : "Off", error.out());
        break;
      case ControlKind::kTriggerMode:
        SelectFrameStartLocked();
        if (value == 1 && HasFeature(camera, "TriggerSource")) {
          arv_camera_set_string(camera, "TriggerSource", "Software", error.out());
          if (error) break;
        }
        arv_camera_set_string(camera, feature, value == 1 ? "On" : "Off", error.out());
        break;
      case ControlKind::kTriggerSoftware: {
        if (value == 0) return absl::OkStatus();
        const FeatureControl* mode = FindControlLocked(controls::kTriggerMode);
        absl::StatusOr<double> triggered = mode != nullptr ? ReadLocked(*mode) : 0.0;
        if (!triggered.ok()) return triggered.status();
        if (*triggered != 1) {
          return absl::FailedPreconditionError(
              fmt::format("{} needs {} = 1; camera {} is free-running", controls::kTriggerSoftware,
                          controls::kTriggerMode, info_.uri));
        }
        arv_camera_execute_command(camera, feature, error.out());
        break;
      }
    }
    if (error) {
      return StatusFromGError(
          error.get(), fmt::format("setting {} = {} ({}) on camera {}", control.info.name, value,
                                   feature, info_.uri));
    }
    return absl::OkStatus();
  }

  const CameraInfo info_;
  const StreamOptions options_;
  const bool is_gv_;
  const std::shared_ptr<DeviceEvents> events_;
  gulong control_lost_handler_ = 0;
  std::multimap<std::pair<std::string, std::string>, CameraInfo>::iterator table_entry_;

  // Every call into camera_ holds control_mutex_ (GenICam nodes are not
  // thread-safe); Grab touches only the stream.
  mutable std::mutex control_mutex_;
  GObjectPtr<ArvCamera> camera_;
  std::vector<FeatureControl> controls_;
  StreamConfig active_;

  // The grabber thread's (Start, Grab, Stop).
  GObjectPtr<ArvStream> stream_;
  bool streaming_ = false;
  FrameIdUnwrapper unwrapper_;
  std::shared_ptr<BufferPool> pool_;  // rescaled frames

  mutable std::mutex stats_mutex_;  // guards link_ (the pointer) and closed_stream_stats_
  std::shared_ptr<StreamLink> link_;
  std::map<std::string, uint64_t> closed_stream_stats_;  // of the streams before this one
  std::atomic<uint64_t> frames_delivered_{0};
  std::atomic<uint64_t> buffers_rejected_{0};
};

std::string CameraString(const char* (*get)(ArvCamera*, GError**), ArvCamera* camera) {
  GErrorPtr error;
  const char* value = get(camera, error.out());
  return !error && value != nullptr ? value : "";
}

}  // namespace

std::vector<FormatDescriptor> DescribeFormats(ArvCamera* camera) {
  std::vector<FormatDescriptor> formats;
  GErrorPtr error;
  gint min_w = 0, max_w = 0, min_h = 0, max_h = 0;
  arv_camera_get_width_bounds(camera, &min_w, &max_w, error.out());
  arv_camera_get_height_bounds(camera, &min_h, &max_h, error.out());
  if (error) return formats;
  double max_fps = 0;
  if (arv_camera_is_frame_rate_available(camera, nullptr)) {
    double min_fps = 0;
    arv_camera_get_frame_rate_bounds(camera, &min_fps, &max_fps, error.out());
    if (error) max_fps = 0;
  }
  for (uint32_t pfnc : ReadAvailableFormats(camera).values) {
    const GenicamPixelFormat* format = FindGenicamFormat(pfnc);
    if (format == nullptr) continue;
    const bool seen = std::any_of(formats.begin(), formats.end(), [&](const FormatDescriptor& f) {
      return f.format == format->delivers;
    });
    if (!seen) formats.push_back({format->delivers, max_w, max_h, max_fps});
  }
  return formats;
}

std::optional<CameraInfo> FindOpenCamera(const std::string& model, const std::string& serial) {
  std::lock_guard lock(OpenCameras().mutex);
  auto it = OpenCameras().cameras.find(std::pair(model, serial));
  if (it == OpenCameras().cameras.end()) return std::nullopt;
  return it->second;
}

absl::StatusOr<std::unique_ptr<FrameSource>> MakeAravisSource(GObjectPtr<ArvCamera> camera,
                                                              std::string uri,
                                                              StreamOptions options) {
  if (arv_camera_is_gv_device(camera.get()) &&
      !arv_gv_device_is_controller(ARV_GV_DEVICE(arv_camera_get_device(camera.get())))) {
    return absl::UnavailableError(
        fmt::format("camera {} is in use: another application controls it (GigE Vision "
                    "control channel); close that application and retry",
                    uri));
  }
  CameraInfo info;
  info.uri = std::move(uri);
  info.backend = "aravis";
  const std::string vendor = CameraString(arv_camera_get_vendor_name, camera.get());
  const std::string model = CameraString(arv_camera_get_model_name, camera.get());
  info.model = vendor.empty() ? model : fmt::format("{} {}", vendor, model);
  info.serial = CameraString(arv_camera_get_device_serial_number, camera.get());
  info.formats = DescribeFormats(camera.get());
  return std::make_unique<AravisSource>(std::move(camera), std::move(info), options);
}

}  // namespace iris::drivers::aravis
