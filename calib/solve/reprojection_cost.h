// The reprojection residual of one board corner, for the Ceres refinement.
//
// Most of the solve is spent differentiating this residual. Automatic
// differentiation carries the 15 or so derivatives (intrinsics and pose)
// through the rotation as well as the lens; here the rotation and the pinhole
// part are differentiated by hand, and only the distortion polynomial, a
// function of (x, y) and its own few terms, goes through ceres::Jet.
#pragma once

#include <ceres/jet.h>
#include <ceres/rotation.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <cmath>

namespace iris::calib {

// cam_from_board: angle-axis (radians), then translation (metres).
constexpr int kPoseSize = 6;

// The skew-symmetric matrix [v]x, so that [v]x u = v x u.
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d skew;
  skew << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return skew;
}

// Rotation matrix of the angle-axis w, and the right Jacobian J_r(w) of
// SO(3), so that R(w + d) = R(w) Exp(J_r(w) d) to first order.
inline void RotationAndRightJacobian(const double* w, Eigen::Matrix3d* rotation,
                                     Eigen::Matrix3d* right_jacobian) {
  const Eigen::Vector3d axis(w[0], w[1], w[2]);
  const double theta2 = axis.squaredNorm();
  const Eigen::Matrix3d skew = Skew(axis);
  const Eigen::Matrix3d skew2 = skew * skew;
  // Below this the series' next terms are under double precision.
  if (theta2 < 1e-12) {
    *rotation = Eigen::Matrix3d::Identity() + skew + 0.5 * skew2;
    if (right_jacobian) *right_jacobian = Eigen::Matrix3d::Identity() - 0.5 * skew + skew2 / 6.0;
    return;
  }
  const double theta = std::sqrt(theta2);
  const double sine = std::sin(theta), cosine = std::cos(theta);
  *rotation = Eigen::Matrix3d::Identity() + (sine / theta) * skew + ((1 - cosine) / theta2) * skew2;
  if (right_jacobian) {
    *right_jacobian = Eigen::Matrix3d::Identity() - ((1 - cosine) / theta2) * skew +
                      ((theta - sine) / (theta2 * theta)) * skew2;
  }
}

// Model's projection of a point in the camera frame, minus the observed
// pixel, into residuals[0..1]. When asked, the Jacobian of the residual by
// the model's intrinsics (2 x kNumParams, row-major, into
// `intrinsics_jacobian`) and by the point (`pixel_by_cam`). False when the
// point is not in front of the camera.
template <typename Model>
bool ProjectResidual(const double* intrinsics, const Eigen::Vector3d& in_cam,
                     const Eigen::Vector2d& observed, double* residuals,
                     double* intrinsics_jacobian, Eigen::Matrix<double, 2, 3>* pixel_by_cam) {
  constexpr int kNumDistortion = Model::kNumParams - 4;
  if (!(in_cam.z() > 0)) return false;  // behind the camera: the step is rejected
  const double inverse_z = 1 / in_cam.z();
  const double x = in_cam.x() * inverse_z, y = in_cam.y() * inverse_z;

  const double fx = intrinsics[0], fy = intrinsics[1];
  double xd, yd;
  // d(xd, yd) / d(x, y), row-major, and d(xd, yd) / d(distortion).
  Eigen::Matrix2d distorted_by_xy = Eigen::Matrix2d::Identity();
  Eigen::Matrix<double, 2, kNumDistortion == 0 ? 1 : kNumDistortion> distorted_by_terms =
      decltype(distorted_by_terms)::Zero();
  if (intrinsics_jacobian == nullptr && pixel_by_cam == nullptr) {
    Model::Distort(intrinsics + 4, x, y, &xd, &yd);
  } else if constexpr (kNumDistortion == 0) {
    Model::Distort(intrinsics + 4, x, y, &xd, &yd);
  } else {
    using Jet = ceres::Jet<double, 2 + kNumDistortion>;
    Jet terms[kNumDistortion];
    for (int i = 0; i < kNumDistortion; ++i) terms[i] = Jet(intrinsics[4 + i], 2 + i);
    Jet jet_xd, jet_yd;
    Model::Distort(terms, Jet(x, 0), Jet(y, 1), &jet_xd, &jet_yd);
    xd = jet_xd.a;
    yd = jet_yd.a;
    distorted_by_xy << jet_xd.v[0], jet_xd.v[1], jet_yd.v[0], jet_yd.v[1];
    distorted_by_terms.row(0) = jet_xd.v.template tail<kNumDistortion>().transpose();
    distorted_by_terms.row(1) = jet_yd.v.template tail<kNumDistortion>().transpose();
  }
  residuals[0] = fx * xd + intrinsics[2] - observed.x();
  residuals[1] = fy * yd + intrinsics[3] - observed.y();

  if (intrinsics_jacobian != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, Model::kNumParams, Eigen::RowMajor>> j(intrinsics_jacobian);
    j.template leftCols<4>() << xd, 0, 1, 0, 0, yd, 0, 1;
    if constexpr (kNumDistortion > 0) {
      j.row(0).template tail<kNumDistortion>() = fx * distorted_by_terms.row(0);
      j.row(1).template tail<kNumDistortion>() = fy * distorted_by_terms.row(1);
    }
  }
  if (pixel_by_cam != nullptr) {
    Eigen::Matrix<double, 2, 3> normalised_by_cam;
    normalised_by_cam << inverse_z, 0, -x * inverse_z, 0, inverse_z, -y * inverse_z;
    *pixel_by_cam = Eigen::Vector2d(fx, fy).asDiagonal() * distorted_by_xy * normalised_by_cam;
  }
  return true;
}

// Residual = Model's projection of the corner through cam_from_board minus
// the detected pixel. Parameters: the model's intrinsics, then the pose.
template <typename Model>
class CornerReprojectionCost final
    : public ceres::SizedCostFunction<2, Model::kNumParams, kPoseSize> {
 public:
  CornerReprojectionCost(const Eigen::Vector3d& corner_in_board, const Eigen::Vector2d& observed)
      : corner_in_board_(corner_in_board), observed_(observed) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* intrinsics = parameters[0];
    const double* pose = parameters[1];
    double* intrinsics_jacobian = jacobians != nullptr ? jacobians[0] : nullptr;
    const bool want_pose = jacobians != nullptr && jacobians[1] != nullptr;

    Eigen::Matrix3d rotation, right_jacobian;
    Eigen::Vector3d in_cam;
    if (want_pose) {
      RotationAndRightJacobian(pose, &rotation, &right_jacobian);
      in_cam = rotation * corner_in_board_;
    } else {
      // Rodrigues on the one point is cheaper than forming R.
      ceres::AngleAxisRotatePoint(pose, corner_in_board_.data(), in_cam.data());
    }
    in_cam += Eigen::Vector3d(pose[3], pose[4], pose[5]);
    Eigen::Matrix<double, 2, 3> pixel_by_cam;
    if (!ProjectResidual<Model>(intrinsics, in_cam, observed_, residuals, intrinsics_jacobian,
                                want_pose ? &pixel_by_cam : nullptr)) {
      return false;
    }
    if (want_pose) {
      Eigen::Map<Eigen::Matrix<double, 2, kPoseSize, Eigen::RowMajor>> j(jacobians[1]);
      // d(R X)/dw = -R [X]x J_r(w); d(R X + t)/dt = I.
      j.template leftCols<3>() = -pixel_by_cam * rotation * Skew(corner_in_board_) * right_jacobian;
      j.template rightCols<3>() = pixel_by_cam;
    }
    return true;
  }

 private:
  Eigen::Vector3d corner_in_board_;
  Eigen::Vector2d observed_;
};

// The same residual for a camera of a rig: the corner goes through
// rig_from_board, then cam_from_rig. Parameters: the model's intrinsics,
// cam_from_rig, rig_from_board (both angle-axis then translation).
template <typename Model>
class RigCornerReprojectionCost final
    : public ceres::SizedCostFunction<2, Model::kNumParams, kPoseSize, kPoseSize> {
 public:
  RigCornerReprojectionCost(const Eigen::Vector3d& corner_in_board, const Eigen::Vector2d& observed)
      : corner_in_board_(corner_in_board), observed_(observed) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* intrinsics = parameters[0];
    const double* cam_from_rig = parameters[1];
    const double* rig_from_board = parameters[2];
    double* intrinsics_jacobian = jacobians != nullptr ? jacobians[0] : nullptr;
    const bool want_extrinsics = jacobians != nullptr && jacobians[1] != nullptr;
    const bool want_board = jacobians != nullptr && jacobians[2] != nullptr;

    Eigen::Matrix3d cam_rotation, cam_right_jacobian, board_rotation, board_right_jacobian;
    RotationAndRightJacobian(cam_from_rig, &cam_rotation,
                             want_extrinsics ? &cam_right_jacobian : nullptr);
    RotationAndRightJacobian(rig_from_board, &board_rotation,
                             want_board ? &board_right_jacobian : nullptr);
    const Eigen::Vector3d in_rig =
        board_rotation * corner_in_board_ +
        Eigen::Vector3d(rig_from_board[3], rig_from_board[4], rig_from_board[5]);
    const Eigen::Vector3d in_cam =
        cam_rotation * in_rig + Eigen::Vector3d(cam_from_rig[3], cam_from_rig[4], cam_from_rig[5]);
    Eigen::Matrix<double, 2, 3> pixel_by_cam;
    const bool want_point = want_extrinsics || want_board;
    if (!ProjectResidual<Model>(intrinsics, in_cam, observed_, residuals, intrinsics_jacobian,
                                want_point ? &pixel_by_cam : nullptr)) {
      return false;
    }
    if (want_extrinsics) {
      Eigen::Map<Eigen::Matrix<double, 2, kPoseSize, Eigen::RowMajor>> j(jacobians[1]);
      j.template leftCols<3>() = -pixel_by_cam * cam_rotation * Skew(in_rig) * cam_right_jacobian;
      j.template rightCols<3>() = pixel_by_cam;
    }
    if (want_board) {
      const Eigen::Matrix<double, 2, 3> pixel_by_rig = pixel_by_cam * cam_rotation;
      Eigen::Map<Eigen::Matrix<double, 2, kPoseSize, Eigen::RowMajor>> j(jacobians[2]);
      j.template leftCols<3>() =
          -pixel_by_rig * board_rotation * Skew(corner_in_board_) * board_right_jacobian;
      j.template rightCols<3>() = pixel_by_rig;
    }
    return true;
  }

 private:
  Eigen::Vector3d corner_in_board_;
  Eigen::Vector2d observed_;
};

}  // namespace iris::calib
