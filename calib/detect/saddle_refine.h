// Sub-pixel refinement of checkerboard corners by fitting the saddle point
// of the intensity surface (private to calib).
//
// An X-junction is point-symmetric about its centre, blurred or not, so the
// saddle of a quadratic fitted over a window centred on the junction lies
// on it; iterating the fit with the window re-centred converges there. It
// beats cv::cornerSubPix's gradient-orthogonality estimate on blurred,
// noisy corners.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

namespace iris::calib {

struct SaddleRefineOptions {
  double half_window_px = 5;     // fit over a (2h+1)^2 window
  double presmooth_sigma = 1.2;  // Gaussian on the patch before fitting
  int iterations = 4;
  double max_shift_px = 2;  // a corner that moves further is left alone
};

// Refines `corners` in place (OpenCV pixel convention). Returns, per
// corner, whether the fit was accepted.
std::vector<bool> RefineSaddlePoints(const cv::Mat& grey, std::vector<cv::Point2f>* corners,
                                     const SaddleRefineOptions& options = {});

}  // namespace iris::calib
