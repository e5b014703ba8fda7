// Zhang's closed-form intrinsics from plane-to-image homographies, and the
// board pose each homography implies. These are the initial guess that the
// Ceres refinement (calibrate.h) starts from; they ignore lens distortion.
//
// Z. Zhang, "A flexible new technique for camera calibration", PAMI 2000.
//
// K is the pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1] in pixels, with pixel
// (0,0) the centre of the top-left pixel (docs/CONVENTIONS.md). Skew is
// always zero: real sensors have none, and imposing it removes an unknown.
//
// Example:
//   std::vector<Eigen::Matrix3d> pixel_from_board = ...;  // from FitHomography
//   absl::StatusOr<Eigen::Matrix3d> k =
//       IntrinsicsFromHomographies(pixel_from_board, 1280, 960);
//   if (!k.ok()) return k.status();
//   geometry::Rigid3 cam_from_board =
//       CamFromBoardFromHomography(*k, pixel_from_board[0]);
#pragma once

#include <Eigen/Core>
#include <span>

#include "absl/status/statusor.h"
#include "iris/geometry/rigid3.h"

namespace iris::calib {

// Intrinsics from the homographies of views of one planar target (each maps
// board (x, y) in metres to pixels; any scale). `width` and `height` are the
// image size in pixels.
//
// - 3 or more views: Zhang's linear system for the image of the absolute
//   conic with zero skew imposed exactly (5 unknowns up to scale), solved by
//   SVD; every entry of K is estimated.
// - 2 views: the principal point is fixed at the image centre
//   ((width-1)/2, (height-1)/2); fx and fy are solved by least squares over
//   the 4 equations. (Two views with zero skew determine all four entries
//   exactly, but with no redundancy the noise goes straight into the
//   principal point; the centre is the better starting guess.)
// - 1 view: principal point at the centre and a single f = fx = fy from the
//   view's 2 equations.
//
// Errors:
// - InvalidArgument: no homographies, a non-finite or singular one, or a
//   non-positive image size.
// - FailedPrecondition: the views do not determine K, e.g. every board is
//   parallel to the image plane or to each other ("views lack tilt"), or the
//   conic B = K^-T K^-1 comes out not positive-definite (inconsistent or
//   nearly degenerate views).
//
// WARNING: only exact degeneracy is detected with certainty. Boards tilted by
// a few degrees or all about one axis give a noisy K without an error; tilt
// the board 20-45 degrees about varied axes.
//
// With `centred_principal_point`, every view count is solved as 1-2 views
// are: the principal point at the centre and fx, fy (one f for a single
// view) from the views' equations, as OpenCV's initIntrinsicParams2D does;
// a start that stays near the usual answer where views barely differ in
// tilt and the full solution wanders.
absl::StatusOr<Eigen::Matrix3d> IntrinsicsFromHomographies(
    std::span<const Eigen::Matrix3d> pixel_from_board, int width, int height,
    bool centred_principal_point = false);

// The board pose from K and one homography H ~ K [r1 r2 t]: r1, r2 and t from
// K^-1 H scaled so that r1 and r2 have unit length on average, r3 = r1 x r2,
// then the nearest rotation (SVD) to [r1 r2 r3]. The sign is chosen so that
// the board origin is in front of the camera (t.z > 0).
//
// No failure mode: for a K or H that is not consistent the result is only
// the best rotation and translation the algebra gives.
geometry::Rigid3 CamFromBoardFromHomography(const Eigen::Matrix3d& K, const Eigen::Matrix3d& H);

}  // namespace iris::calib
