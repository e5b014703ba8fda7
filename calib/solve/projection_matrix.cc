#include "iris/calib/projection_matrix.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "hartley.h"

namespace iris::calib {
namespace {

// Relative spread below which the points count as coplanar (FlatnessRatio).
constexpr double kMinFlatness = 1e-6;

}  // namespace

absl::StatusOr<Eigen::Matrix<double, 3, 4>> FitProjectionMatrix(
    std::span<const Eigen::Vector3d> points_in_world, std::span<const Eigen::Vector2d> pixels) {
  const size_t n = points_in_world.size();
  if (pixels.size() != n) {
    return absl::InvalidArgumentError(fmt::format(
        "FitProjectionMatrix: {} world points but {} pixels; they must pair up", n, pixels.size()));
  }
  if (n < 6) {
    return absl::InvalidArgumentError(fmt::format(
        "FitProjectionMatrix: {} correspondences; need at least 6 (P has 11 degrees of freedom)",
        n));
  }
  const auto world_norm = HartleyNormalisation<3>(points_in_world);
  const auto pixel_norm = HartleyNormalisation<2>(pixels);
  if (!world_norm || !pixel_norm) {
    return absl::InvalidArgumentError(
        "FitProjectionMatrix: the points are not finite or all coincide");
  }
  const double flatness = FlatnessRatio<3>(points_in_world);
  if (!(flatness > kMinFlatness)) {
    return absl::InvalidArgumentError(fmt::format(
        "FitProjectionMatrix: the {} world points are coplanar (thickness/extent {:.2g}); P needs "
        "points off a single plane (for a planar board use FitHomography and Zhang)",
        n, flatness));
  }

  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(Eigen::Index(2 * n), 12);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector4d x = *world_norm * points_in_world[i].homogeneous();
    const Eigen::Vector2d p = (*pixel_norm * pixels[i].homogeneous()).hnormalized();
    const Eigen::Index r = Eigen::Index(2 * i);
    a.block<1, 4>(r, 0) = x.transpose();
    a.block<1, 4>(r, 8) = -p.x() * x.transpose();
    a.block<1, 4>(r + 1, 4) = x.transpose();
    a.block<1, 4>(r + 1, 8) = -p.y() * x.transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  if (!(sigma(10) > 1e-10 * sigma(0))) {
    return absl::InvalidArgumentError(fmt::format(
        "FitProjectionMatrix: the {} correspondences do not determine P (rank deficient, "
        "singular value ratio {:.2g}); use points spread in depth and across the image",
        n, sigma(10) / sigma(0)));
  }
  const Eigen::Matrix<double, 12, 1> p_vector = svd.matrixV().col(11);
  const Eigen::Matrix<double, 3, 4> normalised =
      Eigen::Map<const Eigen::Matrix<double, 3, 4, Eigen::RowMajor>>(p_vector.data());
  Eigen::Matrix<double, 3, 4> p = pixel_norm->inverse() * normalised * *world_norm;
  double scale = p.block<1, 3>(2, 0).norm();
  if (p.leftCols<3>().determinant() < 0) scale = -scale;
  p /= scale;
  if (!p.allFinite()) {
    return absl::InvalidArgumentError("FitProjectionMatrix: the fit came out non-finite");
  }
  return p;
}

CameraFromProjection DecomposeProjectionMatrix(const Eigen::Matrix<double, 3, 4>& P) {
  // Normalise the sign so that P = s K [R | t] with s > 0 and det R = +1.
  Eigen::Matrix<double, 3, 4> p = P;
  if (p.leftCols<3>().determinant() < 0) p = -p;
  const Eigen::Matrix3d m = p.leftCols<3>();

  // RQ from QR: with E the exchange matrix, (E M)' = Q' R' gives
  // M = (E R'' E) (E Q''), an upper-triangular times an orthogonal matrix.
  Eigen::Matrix3d exchange;
  exchange << 0, 0, 1, 0, 1, 0, 1, 0, 0;
  const Eigen::HouseholderQR<Eigen::Matrix3d> qr((exchange * m).transpose());
  const Eigen::Matrix3d r_upper = qr.matrixQR().triangularView<Eigen::Upper>();
  const Eigen::Matrix3d q = qr.householderQ();
  Eigen::Matrix3d k = exchange * r_upper.transpose() * exchange;
  Eigen::Matrix3d rotation = exchange * q.transpose();
  // Make K's diagonal positive; D^2 = I keeps the product unchanged.
  const Eigen::Vector3d signs(k(0, 0) < 0 ? -1 : 1, k(1, 1) < 0 ? -1 : 1, k(2, 2) < 0 ? -1 : 1);
  k = k * signs.asDiagonal();
  rotation = signs.asDiagonal() * rotation;
  // det M > 0 and det K > 0 leave det R = +1.
  const Eigen::Vector3d translation = k.triangularView<Eigen::Upper>().solve(p.col(3));

  CameraFromProjection result;
  result.K = k / k(2, 2);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) result.cam_from_world.rotation[size_t(r * 3 + c)] = rotation(r, c);
    result.cam_from_world.translation[size_t(r)] = translation(r);
  }
  return result;
}

}  // namespace iris::calib
