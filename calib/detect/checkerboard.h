// OpenCV's checkerboard detectors, ordered into target ids (private).
#pragma once

#include <opencv2/core.hpp>

#include "iris/calib/detect.h"

namespace iris::calib {

absl::StatusOr<TargetDetection> DetectCheckerboard(const geometry::CheckerboardSpec& board,
                                                   const cv::Mat& grey,
                                                   const DetectOptions& options);

}  // namespace iris::calib
