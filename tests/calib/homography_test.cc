#include "iris/calib/homography.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <vector>

namespace iris::calib {
namespace {

// A 9 x 6 grid of 0.03 m, as the corners of a checkerboard.
std::vector<Eigen::Vector2d> Grid() {
  std::vector<Eigen::Vector2d> points;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 9; ++c) points.emplace_back(c * 0.03, r * 0.03);
  return points;
}

// A board tilted about 30 degrees, seen by a 900 px lens: strong perspective.
Eigen::Matrix3d KnownHomography() {
  Eigen::Matrix3d h;
  h << 812.0, 95.0, 420.0, -60.0, 870.0, 310.0, 0.45, -0.30, 1.0;
  return h;
}

std::vector<Eigen::Vector2d> Map(const Eigen::Matrix3d& h, const std::vector<Eigen::Vector2d>& in) {
  std::vector<Eigen::Vector2d> out;
  for (const Eigen::Vector2d& p : in) out.push_back((h * p.homogeneous()).hnormalized());
  return out;
}

double RmsError(const Eigen::Matrix3d& h, const std::vector<Eigen::Vector2d>& from,
                const std::vector<Eigen::Vector2d>& to) {
  double sum = 0;
  for (size_t i = 0; i < from.size(); ++i) {
    sum += ((h * from[i].homogeneous()).hnormalized() - to[i]).squaredNorm();
  }
  return std::sqrt(sum / double(from.size()));
}

TEST(FitHomography, RecoversKnownHomographyExactlyWithoutNoise) {
  const std::vector<Eigen::Vector2d> board = Grid();
  const std::vector<Eigen::Vector2d> pixels = Map(KnownHomography(), board);
  const std::optional<Eigen::Matrix3d> h = FitHomography(board, pixels);
  ASSERT_TRUE(h.has_value());
  EXPECT_DOUBLE_EQ((*h)(2, 2), 1.0);
  EXPECT_LT((*h - KnownHomography()).norm() / KnownHomography().norm(), 1e-12);
  EXPECT_LT(RmsError(*h, board, pixels), 1e-9);
}

TEST(FitHomography, RecoversKnownHomographyFromFourPoints) {
  const std::vector<Eigen::Vector2d> board = {{0, 0}, {0.24, 0}, {0.24, 0.15}, {0, 0.15}};
  const std::optional<Eigen::Matrix3d> h = FitHomography(board, Map(KnownHomography(), board));
  ASSERT_TRUE(h.has_value());
  EXPECT_LT((*h - KnownHomography()).norm() / KnownHomography().norm(), 1e-12);
}

TEST(FitHomography, RefinementReachesNoWorseErrorThanTheTruthOnNoisyPixels) {
  // The fit minimises the pixel error, so on noisy data it must do at least
  // as well as the homography that generated it, and not much better.
  const std::vector<Eigen::Vector2d> board = Grid();
  std::vector<Eigen::Vector2d> pixels = Map(KnownHomography(), board);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.5);
  for (Eigen::Vector2d& p : pixels) p += Eigen::Vector2d(noise(rng), noise(rng));
  const std::optional<Eigen::Matrix3d> h = FitHomography(board, pixels);
  ASSERT_TRUE(h.has_value());
  const double fit_rms = RmsError(*h, board, pixels);
  const double truth_rms = RmsError(KnownHomography(), board, pixels);
  EXPECT_LE(fit_rms, truth_rms);
  // 54 points, 8 parameters: E[rms^2] = 2 sigma^2 (1 - 8/108).
  EXPECT_NEAR(fit_rms, 0.5 * std::sqrt(2 * (1 - 8.0 / 108)), 0.1);
}

TEST(FitHomography, RejectsFewerThanFourPoints) {
  const std::vector<Eigen::Vector2d> board = {{0, 0}, {0.24, 0}, {0.24, 0.15}};
  EXPECT_FALSE(FitHomography(board, Map(KnownHomography(), board)).has_value());
  EXPECT_FALSE(FitHomography({}, {}).has_value());
}

TEST(FitHomography, RejectsCollinearPoints) {
  std::vector<Eigen::Vector2d> board;
  for (int i = 0; i < 9; ++i) board.emplace_back(i * 0.03, 0.5 * i * 0.03);
  EXPECT_FALSE(FitHomography(board, Map(KnownHomography(), board)).has_value());
}

TEST(FitHomography, RejectsThreeCollinearPointsOfFour) {
  // Four points but three on a line: the homography is not determined.
  const std::vector<Eigen::Vector2d> board = {{0, 0}, {0.1, 0}, {0.2, 0}, {0.1, 0.1}};
  EXPECT_FALSE(FitHomography(board, Map(KnownHomography(), board)).has_value());
}

TEST(FitHomography, RejectsMismatchedLengthsAndNonFiniteValues) {
  const std::vector<Eigen::Vector2d> board = Grid();
  std::vector<Eigen::Vector2d> pixels = Map(KnownHomography(), board);
  EXPECT_FALSE(FitHomography(board, std::span(pixels).first(10)).has_value());
  pixels[3].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(FitHomography(board, pixels).has_value());
}

}  // namespace
}  // namespace iris::calib
