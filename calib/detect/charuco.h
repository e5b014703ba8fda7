// ChArUco boards: OpenCV's ArUco markers, then the chessboard corners
// between them refined as X-junctions (private to calib).
#pragma once

#include <opencv2/core.hpp>

#include "iris/calib/detect.h"

namespace iris::calib {

absl::StatusOr<TargetDetection> DetectCharuco(const geometry::CharucoSpec& board,
                                              const cv::Mat& grey, const DetectOptions& options);

}  // namespace iris::calib
