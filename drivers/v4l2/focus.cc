#include <fmt/format.h>

#include <algorithm>
#include <string>

#include "iris/drivers/v4l2/v4l2_backend.h"

namespace iris::drivers::v4l2 {
namespace {

// FrameSource and Grabber both offer Controls, GetControl and SetControl.
template <typename Camera>
absl::Status FixFocus(Camera& camera, std::optional<double> focus) {
  const std::vector<ControlInfo> available = camera.Controls();
  auto has = [&available](std::string_view name) {
    return std::any_of(available.begin(), available.end(),
                       [name](const ControlInfo& info) { return info.name == name; });
  };
  if (has(controls::kAutoFocus)) {
    if (absl::Status status = camera.SetControl(controls::kAutoFocus, 0); !status.ok()) {
      return status;
    }
  }
  if (!has(controls::kFocus)) {
    // A fixed-focus lens holds still by itself; a requested position cannot be had.
    if (focus) return UnknownControlError(controls::kFocus, available);
    return absl::OkStatus();
  }
  double position;
  if (focus) {
    position = *focus;
  } else {
    // Autofocus off leaves the lens where it was; write that back so that the
    // driver holds it there explicitly.
    absl::StatusOr<double> now = camera.GetControl(controls::kFocus);
    if (!now.ok()) return now.status();
    position = *now;
  }
  return camera.SetControl(controls::kFocus, position);
}

}  // namespace

absl::Status FixFocusForCalibration(FrameSource& camera, std::optional<double> focus) {
  return FixFocus(camera, focus);
}

absl::Status FixFocusForCalibration(Grabber& grabber, std::optional<double> focus) {
  return FixFocus(grabber, focus);
}

}  // namespace iris::drivers::v4l2
