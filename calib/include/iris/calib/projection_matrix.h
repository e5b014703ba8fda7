// The 3x4 projection matrix P ~ K [R | t] of a camera from non-planar 3-D to
// 2-D correspondences (a calibration cube, a surveyed scene), and its
// decomposition into intrinsics and pose.
//
// NOTE: the projection matrix is not the answer, the intrinsics are. P mixes
// the lens (K) with where the camera happened to stand (R, t) and is
// meaningful only up to scale; what a calibration keeps is K (and, after a
// refinement with distortion, the lens model). Decompose P straight away,
// and treat its K as an initial guess: the DLT minimises an algebraic error,
// ignores distortion and leaves a small skew.
//
// Frames and units: points in the world frame in metres, pixels with (0,0) the
// centre of the top-left pixel; `cam_from_world` maps a world point into the
// camera frame (x right, y down, z forward).
//
// Example:
//   absl::StatusOr<Eigen::Matrix<double, 3, 4>> p =
//       FitProjectionMatrix(points_in_world, pixels);
//   if (!p.ok()) return p.status();
//   CameraFromProjection camera = DecomposeProjectionMatrix(*p);
//   double fx = camera.K(0, 0);
#pragma once

#include <Eigen/Core>
#include <span>

#include "absl/status/statusor.h"
#include "iris/geometry/rigid3.h"

namespace iris::calib {

// Normalised DLT (Hartley: 3-D points to mean distance sqrt(3), pixels to
// sqrt(2), both centred), solved by SVD and denormalised. The result is
// scaled so that the third row's first three entries have unit norm and
// det(P(:, 0:3)) > 0; then (P * X)(2) is the depth of X in the camera frame.
//
// Errors (InvalidArgument): spans of different length, fewer than 6 points,
// non-finite values, or points that are coplanar (or collinear): a plane
// leaves P undetermined, use FitHomography and zhang.h for boards.
absl::StatusOr<Eigen::Matrix<double, 3, 4>> FitProjectionMatrix(
    std::span<const Eigen::Vector3d> points_in_world, std::span<const Eigen::Vector2d> pixels);

struct CameraFromProjection {
  // Upper-triangular with positive diagonal and K(2,2) = 1. K(0,1) is the
  // skew the fit found; it is not forced to zero.
  Eigen::Matrix3d K;
  geometry::Rigid3 cam_from_world;  // rotation with det = +1
};

// P = s K [R | t] by RQ decomposition of P's left 3x3 block. The sign of P
// does not matter (P and -P give the same camera). P's left 3x3 block must be
// non-singular (a finite camera centre); a P from FitProjectionMatrix is.
CameraFromProjection DecomposeProjectionMatrix(const Eigen::Matrix<double, 3, 4>& P);

}  // namespace iris::calib
