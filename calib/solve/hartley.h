// Hartley normalisation for the DLT fits (private to calib): a similarity
// that moves the points' centroid to the origin and scales their mean
// distance from it to sqrt(dimension).
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <optional>
#include <span>

namespace iris::calib {

// The (N+1)x(N+1) similarity `normalised_from_original` for N-D points;
// nullopt when the points are all equal (or a value is not finite).
template <int N>
std::optional<Eigen::Matrix<double, N + 1, N + 1>> HartleyNormalisation(
    std::span<const Eigen::Matrix<double, N, 1>> points) {
  if (points.empty()) return std::nullopt;
  Eigen::Matrix<double, N, 1> centroid = Eigen::Matrix<double, N, 1>::Zero();
  for (const auto& p : points) centroid += p;
  centroid /= double(points.size());
  double mean_distance = 0;
  for (const auto& p : points) mean_distance += (p - centroid).norm();
  mean_distance /= double(points.size());
  if (!std::isfinite(mean_distance) || !(mean_distance > 0)) return std::nullopt;
  const double scale = std::sqrt(double(N)) / mean_distance;
  Eigen::Matrix<double, N + 1, N + 1> t = Eigen::Matrix<double, N + 1, N + 1>::Identity();
  t.template topLeftCorner<N, N>() *= scale;
  t.template topRightCorner<N, 1>() = -scale * centroid;
  return t;
}

// Ratio of the smallest to the largest principal spread of the points
// (the square root of the eigenvalue ratio of their scatter): 0 when they lie
// in a subspace of lower dimension (collinear in 2-D, coplanar in 3-D).
template <int N>
double FlatnessRatio(std::span<const Eigen::Matrix<double, N, 1>> points) {
  Eigen::Matrix<double, N, 1> centroid = Eigen::Matrix<double, N, 1>::Zero();
  for (const auto& p : points) centroid += p;
  centroid /= double(points.size());
  Eigen::Matrix<double, N, N> scatter = Eigen::Matrix<double, N, N>::Zero();
  for (const auto& p : points) scatter += (p - centroid) * (p - centroid).transpose();
  const Eigen::Matrix<double, N, 1> eigenvalues =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>>(scatter, Eigen::EigenvaluesOnly)
          .eigenvalues();
  if (!(eigenvalues(N - 1) > 0)) return 0;
  return std::sqrt(std::max(0.0, eigenvalues(0)) / eigenvalues(N - 1));
}

}  // namespace iris::calib
