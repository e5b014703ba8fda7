// Two cameras of a rig as a stereo pair: the essential and fundamental
// matrices of their relative pose, and Bouguet's rectification (as
// cv::stereoRectify computes it), which turns both cameras so that their
// image rows are epipolar lines.
//
// Convention (OpenCV's stereo sample): a point x1 in the first camera's
// frame is x2 = R x1 + T in the second's, so (R, T) is second_from_first.
// E = [T]x R, F = K2^-T E K1^-1: x2^T F x1 = 0 for matching pixels (as
// homogeneous (u, v, 1), pixel (0,0) the centre of the top-left pixel) of
// undistorted images.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"

namespace iris::calib {

struct EpipolarGeometry {
  Eigen::Matrix3d essential;
  Eigen::Matrix3d fundamental;
};

EpipolarGeometry EpipolarFromPose(const geometry::Camera& first, const geometry::Camera& second,
                                  const geometry::Rigid3& second_from_first);

struct StereoRectification {
  // The rotations of each camera into its rectified frame (R1, R2), and the
  // rectified cameras' projection matrices (P1 = K [I | 0], P2 = K [I | Tx])
  // with Tx = -f * baseline for a horizontal pair (OpenCV's layout).
  Eigen::Matrix3d first_rotation;
  Eigen::Matrix3d second_rotation;
  Eigen::Matrix<double, 3, 4> first_projection;
  Eigen::Matrix<double, 3, 4> second_projection;
  // Disparity-to-depth: [x y z w]^T = Q [u v disparity 1]^T.
  Eigen::Matrix4d disparity_to_depth;
  // The rectified images' regions where every pixel is valid: x, y, width, height.
  std::array<int, 4> first_valid{};
  std::array<int, 4> second_valid{};
  bool vertical = false;  // the cameras are stacked, rows are not epipolar lines but columns
};

// Bouguet's rectification of the pair at the first camera's image size,
// by cv::stereoRectify (cv::fisheye::stereoRectify for kb4, where `alpha`
// is its `balance`), with CALIB_ZERO_DISPARITY. `alpha` in [0, 1]: 0 keeps
// only valid pixels, 1 keeps every source pixel (OpenCV's meaning).
//
// Errors: InvalidArgument for alpha outside [0, 1], cameras of different
// models where one is kb4 (OpenCV rectifies a fisheye pair or a perspective
// pair, not one of each), or cameras that coincide (no baseline).
absl::StatusOr<StereoRectification> RectifyStereo(const geometry::Camera& first,
                                                  const geometry::Camera& second,
                                                  const geometry::Rigid3& second_from_first,
                                                  double alpha = 0);

// The camera matrix K: fx 0 cx / 0 fy cy / 0 0 1.
Eigen::Matrix3d CameraMatrix(const geometry::Camera& camera);
// OpenCV's distortion coefficients of a camera: k1 k2 p1 p2 k3 (pinhole: five
// zeros), radtan8's 8 or kb4's 4 (Iris keeps its terms in OpenCV's order).
std::vector<double> OpenCvDistortion(const geometry::Camera& camera);
// A pose's rotation as a matrix.
Eigen::Matrix3d RotationMatrix(const geometry::Rigid3& pose);

}  // namespace iris::calib
