// Sub-pixel refinement of X-junctions (checkerboard corners, and aprilgrid
// tag corners where Kalibr's black squares touch them), private to calib.
//
// An X-junction is point-symmetric about its centre c: I(c + v) = I(c - v)
// for every offset v inside the junction's pure region, however it is
// blurred (a symmetric blur keeps the symmetry), foreshortened (a projective
// map keeps straight lines through c) or lit (to first order). The
// refinement finds the c that minimises
//   sum_v w(|v|) (I(c + v) - I(c - v))^2
// by Gauss-Newton over a disc of radius `half_window_px`, on a presmoothed
// patch. It beats cv::cornerSubPix (gradient orthogonality, biased by blur
// and distortion) and a least-squares quadratic saddle (which models the
// intensity only to second order): 0.017 px RMS against 0.066 (cornerSubPix,
// 5x5) and 0.026 (quadratic) on the simulator's radtan5 views at blur 0.7 px,
// noise 2; on OpenCV's 13 real sample views it lowers the calibration's
// reprojection RMS from 0.196 to 0.160 px (tests/calib/
// checkerboard_detect_test.cc). RefineSaddlePoints reuses its disc and
// buffers between corners, so it is cheaper per corner than calls one by one
// (iris_detect_bench times detection as a whole).
//
// Coordinates are OpenCV's: pixel (0,0) is the centre of the top-left pixel.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace iris::calib {

// The half window every detector gives the saddle fit: below 2 px too few
// samples fit a junction, beyond 16 px the gain is nil and the cost grows.
inline constexpr double kMinHalfWindowPx = 2;
inline constexpr double kMaxHalfWindowPx = 16;

struct SaddleRefineOptions {
  double presmooth_sigma = 1.0;  // Gaussian on the patch before fitting, px
  int max_iterations = 10;
  double max_shift_px = 2;  // a corner that moves further from its start fails
  // Normalised correlation of the window with its point reflection about the
  // result: ~1 at an X-junction, -1/3 at an L-corner (one dark quadrant),
  // -1 on a straight edge. Below this the corner fails.
  double min_symmetry = 0.6;
  // Standard deviation of the window's grey levels (a black/white junction of
  // contrast C has C / 2); below this the corner fails.
  double min_contrast = 5;
  // Fill SaddleFit::bend_response (one more pass over the window).
  bool bend_response = false;
};

// How a lens bends the two edges through a junction. Point symmetry holds
// for straight edges only: with edges of curvature k_i (unit direction d_i,
// normal n_i) the pixel at the same distance from both edges as c + v, on
// their other sides, is c - v + q(v) with n_i . q(v) = k_i (d_i . v)^2, a
// quadratic form in v = (x, y):
//   q(v) = xx x^2 + xy x y + yy y^2   (pixels, v in pixels).
// The fit ignores q and lands off the junction, towards the edges' centres
// of curvature: by ~0.02 px with a 16 px window on the simulator's kb4
// fisheye views (fx 500) at 400 px from the centre, ~0.005 px on radtan5
// (k1 -0.28).
struct EdgeBend {
  cv::Point2d xx, xy, yy;
};

struct SaddleFit {
  cv::Point2d pixel;
  double symmetry = 0;  // as SaddleRefineOptions::min_symmetry
  // The shift of the junction per unit of each term of an EdgeBend (xx, xy,
  // yy), to first order; with SaddleRefineOptions::bend_response only (zero
  // otherwise). See CorrectForBentEdges.
  std::array<cv::Matx22d, 3> bend_response{};
};

// The junction `fit` found, corrected for edges bent by `bend`.
cv::Point2d CorrectForBentEdges(const SaddleFit& fit, const EdgeBend& bend);

// Refines one junction starting at `start`, fitting over a disc of
// `half_window_px` (keep it inside the junction's pure region: no other edge
// within it). nullopt when the window leaves the image, the fit diverges or
// moves more than max_shift_px, or the window is not a symmetric junction.
std::optional<SaddleFit> RefineSaddlePoint(const cv::Mat& grey, const cv::Point2d& start,
                                           double half_window_px,
                                           const SaddleRefineOptions& options = {});

// Refines `corners` in place, corner k over a disc of half_windows_px[k]
// (same size as corners). Returns, per corner, the fit if it was accepted; a
// corner that failed keeps its value.
std::vector<std::optional<SaddleFit>> RefineSaddlePoints(const cv::Mat& grey,
                                                         std::vector<cv::Point2f>* corners,
                                                         const std::vector<double>& half_windows_px,
                                                         const SaddleRefineOptions& options = {});

}  // namespace iris::calib
