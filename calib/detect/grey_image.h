// GreyImage checked and wrapped as a cv::Mat (private to calib).
#pragma once

#include <fmt/format.h>

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "iris/calib/detect.h"

namespace iris::calib {

// The Mat borrows the pixels; nothing in calib writes through it.
inline absl::StatusOr<cv::Mat> WrapGreyImage(const GreyImage& image) {
  if (image.pixels == nullptr || image.width <= 0 || image.height <= 0 ||
      image.stride < image.width) {
    return absl::InvalidArgumentError(fmt::format(
        "bad image: {}x{} with stride {} and {} pixels; expected a positive size, stride >= "
        "width and pixels",
        image.width, image.height, image.stride, image.pixels == nullptr ? "no" : "some"));
  }
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels),
                 size_t(image.stride));
}

}  // namespace iris::calib
