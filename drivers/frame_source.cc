#include "iris/drivers/frame_source.h"

#include <fmt/format.h>

namespace iris::drivers {

absl::Status UnknownControlError(std::string_view name, const std::vector<ControlInfo>& available) {
  std::string names;
  for (const ControlInfo& info : available)
    names += fmt::format("{}{}", names.empty() ? "" : ", ", info.name);
  return absl::NotFoundError(fmt::format("this camera has no control '{}'; it has {}", name,
                                         names.empty() ? "none" : names));
}

absl::Status CheckControlRange(const ControlInfo& info, double value) {
  if (value >= info.min && value <= info.max) return absl::OkStatus();
  return absl::OutOfRangeError(fmt::format("control {} = {} is outside its range [{}, {}]{}{}",
                                           info.name, value, info.min, info.max,
                                           info.unit.empty() ? "" : " ", info.unit));
}

}  // namespace iris::drivers
