// The corners a calibration actually used (private to calib/quality).
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"

namespace iris::calib::internal {

// Pixels of the non-outlier corners of the views with corners_used > 0.
// InvalidArgument when `views` and `result` do not belong together.
absl::StatusOr<std::vector<Eigen::Vector2d>> UsedCorners(std::span<const ViewObservations> views,
                                                         const CalibrationResult& result);

}  // namespace iris::calib::internal
