// One camera, whatever its backend.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/frame.h"

namespace iris::drivers {

// A format a camera can deliver.
struct FormatDescriptor {
  PixelFormat format = PixelFormat::kMono8;
  int width = 0;
  int height = 0;
  double max_fps = 0;
};

struct CameraInfo {
  std::string uri;      // opens this camera again: "sim:checkerboard?...", "v4l2:/dev/video0"
  std::string backend;  // "sim", "v4l2", "aravis", "libcamera"
  std::string model;
  std::string serial;
  std::vector<FormatDescriptor> formats;
};

// What to stream; unset fields take the camera's current or default value.
struct StreamConfig {
  std::optional<PixelFormat> format;
  int width = 0;
  int height = 0;
  double fps = 0;
};

// Control names every backend uses for the same thing. Backends may add
// their own; asking for one a camera lacks is NotFound naming the ones it has.
namespace controls {
inline constexpr std::string_view kExposureUs = "exposure_us";      // microseconds
inline constexpr std::string_view kAutoExposure = "auto_exposure";  // 0 manual, 1 auto
inline constexpr std::string_view kGainDb = "gain_db";
inline constexpr std::string_view kFrameRate = "frame_rate";      // frames per second
inline constexpr std::string_view kTriggerMode = "trigger_mode";  // 0 free-running, 1 software
inline constexpr std::string_view kTriggerSoftware = "trigger_software";  // write 1 to fire
inline constexpr std::string_view kAutoFocus = "auto_focus";              // 0 fixed focus, 1 auto
inline constexpr std::string_view kFocus = "focus";  // backend units, fixed focus
}  // namespace controls

struct ControlInfo {
  std::string name;
  double min = 0;
  double max = 0;
  double step = 0;  // 0: continuous
  double default_value = 0;
  std::string unit;
};

// A camera that delivers frames.
//
// Threading: Start, Grab and Stop belong to one thread (the grabber's);
// Controls, GetControl and SetControl may be called from any thread at any
// time, also while Grab blocks.
class FrameSource {
 public:
  virtual ~FrameSource() = default;

  virtual const CameraInfo& Info() const = 0;

  // Negotiates `config` and starts streaming. The granted format may differ
  // from the request (a driver's choice); ActiveConfig() tells what it is.
  virtual absl::Status Start(const StreamConfig& config) = 0;
  virtual StreamConfig ActiveConfig() const = 0;

  // Blocks up to `timeout`. DeadlineExceeded when no frame came in time,
  // FailedPrecondition when not started, Unavailable when the camera is gone.
  virtual absl::StatusOr<Frame> Grab(absl::Duration timeout) = 0;

  virtual void Stop() = 0;  // Idempotent; destructors call it.

  virtual std::vector<ControlInfo> Controls() const = 0;
  virtual absl::StatusOr<double> GetControl(std::string_view name) const = 0;
  // OutOfRange when `value` is outside the control's range, NotFound for a
  // control the camera lacks.
  virtual absl::Status SetControl(std::string_view name, double value) = 0;

  // Counters of the transport since Open (completed and failed buffers,
  // underruns, resent and missing packets...), named by the backend; empty
  // when it keeps none. Callable from any thread, like the controls.
  virtual std::map<std::string, uint64_t> Statistics() const { return {}; }
};

// Shared error for an unsupported control: lists what the camera has.
absl::Status UnknownControlError(std::string_view name, const std::vector<ControlInfo>& available);
// Range check against `info`; OutOfRange with the range in the message.
absl::Status CheckControlRange(const ControlInfo& info, double value);

}  // namespace iris::drivers
