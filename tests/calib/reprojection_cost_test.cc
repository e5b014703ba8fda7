#include "reprojection_cost.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/numeric_diff_cost_function.h>
#include <ceres/rotation.h>
#include <gtest/gtest.h>

#include <array>
#include <vector>

#include "iris/geometry/camera_models.h"

namespace iris::calib {
namespace {

// The same residual written the obvious way, for Ceres to differentiate.
template <typename Model>
struct PlainReprojection {
  template <typename T>
  bool operator()(const T* intrinsics, const T* cam_from_board, T* residual) const {
    const T corner[3] = {T(corner_in_board.x()), T(corner_in_board.y()), T(corner_in_board.z())};
    T corner_in_cam[3];
    ceres::AngleAxisRotatePoint(cam_from_board, corner, corner_in_cam);
    for (int i = 0; i < 3; ++i) corner_in_cam[i] += cam_from_board[3 + i];
    T pixel[2];
    if (!Model::ImgFromCam(intrinsics, corner_in_cam, pixel)) return false;
    residual[0] = pixel[0] - T(observed.x());
    residual[1] = pixel[1] - T(observed.y());
    return true;
  }
  Eigen::Vector3d corner_in_board;
  Eigen::Vector2d observed;
};

// Lens parameters of each model, moderate distortion.
template <typename Model>
std::vector<double> Intrinsics() {
  std::vector<double> p = {900, 880, 640, 470};
  const std::array<double, 8> distortion = {-0.28, 0.09, 0.0008, -0.0005, 0.02, 0.01, -0.02, 0.003};
  if constexpr (Model::kId == geometry::ModelId::kKannalaBrandt4) {
    p.insert(p.end(), {0.05, -0.01, 0.003, -0.0004});
  } else {
    for (int i = 0; i < Model::kNumParams - 4; ++i) p.push_back(distortion[size_t(i)]);
  }
  return p;
}

struct Case {
  std::array<double, kPoseSize> cam_from_board;
  Eigen::Vector3d corner_in_board;
};

// Rotations from zero through the small-angle branch to large ones.
std::vector<Case> Cases() {
  return {
      {{0, 0, 0, -0.1, -0.05, 0.6}, {0.06, 0.03, 0}},
      {{1e-9, -2e-9, 5e-10, 0.02, 0.01, 0.5}, {0.09, 0.12, 0}},
      {{3e-7, 1e-7, -2e-7, 0.02, 0.01, 0.5}, {0.0, 0.15, 0}},
      {{0.3, -0.2, 0.1, -0.12, -0.08, 0.7}, {0.21, 0.12, 0}},
      {{-0.6, 0.5, 1.2, 0.05, -0.1, 0.9}, {0.15, 0.03, 0.01}},
      {{2.5, -0.4, 0.3, 0.0, 0.05, 0.8}, {0.03, 0.09, 0}},
  };
}

template <typename Model>
class CornerReprojectionCostTest : public ::testing::Test {};
using Models = ::testing::Types<geometry::Pinhole, geometry::RadTan5, geometry::RadTan8,
                                geometry::KannalaBrandt4>;
TYPED_TEST_SUITE(CornerReprojectionCostTest, Models);

template <int kParams>
struct Evaluation {
  bool ok = false;
  std::array<double, 2> residual{};
  std::array<double, 2 * kParams> by_intrinsics{};
  std::array<double, 2 * kPoseSize> by_pose{};
};

template <int kParams>
Evaluation<kParams> Evaluate(const ceres::CostFunction& cost, const double* intrinsics,
                             const double* pose) {
  Evaluation<kParams> e;
  const double* parameters[2] = {intrinsics, pose};
  double* jacobians[2] = {e.by_intrinsics.data(), e.by_pose.data()};
  e.ok = cost.Evaluate(parameters, e.residual.data(), jacobians);
  return e;
}

TYPED_TEST(CornerReprojectionCostTest, MatchesAutomaticAndNumericDerivatives) {
  using Model = TypeParam;
  constexpr int kParams = Model::kNumParams;
  const std::vector<double> intrinsics = Intrinsics<Model>();
  for (const Case& c : Cases()) {
    const Eigen::Vector2d observed(600, 400);
    const CornerReprojectionCost<Model> analytic(c.corner_in_board, observed);
    const ceres::AutoDiffCostFunction<PlainReprojection<Model>, 2, kParams, kPoseSize> automatic(
        new PlainReprojection<Model>{c.corner_in_board, observed});
    const ceres::NumericDiffCostFunction<PlainReprojection<Model>, ceres::RIDDERS, 2, kParams,
                                         kPoseSize>
        numeric(new PlainReprojection<Model>{c.corner_in_board, observed});
    const auto ours = Evaluate<kParams>(analytic, intrinsics.data(), c.cam_from_board.data());
    const auto reference = Evaluate<kParams>(automatic, intrinsics.data(), c.cam_from_board.data());
    const auto finite = Evaluate<kParams>(numeric, intrinsics.data(), c.cam_from_board.data());
    ASSERT_TRUE(ours.ok && reference.ok && finite.ok);
    for (int i = 0; i < 2; ++i) EXPECT_NEAR(ours.residual[i], reference.residual[i], 1e-9);
    // Pixels per unit parameter reach 1e3 (fx * d/dk1 at the image edge).
    for (size_t i = 0; i < ours.by_intrinsics.size(); ++i) {
      EXPECT_NEAR(ours.by_intrinsics[i], reference.by_intrinsics[i],
                  1e-9 * (1 + std::abs(reference.by_intrinsics[i])))
          << "d residual / d intrinsics, entry " << i;
      EXPECT_NEAR(ours.by_intrinsics[i], finite.by_intrinsics[i],
                  1e-5 * (1 + std::abs(finite.by_intrinsics[i])))
          << "numeric, entry " << i;
    }
    // Below about 1e-6 rad Ceres's angle-axis rotation loses digits to
    // 1 - cos(theta) (and goes first-order below 1.5e-8); allow for that
    // there, and hold both to the numeric derivative.
    const double theta =
        Eigen::Vector3d(c.cam_from_board[0], c.cam_from_board[1], c.cam_from_board[2]).norm();
    const double small_angle_slack = theta < 1e-3 ? 1e-6 : 0;
    for (size_t i = 0; i < ours.by_pose.size(); ++i) {
      EXPECT_NEAR(ours.by_pose[i], reference.by_pose[i],
                  1e-9 * (1 + std::abs(reference.by_pose[i])) + small_angle_slack)
          << "d residual / d pose, entry " << i << ", angle-axis " << c.cam_from_board[0] << " "
          << c.cam_from_board[1] << " " << c.cam_from_board[2];
      EXPECT_NEAR(ours.by_pose[i], finite.by_pose[i], 1e-5 * (1 + std::abs(finite.by_pose[i])))
          << "numeric, entry " << i;
    }
  }
}

TYPED_TEST(CornerReprojectionCostTest, ResidualAloneEqualsResidualWithDerivatives) {
  using Model = TypeParam;
  const std::vector<double> intrinsics = Intrinsics<Model>();
  for (const Case& c : Cases()) {
    const CornerReprojectionCost<Model> cost(c.corner_in_board, Eigen::Vector2d(600, 400));
    const auto with = Evaluate<Model::kNumParams>(cost, intrinsics.data(), c.cam_from_board.data());
    const double* parameters[2] = {intrinsics.data(), c.cam_from_board.data()};
    std::array<double, 2> alone{};
    ASSERT_TRUE(cost.Evaluate(parameters, alone.data(), nullptr));
    ASSERT_TRUE(with.ok);
    EXPECT_NEAR(alone[0], with.residual[0], 1e-9);
    EXPECT_NEAR(alone[1], with.residual[1], 1e-9);
  }
}

TYPED_TEST(CornerReprojectionCostTest, RefusesACornerBehindTheCamera) {
  using Model = TypeParam;
  const std::vector<double> intrinsics = Intrinsics<Model>();
  const std::array<double, kPoseSize> behind = {0, 0, 0, 0, 0, -0.5};
  const CornerReprojectionCost<Model> cost(Eigen::Vector3d(0.03, 0.03, 0),
                                           Eigen::Vector2d(600, 400));
  EXPECT_FALSE(Evaluate<Model::kNumParams>(cost, intrinsics.data(), behind.data()).ok);
  const double* parameters[2] = {intrinsics.data(), behind.data()};
  std::array<double, 2> residual{};
  EXPECT_FALSE(cost.Evaluate(parameters, residual.data(), nullptr));
}

// The rig residual written the obvious way: board to rig, rig to camera.
template <typename Model>
struct PlainRigReprojection {
  template <typename T>
  bool operator()(const T* intrinsics, const T* cam_from_rig, const T* rig_from_board,
                  T* residual) const {
    const T corner[3] = {T(corner_in_board.x()), T(corner_in_board.y()), T(corner_in_board.z())};
    T in_rig[3], in_cam[3];
    ceres::AngleAxisRotatePoint(rig_from_board, corner, in_rig);
    for (int i = 0; i < 3; ++i) in_rig[i] += rig_from_board[3 + i];
    ceres::AngleAxisRotatePoint(cam_from_rig, in_rig, in_cam);
    for (int i = 0; i < 3; ++i) in_cam[i] += cam_from_rig[3 + i];
    T pixel[2];
    if (!Model::ImgFromCam(intrinsics, in_cam, pixel)) return false;
    residual[0] = pixel[0] - T(observed.x());
    residual[1] = pixel[1] - T(observed.y());
    return true;
  }
  Eigen::Vector3d corner_in_board;
  Eigen::Vector2d observed;
};

TYPED_TEST(CornerReprojectionCostTest, RigCostMatchesNumericDerivativesAndTheComposedPose) {
  using Model = TypeParam;
  constexpr int kParams = Model::kNumParams;
  const std::vector<double> intrinsics = Intrinsics<Model>();
  // A second camera 12 cm to the right, yawed 5 degrees, and a tiny rotation.
  const std::vector<std::array<double, kPoseSize>> cam_from_rigs = {
      {0, -0.087, 0, -0.12, 0, 0.01}, {1e-9, 0, -2e-9, 0.3, -0.02, 0}};
  for (const std::array<double, kPoseSize>& cam_from_rig : cam_from_rigs) {
    for (const Case& c : Cases()) {
      const Eigen::Vector2d observed(600, 400);
      const RigCornerReprojectionCost<Model> analytic(c.corner_in_board, observed);
      // Central differences: from its first step of 1% of a parameter,
      // Ridders' extrapolation misses the translation derivatives of the
      // radtan lenses by up to 4% at these far-off-axis points.
      const ceres::NumericDiffCostFunction<PlainRigReprojection<Model>, ceres::CENTRAL, 2, kParams,
                                           kPoseSize, kPoseSize>
          numeric(new PlainRigReprojection<Model>{c.corner_in_board, observed});
      const double* parameters[3] = {intrinsics.data(), cam_from_rig.data(),
                                     c.cam_from_board.data()};
      std::array<double, 2> ours{}, finite{};
      std::array<double, 2 * kParams> ours_k{}, finite_k{};
      std::array<double, 2 * kPoseSize> ours_rig{}, finite_rig{}, ours_board{}, finite_board{};
      double* ours_jacobians[3] = {ours_k.data(), ours_rig.data(), ours_board.data()};
      double* finite_jacobians[3] = {finite_k.data(), finite_rig.data(), finite_board.data()};
      const bool in_front = analytic.Evaluate(parameters, ours.data(), ours_jacobians);
      // Where the composed point is behind the camera both refuse it.
      ASSERT_EQ(in_front, numeric.Evaluate(parameters, finite.data(), finite_jacobians));
      if (!in_front) continue;
      for (int i = 0; i < 2; ++i) EXPECT_NEAR(ours[i], finite[i], 1e-9);
      for (size_t i = 0; i < ours_k.size(); ++i) {
        EXPECT_NEAR(ours_k[i], finite_k[i], 1e-5 * (1 + std::abs(finite_k[i]))) << i;
      }
      for (size_t i = 0; i < ours_rig.size(); ++i) {
        EXPECT_NEAR(ours_rig[i], finite_rig[i], 1e-5 * (1 + std::abs(finite_rig[i])))
            << "d residual / d cam_from_rig, entry " << i;
        EXPECT_NEAR(ours_board[i], finite_board[i], 1e-5 * (1 + std::abs(finite_board[i])))
            << "d residual / d rig_from_board, entry " << i;
      }
      // With cam_from_rig the identity it is the single-camera residual.
      const std::array<double, kPoseSize> identity{};
      const double* at_identity[3] = {intrinsics.data(), identity.data(), c.cam_from_board.data()};
      std::array<double, 2> rig_residual{};
      ASSERT_TRUE(analytic.Evaluate(at_identity, rig_residual.data(), nullptr));
      const CornerReprojectionCost<Model> single(c.corner_in_board, observed);
      const auto alone = Evaluate<kParams>(single, intrinsics.data(), c.cam_from_board.data());
      EXPECT_NEAR(rig_residual[0], alone.residual[0], 1e-9);
      EXPECT_NEAR(rig_residual[1], alone.residual[1], 1e-9);
    }
  }
}

}  // namespace
}  // namespace iris::calib
