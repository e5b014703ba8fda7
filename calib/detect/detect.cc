#include "iris/calib/detect.h"

#include <variant>

#include "aprilgrid.h"
#include "charuco.h"
#include "checkerboard.h"
#include "grey_image.h"

namespace iris::calib {

absl::StatusOr<TargetDetection> DetectTarget(const geometry::TargetSpec& target,
                                             const GreyImage& image, const DetectOptions& options) {
  absl::StatusOr<cv::Mat> grey = WrapGreyImage(image);
  if (!grey.ok()) return grey.status();
  if (const auto* board = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    return DetectCheckerboard(*board, *grey, options);
  }
  if (const auto* board = std::get_if<geometry::CharucoSpec>(&target.board)) {
    return DetectCharuco(*board, *grey, options);
  }
  return DetectAprilGrid(std::get<geometry::AprilGridSpec>(target.board), *grey, options);
}

}  // namespace iris::calib
