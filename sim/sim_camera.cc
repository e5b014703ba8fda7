#include "iris/sim/sim_camera.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <optional>

#include "absl/status/status.h"
#include "iris/drivers/convert.h"
#include "iris/sim/renderer.h"

namespace iris::sim {
namespace {

namespace controls = drivers::controls;

constexpr std::string_view kScheme = "sim";
constexpr std::string_view kModel = "Iris synthetic camera";
constexpr double kMaxFps = 240;

// FNV-1a: stable across runs and platforms, unlike std::hash.
uint64_t Fnv1a(std::string_view text) {
  uint64_t hash = 0xcbf29ce484222325ULL;
  for (char c : text) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

drivers::CameraInfo InfoFor(const drivers::CameraUri& uri, const SimScene& scene) {
  drivers::CameraInfo info;
  info.uri = uri.ToString();
  info.backend = std::string(kScheme);
  info.model = std::string(kModel);
  info.serial = fmt::format("SIM-{:012X}", Fnv1a(info.uri) & 0xFFFFFFFFFFFFULL);
  info.formats.push_back({scene.format, scene.camera.width, scene.camera.height, kMaxFps});
  return info;
}

std::vector<drivers::ControlInfo> ControlList(const SimScene& scene) {
  return {
      {std::string(controls::kExposureUs), 10, 1e6, 0, scene.exposure_us, "us"},
      {std::string(controls::kGainDb), 0, 24, 0, scene.gain_db, "dB"},
      {std::string(controls::kFrameRate), 0.1, kMaxFps, 0, scene.fps, "fps"},
      {std::string(controls::kTriggerMode), 0, 1, 1, 0, ""},
      {std::string(controls::kTriggerSoftware), 0, 1, 1, 0, ""},
  };
}

// Frames are due at a fixed rate from the stream's start; a late Grab gets
// the newest due frame, so missed frames show as sequence gaps. In trigger
// mode each software trigger releases one frame, rendered at once.
class SimCamera : public drivers::FrameSource {
 public:
  SimCamera(drivers::CameraInfo info, std::unique_ptr<Renderer> renderer,
            std::shared_ptr<drivers::Clock> clock)
      : info_(std::move(info)),
        renderer_(std::move(renderer)),
        controls_(ControlList(renderer_->scene())),
        clock_(std::move(clock)),
        wake_(clock_->NewWaiter()),
        pool_(drivers::BufferPool::Create(8)),
        exposure_us_(scene().exposure_us),
        gain_db_(scene().gain_db),
        frame_rate_(scene().fps) {}
  ~SimCamera() override { Stop(); }

  const drivers::CameraInfo& Info() const override { return info_; }

  absl::Status Start(const drivers::StreamConfig& config) override {
    const SimScene& s = scene();
    const int w = s.camera.width, h = s.camera.height;
    const bool size_ok =
        (config.width == 0 || config.width == w) && (config.height == 0 || config.height == h);
    const bool format_ok = !config.format || *config.format == s.format;
    if (!size_ok || !format_ok) {
      return absl::InvalidArgumentError(fmt::format(
          "camera {} cannot stream {} {}x{}; it offers {} {}x{} only (set width, height and "
          "format in the sim: URI)",
          info_.uri, config.format ? drivers::PixelFormatName(*config.format) : "(any format)",
          config.width, config.height, drivers::PixelFormatName(s.format), w, h));
    }
    if (config.fps != 0 && !(config.fps >= 0.1 && config.fps <= kMaxFps)) {
      return absl::InvalidArgumentError(
          fmt::format("camera {} cannot stream at {} fps; it offers 0.1..{} fps", info_.uri,
                      config.fps, kMaxFps));
    }
    std::lock_guard lock(mutex_);
    if (config.fps > 0) frame_rate_ = config.fps;
    started_ = true;
    stream_start_ns_ = clock_->NowNs();
    free_run_origin_ns_ = stream_start_ns_;
    last_due_ns_.reset();
    next_sequence_ = 0;
    pending_triggers_ = 0;
    return absl::OkStatus();
  }

  drivers::StreamConfig ActiveConfig() const override {
    std::lock_guard lock(mutex_);
    return {scene().format, scene().camera.width, scene().camera.height, frame_rate_};
  }

  absl::StatusOr<drivers::Frame> Grab(absl::Duration timeout) override {
    std::unique_lock lock(mutex_);
    if (!started_) return absl::FailedPreconditionError("Grab() before Start()");
    const int disconnect_after = scene().disconnect_after_frames;
    if (disconnect_after > 0 && delivered_ >= uint64_t(disconnect_after)) {
      return absl::UnavailableError("camera disconnected");
    }
    const int64_t deadline_ns = clock_->DeadlineNs(timeout);
    uint64_t sequence = 0;
    int64_t due_ns = 0;
    while (true) {
      if (!started_) return absl::FailedPreconditionError("the camera was stopped during Grab()");
      const int64_t now = clock_->NowNs();
      if (trigger_mode_) {
        if (pending_triggers_ > 0) {
          --pending_triggers_;
          sequence = next_sequence_;
          due_ns = now;
          break;
        }
        if (now >= deadline_ns) {
          return absl::DeadlineExceededError(
              fmt::format("no software trigger within {}; write 1 to {} to release a frame",
                          absl::FormatDuration(timeout), controls::kTriggerSoftware));
        }
        WaitUntil(lock, deadline_ns);
        continue;
      }
      const int64_t period = PeriodNs();
      due_ns = last_due_ns_ ? *last_due_ns_ + period : free_run_origin_ns_;
      sequence = next_sequence_;
      if (now >= due_ns) {
        const int64_t missed = (now - due_ns) / period;  // late: skip to the newest frame
        due_ns += missed * period;
        sequence += uint64_t(missed);
        break;
      }
      if (now >= deadline_ns) {
        return absl::DeadlineExceededError(
            fmt::format("no frame within {}; the next is due in {:.1f} ms at {} fps",
                        absl::FormatDuration(timeout), (due_ns - now) / 1e6, frame_rate_));
      }
      WaitUntil(lock, std::min(due_ns, deadline_ns));
    }
    last_due_ns_ = due_ns;
    next_sequence_ = sequence + 1;
    ++delivered_;
    const Exposure exposure{exposure_us_, gain_db_};
    const int64_t device_ns = due_ns - stream_start_ns_;
    lock.unlock();

    drivers::Frame frame;
    const geometry::Rigid3 cam_from_board = CamFromBoardForFrame(scene(), sequence);
    if (CanReuseLastFrame(cam_from_board, exposure)) {
      frame = last_frame_->frame;  // shares the pixels: frames are immutable
      frame.sequence = sequence;
    } else {
      frame = renderer_->Render(sequence, exposure, pool_.get());
      if (frame.format != scene().format) {  // the renderer gives mono8, or mono16
        auto encoded = drivers::EncodeAs(frame, scene().format);
        if (!encoded.ok()) return encoded.status();
        frame = *std::move(encoded);
        frame.sequence = sequence;
      }
      if (IsNoiseFree()) last_frame_ = LastFrame{frame, cam_from_board, exposure};
    }
    frame.device_timestamp_ns = device_ns;
    frame.host_timestamp_ns = clock_->NowNs();
    return frame;
  }

  void Stop() override {
    std::lock_guard lock(mutex_);
    started_ = false;
    wake_->WakeAll();
  }

  std::vector<drivers::ControlInfo> Controls() const override { return controls_; }

  absl::StatusOr<double> GetControl(std::string_view name) const override {
    std::lock_guard lock(mutex_);
    if (name == controls::kExposureUs) return exposure_us_;
    if (name == controls::kGainDb) return gain_db_;
    if (name == controls::kFrameRate) return frame_rate_;
    if (name == controls::kTriggerMode) return trigger_mode_ ? 1.0 : 0.0;
    if (name == controls::kTriggerSoftware) return 0.0;  // a command, not a state
    return drivers::UnknownControlError(name, controls_);
  }

  absl::Status SetControl(std::string_view name, double value) override {
    const drivers::ControlInfo* info = nullptr;
    for (const auto& c : controls_)
      if (c.name == name) info = &c;
    if (info == nullptr) return drivers::UnknownControlError(name, controls_);
    if (auto s = drivers::CheckControlRange(*info, value); !s.ok()) return s;
    if (info->step == 1 && value != 0 && value != 1) {
      return absl::OutOfRangeError(
          fmt::format("control {} = {}: expected 0 or 1", info->name, value));
    }
    std::lock_guard lock(mutex_);
    if (name == controls::kExposureUs) {
      exposure_us_ = value;
    } else if (name == controls::kGainDb) {
      gain_db_ = value;
    } else if (name == controls::kFrameRate) {
      frame_rate_ = value;  // the next frame is due one new period after the last
    } else if (name == controls::kTriggerMode) {
      const bool triggered = value == 1;
      if (triggered != trigger_mode_) {
        trigger_mode_ = triggered;
        pending_triggers_ = 0;
        // Free running restarts now, without a burst of "missed" frames.
        free_run_origin_ns_ = clock_->NowNs();
        last_due_ns_.reset();
      }
    } else if (name == controls::kTriggerSoftware) {
      if (value == 0) return absl::OkStatus();
      if (!trigger_mode_) {
        return absl::FailedPreconditionError(
            fmt::format("{} needs {} = 1; the camera is free-running", controls::kTriggerSoftware,
                        controls::kTriggerMode));
      }
      ++pending_triggers_;
    }
    wake_->WakeAll();
    return absl::OkStatus();
  }

 private:
  const SimScene& scene() const { return renderer_->scene(); }

  // Without noise a frame depends only on the pose and the exposure, so a
  // held view with unchanged controls is the last frame again: no render.
  bool IsNoiseFree() const { return scene().read_noise == 0 && !scene().shot_noise; }
  bool CanReuseLastFrame(const geometry::Rigid3& cam_from_board, const Exposure& exposure) const {
    return last_frame_ && IsNoiseFree() &&
           last_frame_->cam_from_board.rotation == cam_from_board.rotation &&
           last_frame_->cam_from_board.translation == cam_from_board.translation &&
           last_frame_->exposure.exposure_us == exposure.exposure_us &&
           last_frame_->exposure.gain_db == exposure.gain_db;
  }

  int64_t PeriodNs() const { return std::max<int64_t>(1, std::llround(1e9 / frame_rate_)); }

  // Sleeps until `when_ns` on the clock, or until a control or Stop() wakes us.
  void WaitUntil(std::unique_lock<std::mutex>& lock, int64_t when_ns) {
    wake_->WaitUntil(lock, when_ns);
  }

  const drivers::CameraInfo info_;
  const std::unique_ptr<Renderer> renderer_;
  const std::vector<drivers::ControlInfo> controls_;
  const std::shared_ptr<drivers::Clock> clock_;
  const std::unique_ptr<drivers::Clock::Waiter> wake_;  // controls and Stop() wake Grab
  const std::shared_ptr<drivers::BufferPool> pool_;

  mutable std::mutex mutex_;
  double exposure_us_;
  double gain_db_;
  double frame_rate_;
  bool trigger_mode_ = false;
  int pending_triggers_ = 0;
  bool started_ = false;
  int64_t stream_start_ns_ = 0;
  int64_t free_run_origin_ns_ = 0;      // when the first free-running frame is due
  std::optional<int64_t> last_due_ns_;  // of the last frame delivered
  uint64_t next_sequence_ = 0;
  uint64_t delivered_ = 0;  // since Open, for disconnect_after

  // The last noise-free frame, for reuse (Grab's thread only, no lock).
  struct LastFrame {
    drivers::Frame frame;
    geometry::Rigid3 cam_from_board;
    Exposure exposure;
  };
  std::optional<LastFrame> last_frame_;
};

absl::StatusOr<std::unique_ptr<drivers::FrameSource>> OpenParsed(const drivers::CameraUri& uri,
                                                                 const SimCameraOptions& options) {
  if (uri.scheme != kScheme) {
    return absl::InvalidArgumentError(
        fmt::format("the sim backend opens '{}:' URIs, got scheme '{}'", kScheme, uri.scheme));
  }
  auto scene = SceneFromUri(uri);
  if (!scene.ok()) return scene.status();
  auto renderer = Renderer::Create(*scene);
  if (!renderer.ok()) return renderer.status();
  return std::make_unique<SimCamera>(InfoFor(uri, *scene), *std::move(renderer),
                                     options.clock ? options.clock : drivers::MonotonicClock());
}

class SimBackend : public drivers::CameraBackend {
 public:
  explicit SimBackend(SimCameraOptions options) : options_(std::move(options)) {}

  std::string_view Scheme() const override { return kScheme; }

  absl::StatusOr<std::vector<drivers::CameraInfo>> Enumerate() override {
    std::vector<drivers::CameraInfo> cameras;
    for (std::string_view name : {"checkerboard", "aprilgrid", "charuco"}) {
      drivers::CameraUri uri;
      uri.scheme = std::string(kScheme);
      uri.path = std::string(name);
      auto scene = SceneFromUri(uri);
      if (!scene.ok()) return scene.status();
      cameras.push_back(InfoFor(uri, *scene));
    }
    return cameras;
  }

  absl::StatusOr<std::unique_ptr<drivers::FrameSource>> Open(
      const drivers::CameraUri& uri) override {
    return OpenParsed(uri, options_);
  }

 private:
  const SimCameraOptions options_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<drivers::FrameSource>> OpenSimCamera(const std::string& uri,
                                                                    SimCameraOptions options) {
  auto parsed = drivers::ParseCameraUri(uri);
  if (!parsed.ok()) return parsed.status();
  return OpenParsed(*parsed, options);
}

std::unique_ptr<drivers::CameraBackend> MakeSimBackend(SimCameraOptions options) {
  return std::make_unique<SimBackend>(std::move(options));
}

}  // namespace iris::sim
