// AprilTag grids in Kalibr's layout, into target ids (private to calib).
#pragma once

#include <opencv2/core.hpp>

#include "iris/calib/detect.h"

namespace iris::calib {

absl::StatusOr<TargetDetection> DetectAprilGrid(const geometry::AprilGridSpec& grid,
                                                const cv::Mat& grey, const DetectOptions& options);

}  // namespace iris::calib
