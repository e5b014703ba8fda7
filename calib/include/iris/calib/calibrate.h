// Intrinsic calibration of one camera from views of a planar target: the
// closed-form start (homographies, Zhang) refined by bundle adjustment of the
// lens model and every board pose over the corners' reprojection error.
//
// Frames and units (docs/CONVENTIONS.md): corners in the board frame in
// metres (geometry::TargetSpec::CornerInBoard), pixels with (0,0) the centre
// of the top-left pixel, `cam_from_board` mapping board points into the
// camera frame (x right, y down, z forward).
//
// The pipeline:
//   1. per view, the homography of the board (FitHomography);
//   2. K by Zhang (zhang.h; with fewer than 3 views the principal point is
//      taken at the image centre), each pose from its homography, distortion
//      0 (kb4 starts from the same pinhole K);
//   3. one nonlinear least-squares problem over the intrinsics and all poses,
//      Huber-robustified, Levenberg-Marquardt with the poses eliminated
//      (Schur complement); for radtan8 also a weak pull of k1..k6 towards 0,
//      since its numerator and denominator can share any factor without
//      changing a projection (see solve/rational_prior.h);
//   4. `outlier_rounds` times: flag corners whose residual exceeds
//      `outlier_sigma` robust sigmas and solve again without them;
//   5. the covariance of the intrinsics from the Jacobian at the solution.
//
// Example:
//   geometry::TargetSpec target{geometry::CheckerboardSpec{9, 6, 0.03, 0.03}};
//   std::vector<ViewObservations> views = ...;  // corners per image
//   CalibrationOptions options;
//   options.model = geometry::ModelId::kRadTan5;
//   absl::StatusOr<CalibrationResult> result =
//       Calibrate(target, views, 1280, 960, options);
//   if (!result.ok()) return result.status();
//   fmt::print("fx {:.2f} +- {:.2f} px, rms {:.3f} px\n", result->camera.params[0],
//              result->param_std[0], result->rms_px);
#pragma once

#include <Eigen/Core>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

namespace iris::calib {

struct CornerObservation {
  int corner_id;          // TargetSpec corner id, in [0, NumCorners())
  Eigen::Vector2d pixel;  // where it was detected
};

struct ViewObservations {
  std::string name;  // for messages and results, e.g. the image file name
  std::vector<CornerObservation> corners;
};

struct CalibrationOptions {
  geometry::ModelId model = geometry::ModelId::kRadTan5;
  // Intrinsics to start from (same model and image size) instead of Zhang's
  // estimate with zero distortion; also what the fixed terms below are held at.
  std::optional<geometry::Camera> initial_camera;
  bool fix_aspect_ratio = false;     // fy = fx * initial ratio (1 unless initial_camera)
  bool fix_principal_point = false;  // at the initial estimate (image centre by default)
  // Indices into the model's distortion terms (radtan5: 0..4 = k1 k2 p1 p2 k3;
  // kb4: 0..3 = k1..k4), held at their initial value: 0 unless initial_camera.
  std::vector<int> fixed_distortion;
  double huber_px = 1.0;     // robust loss scale, pixels; 0 = plain least squares
  int outlier_rounds = 2;    // after each solve drop corners with residual >
  double outlier_sigma = 5;  // outlier_sigma * robust sigma, then re-solve
  // Corners closer than this are never outliers, whatever the robust sigma
  // (which is near zero on clean synthetic data).
  double outlier_min_px = 0.5;
  int max_iterations = 100;  // per solve
  bool compute_covariance = true;
};

struct CornerResidual {
  int corner_id;
  Eigen::Vector2d observed;
  Eigen::Vector2d residual;  // projected - observed, pixels (NaN if behind the camera)
  bool outlier;              // excluded from the final solve
};

struct ViewResult {
  std::string name;
  geometry::Rigid3 cam_from_board;
  double rms_px;     // over the corners used; NaN when none
  int corners_used;  // 0 when the view could not be used (see Calibrate)
  int outliers;
  std::vector<CornerResidual> residuals;  // every corner of the view, in input order
};

struct CalibrationResult {
  geometry::Camera camera;
  // One per camera parameter (fx fy cx cy then distortion, as Camera::params),
  // pixels or unitless; 0 for fixed ones, fy's follows fx's with a fixed
  // aspect ratio. +infinity for every free parameter when the views leave the
  // intrinsics undetermined (then param_covariance is empty). Empty when
  // compute_covariance is false.
  std::vector<double> param_std;
  // Covariance of the camera parameters, in the same order, scaled by the
  // residual variance sigma^2 = SSR / (2 N - free parameters). For radtan8
  // the prior of step 3 bounds the variance of whatever combination of k1..k6
  // the corners leave free.
  Eigen::MatrixXd param_covariance;
  double rms_px;     // root mean square of the used corners' residual lengths
  int corners_used;  // over all views, excluding outliers
  int outliers;
  std::vector<ViewResult> views;  // one per input view, in input order
  int iterations;                 // Levenberg-Marquardt iterations over all solves
  double solve_seconds;           // wall time of the whole Calibrate call
};

// Calibrates `options.model` from `views` of `target` seen in images of
// `width` x `height` pixels.
//
// Views with fewer than 4 corners, or collinear ones, are kept in the result
// with corners_used = 0, no residuals and an identity pose; so is a view left
// with fewer than 4 corners by the outlier rounds (its residuals all marked
// outliers, its pose the last one estimated).
//
// Errors:
// - InvalidArgument: a corner id outside the target, a corner seen twice in a
//   view, a non-finite pixel, a non-positive image size, an option out of
//   range (e.g. a fixed_distortion index the model does not have), or an
//   initial_camera of another model or size.
// - FailedPrecondition: fewer than 2 usable views (1 with
//   fix_principal_point), or views that do not determine the intrinsics
//   (e.g. all boards fronto-parallel).
// - Internal: the solver failed (the message is Ceres's).
//
// WARNING: the covariance describes noise only, given the model: a lens that
// the model does not fit, or views that cover only the image centre, give a
// small param_std and a wrong camera. Check rms_px and the residuals near
// the image corners.
absl::StatusOr<CalibrationResult> Calibrate(const geometry::TargetSpec& target,
                                            std::span<const ViewObservations> views, int width,
                                            int height, const CalibrationOptions& options);

}  // namespace iris::calib
