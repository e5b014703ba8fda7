#include "iris/calib/homography.h"

#include <Eigen/SVD>
#include <cmath>
#include <vector>

#include "hartley.h"

namespace iris::calib {
namespace {

// Below this (see FlatnessRatio) the points are treated as collinear.
constexpr double kMinFlatness = 1e-9;

// Pixel error of `h` (row-major 3x3) over normalised correspondences; false
// when a point maps to (or across) the line at infinity.
bool Residuals(const Eigen::Matrix<double, 9, 1>& h, std::span<const Eigen::Vector2d> from,
               std::span<const Eigen::Vector2d> to, Eigen::VectorXd* residuals,
               Eigen::MatrixXd* jacobian) {
  const size_t n = from.size();
  residuals->resize(Eigen::Index(2 * n));
  if (jacobian) jacobian->setZero(Eigen::Index(2 * n), 9);
  double first_w = 0;
  for (size_t i = 0; i < n; ++i) {
    const double x = from[i].x(), y = from[i].y();
    const double w = h(6) * x + h(7) * y + h(8);
    if (i == 0) first_w = w;
    // All points must stay on one side of the horizon.
    if (!(w * first_w > 0)) return false;
    const double u = (h(0) * x + h(1) * y + h(2)) / w;
    const double v = (h(3) * x + h(4) * y + h(5)) / w;
    const Eigen::Index r = Eigen::Index(2 * i);
    (*residuals)(r) = u - to[i].x();
    (*residuals)(r + 1) = v - to[i].y();
    if (jacobian) {
      const Eigen::Vector3d b(x / w, y / w, 1 / w);
      jacobian->block<1, 3>(r, 0) = b.transpose();
      jacobian->block<1, 3>(r, 6) = -u * b.transpose();
      jacobian->block<1, 3>(r + 1, 3) = b.transpose();
      jacobian->block<1, 3>(r + 1, 6) = -v * b.transpose();
    }
  }
  return true;
}

// Levenberg-Marquardt on the reprojection error. The residual does not change
// with the scale of h, so J'J is singular along h; the damping keeps the
// step defined and the gradient has no component along h anyway.
void RefineReprojection(std::span<const Eigen::Vector2d> from, std::span<const Eigen::Vector2d> to,
                        Eigen::Matrix<double, 9, 1>* h) {
  Eigen::VectorXd residuals, trial_residuals;
  Eigen::MatrixXd jacobian;
  if (!Residuals(*h, from, to, &residuals, &jacobian)) return;
  double cost = residuals.squaredNorm();
  double lambda = 1e-3;
  for (int iter = 0; iter < 20 && cost > 0; ++iter) {
    const Eigen::Matrix<double, 9, 9> jtj = jacobian.transpose() * jacobian;
    const Eigen::Matrix<double, 9, 1> gradient = jacobian.transpose() * residuals;
    bool improved = false;
    while (lambda < 1e10) {
      Eigen::Matrix<double, 9, 9> damped = jtj;
      damped.diagonal().array() += lambda * (1 + jtj.diagonal().array());
      const Eigen::Matrix<double, 9, 1> step = damped.ldlt().solve(-gradient);
      Eigen::Matrix<double, 9, 1> trial = (*h + step).normalized();
      if (trial.allFinite() && Residuals(trial, from, to, &trial_residuals, nullptr) &&
          trial_residuals.squaredNorm() < cost) {
        const double previous = cost;
        *h = trial;
        cost = trial_residuals.squaredNorm();
        lambda = std::max(lambda / 10, 1e-12);
        improved = previous - cost > 1e-14 * previous;
        break;
      }
      lambda *= 10;
    }
    if (!improved) return;
    Residuals(*h, from, to, &residuals, &jacobian);
  }
}

}  // namespace

std::optional<Eigen::Matrix3d> FitHomography(std::span<const Eigen::Vector2d> points_in_board,
                                             std::span<const Eigen::Vector2d> pixels) {
  const size_t n = points_in_board.size();
  if (n < 4 || pixels.size() != n) return std::nullopt;
  const auto board_norm = HartleyNormalisation<2>(points_in_board);
  const auto pixel_norm = HartleyNormalisation<2>(pixels);
  if (!board_norm || !pixel_norm) return std::nullopt;
  if (FlatnessRatio<2>(points_in_board) < kMinFlatness || FlatnessRatio<2>(pixels) < kMinFlatness) {
    return std::nullopt;
  }

  std::vector<Eigen::Vector2d> from(n), to(n);
  for (size_t i = 0; i < n; ++i) {
    from[i] = (*board_norm * points_in_board[i].homogeneous()).hnormalized();
    to[i] = (*pixel_norm * pixels[i].homogeneous()).hnormalized();
  }

  // Each correspondence gives two rows of A h = 0. With 4 points A is 8x9;
  // a zero row makes it square so that the SVD yields all nine singular values.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(Eigen::Index(std::max<size_t>(2 * n, 9)), 9);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d b = from[i].homogeneous();
    const double u = to[i].x(), v = to[i].y();
    const Eigen::Index r = Eigen::Index(2 * i);
    a.block<1, 3>(r, 0) = b.transpose();
    a.block<1, 3>(r, 6) = -u * b.transpose();
    a.block<1, 3>(r + 1, 3) = b.transpose();
    a.block<1, 3>(r + 1, 6) = -v * b.transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  // A second (near-)null direction means the correspondences do not pin H down.
  if (!(sigma(7) > 1e-10 * sigma(0))) return std::nullopt;
  Eigen::Matrix<double, 9, 1> h = svd.matrixV().col(8);

  RefineReprojection(from, to, &h);

  const Eigen::Matrix3d normalised =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.data());
  Eigen::Matrix3d pixel_from_board = pixel_norm->inverse() * normalised * *board_norm;
  if (!pixel_from_board.allFinite()) return std::nullopt;
  if (std::abs(pixel_from_board(2, 2)) > 1e-12 * pixel_from_board.norm()) {
    pixel_from_board /= pixel_from_board(2, 2);
  } else {
    pixel_from_board.normalize();
  }
  return pixel_from_board;
}

}  // namespace iris::calib
