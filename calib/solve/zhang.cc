#include "iris/calib/zhang.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "absl/status/status.h"

namespace iris::calib {
namespace {

// Relative singular value below which a direction counts as unconstrained.
constexpr double kRankTolerance = 1e-8;

// h_i' B h_j for columns i, j of `h`, as a row over the unknowns of B. The
// full form has unknowns (B11, B22, B13, B23, B33); B12 = 0 is zero skew.
Eigen::Matrix<double, 1, 5> ConicRow(const Eigen::Matrix3d& h, int i, int j) {
  Eigen::Matrix<double, 1, 5> row;
  row << h(0, i) * h(0, j), h(1, i) * h(1, j), h(0, i) * h(2, j) + h(2, i) * h(0, j),
      h(1, i) * h(2, j) + h(2, i) * h(1, j), h(2, i) * h(2, j);
  return row;
}

absl::StatusOr<Eigen::Matrix3d> SolveFull(const std::vector<Eigen::Matrix3d>& views) {
  Eigen::MatrixXd a(Eigen::Index(2 * views.size()), 5);
  for (size_t v = 0; v < views.size(); ++v) {
    a.row(Eigen::Index(2 * v)) = ConicRow(views[v], 0, 1);
    a.row(Eigen::Index(2 * v + 1)) = ConicRow(views[v], 0, 0) - ConicRow(views[v], 1, 1);
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  if (!(sigma(3) > kRankTolerance * sigma(0))) {
    return absl::FailedPreconditionError(fmt::format(
        "Zhang: the {} views lack tilt: their boards are (nearly) parallel to one another or to "
        "the image plane, so the intrinsics are not determined (singular value ratio {:.2g}); "
        "tilt the board 20-45 degrees about different axes",
        views.size(), sigma(3) / sigma(0)));
  }
  Eigen::Matrix<double, 5, 1> b = svd.matrixV().col(4);
  if (b(0) < 0) b = -b;
  const double b11 = b(0), b22 = b(1), b13 = b(2), b23 = b(3), b33 = b(4);
  const double lambda = b33 - b13 * b13 / b11 - b23 * b23 / b22;
  if (!(b11 > 0) || !(b22 > 0) || !(lambda > 0)) {
    return absl::FailedPreconditionError(fmt::format(
        "Zhang: the conic B = K^-T K^-1 from the {} views is not positive-definite (B11={:.3g} "
        "B22={:.3g} lambda={:.3g}); the views are inconsistent or lack tilt",
        views.size(), b11, b22, lambda));
  }
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = std::sqrt(lambda / b11);
  k(1, 1) = std::sqrt(lambda / b22);
  k(0, 2) = -b13 / b11;
  k(1, 2) = -b23 / b22;
  return k;
}

// Principal point at the origin (the image centre after normalisation):
// B = diag(1/fx^2, 1/fy^2, 1), linear in (1/fx^2, 1/fy^2), or in 1/f^2 alone
// when `single_focal`.
absl::StatusOr<Eigen::Matrix3d> SolveCentred(const std::vector<Eigen::Matrix3d>& views,
                                             bool single_focal) {
  const int unknowns = single_focal ? 1 : 2;
  Eigen::MatrixXd a(Eigen::Index(2 * views.size()), unknowns);
  Eigen::VectorXd rhs(Eigen::Index(2 * views.size()));
  for (size_t v = 0; v < views.size(); ++v) {
    const Eigen::Matrix3d& h = views[v];
    const Eigen::Index r = Eigen::Index(2 * v);
    const Eigen::Vector2d row_orthogonal(h(0, 0) * h(0, 1), h(1, 0) * h(1, 1));
    const Eigen::Vector2d row_equal_norm(h(0, 0) * h(0, 0) - h(0, 1) * h(0, 1),
                                         h(1, 0) * h(1, 0) - h(1, 1) * h(1, 1));
    if (single_focal) {
      a(r, 0) = row_orthogonal.sum();
      a(r + 1, 0) = row_equal_norm.sum();
    } else {
      a.row(r) = row_orthogonal.transpose();
      a.row(r + 1) = row_equal_norm.transpose();
    }
    rhs(r) = -h(2, 0) * h(2, 1);
    rhs(r + 1) = -(h(2, 0) * h(2, 0) - h(2, 1) * h(2, 1));
  }
  // The right-hand side is the perspective part of the homographies (their
  // third row), zero for a board parallel to the image plane.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  if (!(rhs.norm() > kRankTolerance) || !(sigma(0) > kRankTolerance) ||
      !(sigma(unknowns - 1) > kRankTolerance * sigma(0))) {
    return absl::FailedPreconditionError(fmt::format(
        "Zhang: the {} view(s) lack tilt: with the principal point at the image centre the "
        "focal length{} still not determined; tilt the board 20-45 degrees",
        views.size(), single_focal ? " is" : "s are"));
  }
  const Eigen::VectorXd inverse_f2 = svd.solve(rhs);
  const double a11 = inverse_f2(0);
  const double a22 = single_focal ? a11 : inverse_f2(1);
  if (!(a11 > 0) || !(a22 > 0)) {
    return absl::FailedPreconditionError(fmt::format(
        "Zhang: the conic B = K^-T K^-1 from the {} view(s) is not positive-definite "
        "(1/fx^2={:.3g} 1/fy^2={:.3g}, normalised); the views are inconsistent or lack tilt",
        views.size(), a11, a22));
  }
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = 1 / std::sqrt(a11);
  k(1, 1) = 1 / std::sqrt(a22);
  return k;
}

}  // namespace

absl::StatusOr<Eigen::Matrix3d> IntrinsicsFromHomographies(
    std::span<const Eigen::Matrix3d> pixel_from_board, int width, int height,
    bool centred_principal_point) {
  if (pixel_from_board.empty()) {
    return absl::InvalidArgumentError("Zhang: no homographies; need at least one view");
  }
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("Zhang: image size must be positive, got {}x{}", width, height));
  }
  // Pixels relative to the image centre, in units of half the larger side:
  // K becomes O(1), which keeps the products in the conic rows well scaled.
  const double scale = std::max(width, height) / 2.0;
  const Eigen::Vector2d centre((width - 1) / 2.0, (height - 1) / 2.0);
  Eigen::Matrix3d normalised_from_pixel = Eigen::Matrix3d::Identity();
  normalised_from_pixel.topLeftCorner<2, 2>() /= scale;
  normalised_from_pixel.topRightCorner<2, 1>() = -centre / scale;

  std::vector<Eigen::Matrix3d> views;
  for (size_t v = 0; v < pixel_from_board.size(); ++v) {
    Eigen::Matrix3d h = normalised_from_pixel * pixel_from_board[v];
    // Only the first two columns enter the constraints; scaling by their
    // norm makes the result independent of the board's origin and units.
    const double norm = h.leftCols<2>().norm();
    if (!h.allFinite() || !(norm > 0)) {
      return absl::InvalidArgumentError(
          fmt::format("Zhang: homography {} is zero or not finite", v));
    }
    const Eigen::Vector3d sigma = Eigen::JacobiSVD<Eigen::Matrix3d>(h).singularValues();
    if (!(sigma(2) > 1e-12 * sigma(0))) {
      return absl::InvalidArgumentError(fmt::format(
          "Zhang: homography {} is singular (condition {:.2g}); it maps the board to a line", v,
          sigma(0) / sigma(2)));
    }
    views.push_back(h / norm);
  }

  absl::StatusOr<Eigen::Matrix3d> k_normalised =
      views.size() >= 3 && !centred_principal_point
          ? SolveFull(views)
          : SolveCentred(views, /*single_focal=*/views.size() == 1);
  if (!k_normalised.ok()) return k_normalised.status();
  const Eigen::Matrix3d k = normalised_from_pixel.inverse() * *k_normalised;
  if (!k.allFinite()) {
    return absl::FailedPreconditionError("Zhang: the intrinsics came out non-finite");
  }
  return k;
}

geometry::Rigid3 CamFromBoardFromHomography(const Eigen::Matrix3d& K, const Eigen::Matrix3d& H) {
  const Eigen::Matrix3d m = K.inverse() * H;
  double lambda = 2 / (m.col(0).norm() + m.col(1).norm());
  if (lambda * m(2, 2) < 0) lambda = -lambda;
  const Eigen::Vector3d r1 = lambda * m.col(0);
  const Eigen::Vector3d r2 = lambda * m.col(1);
  Eigen::Matrix3d q;
  q << r1, r2, r1.cross(r2);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(q, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  if ((u * svd.matrixV().transpose()).determinant() < 0) u.col(2) = -u.col(2);
  const Eigen::Matrix3d rotation = u * svd.matrixV().transpose();
  const Eigen::Vector3d translation = lambda * m.col(2);

  geometry::Rigid3 cam_from_board;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) cam_from_board.rotation[size_t(r * 3 + c)] = rotation(r, c);
    cam_from_board.translation[size_t(r)] = translation(r);
  }
  return cam_from_board;
}

}  // namespace iris::calib
