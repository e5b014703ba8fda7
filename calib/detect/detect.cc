#include "iris/calib/detect.h"

#include <fmt/format.h>

#include <opencv2/core.hpp>

#include "checkerboard.h"

namespace iris::calib {

absl::StatusOr<TargetDetection> DetectTarget(const geometry::TargetSpec& target,
                                             const GreyImage& image, const DetectOptions& options) {
  if (image.pixels == nullptr || image.width <= 0 || image.height <= 0 ||
      image.stride < image.width) {
    return absl::InvalidArgumentError(
        fmt::format("bad image: {}x{} with stride {}", image.width, image.height, image.stride));
  }
  const cv::Mat grey(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels),
                     size_t(image.stride));
  if (const auto* board = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    return DetectCheckerboard(*board, grey, options);
  }
  return absl::UnimplementedError("AprilTag grid detection is not available yet");
}

}  // namespace iris::calib
