// Plane-to-image homographies, the first step of planar calibration.
//
// A homography H maps a point on the board plane (board frame, metres,
// z = 0 dropped) to a pixel: (u, v, 1) ~ H * (x, y, 1). It is defined up to
// scale; Iris returns it scaled so that H(2, 2) = 1, as OpenCV does (when
// H(2, 2) is near zero, which needs the board origin on the camera's focal
// plane, it is scaled to unit Frobenius norm instead).
//
// Example:
//   std::vector<Eigen::Vector2d> corners_in_board = ..., pixels = ...;
//   std::optional<Eigen::Matrix3d> pixel_from_board =
//       FitHomography(corners_in_board, pixels);
//   if (!pixel_from_board) { /* fewer than 4 points or collinear */ }
#pragma once

#include <Eigen/Core>
#include <optional>
#include <span>

namespace iris::calib {

// Fits the homography taking `points_in_board` to `pixels` (same length, the
// i-th of each a correspondence).
//
// Normalised DLT (Hartley: each side translated to its centroid and scaled to
// a mean distance of sqrt(2)), then a few Levenberg-Marquardt steps on the
// reprojection error in pixels, which is what the DLT's algebraic error only
// approximates. With exact correspondences the result is exact to rounding.
//
// Returns nullopt when the spans differ in length, hold fewer than 4 points,
// a non-finite value, or when either side is collinear (no unique answer).
//
// WARNING: no outlier rejection. A single wrong correspondence pulls the whole
// homography; reject outliers before calling (or refine afterwards).
std::optional<Eigen::Matrix3d> FitHomography(std::span<const Eigen::Vector2d> points_in_board,
                                             std::span<const Eigen::Vector2d> pixels);

}  // namespace iris::calib
