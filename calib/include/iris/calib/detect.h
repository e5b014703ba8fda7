// Finding the target's corners in an image.
//
// Corners come out in the target's ids (geometry/target.h) and the pixel
// convention of docs/CONVENTIONS.md, whatever the board's orientation in the
// image, so views can be combined directly.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/geometry/target.h"

namespace iris::calib {

// 8-bit grey pixels, borrowed for the call.
struct GreyImage {
  int width = 0;
  int height = 0;
  int stride = 0;  // bytes per row
  const uint8_t* pixels = nullptr;
};

struct DetectOptions {
  // Checkerboards: OpenCV's classic detector, then the sector-based one
  // (findChessboardCornersSB: more robust, ~100x slower) when it fails.
  bool sector_based_fallback = true;
  // Refine by the saddle point of the intensity surface after cornerSubPix.
  bool saddle_refinement = true;
};

struct TargetDetection {
  std::vector<CornerObservation> corners;
  std::string method;  // "classic", "classic+saddle", "sector-based", ...
};

// NotFound with the reason when the target is not in the image (no board,
// a partial checkerboard, too blurred); InvalidArgument for a bad image.
absl::StatusOr<TargetDetection> DetectTarget(const geometry::TargetSpec& target,
                                             const GreyImage& image,
                                             const DetectOptions& options = {});

}  // namespace iris::calib
