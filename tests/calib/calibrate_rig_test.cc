#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "iris/calib/rig.h"
#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;
using testing::ObserveWholeBoards;
using testing::TiltedPoses;

constexpr double kDegToRad = std::numbers::pi / 180;

// A second camera `baseline_m` to the right of the first, yawed towards it.
geometry::Rigid3 CamFromRig(double baseline_m, double yaw_deg) {
  const geometry::Rigid3 yaw = geometry::Rigid3::FromAngleAxis({0, yaw_deg * kDegToRad, 0}, {});
  return yaw * geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-baseline_m, 0, 0});
}

double AngleDeg(const geometry::Rigid3& a, const geometry::Rigid3& b) {
  const std::array<double, 3> w = (a.Inverse() * b).AngleAxis();
  return Eigen::Vector3d(w.data()).norm() / kDegToRad;
}

double TranslationErrorMm(const geometry::Rigid3& a, const geometry::Rigid3& b) {
  return (Eigen::Vector3d(a.translation.data()) - Eigen::Vector3d(b.translation.data())).norm() *
         1e3;
}

struct SyntheticRig {
  std::vector<geometry::Camera> lenses;
  std::vector<geometry::Rigid3> cam_from_rig;
  std::vector<geometry::Rigid3> rig_from_board;
};

// The boards posed for camera 0; every camera sees each whole board or nothing.
std::vector<RigCameraViews> Observe(const SyntheticRig& rig, double noise_px, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<RigCameraViews> cameras;
  for (size_t c = 0; c < rig.lenses.size(); ++c) {
    std::vector<geometry::Rigid3> cam_from_board;
    for (const geometry::Rigid3& pose : rig.rig_from_board) {
      cam_from_board.push_back(rig.cam_from_rig[c] * pose);
    }
    cameras.push_back(
        {"cam" + std::to_string(c), rig.lenses[c].model, rig.lenses[c].width, rig.lenses[c].height,
         ObserveWholeBoards(rig.lenses[c], Checkerboard9x6(), cam_from_board, noise_px, &rng)});
  }
  return cameras;
}

SyntheticRig Stereo(int views = 24) {
  SyntheticRig rig;
  rig.lenses = {testing::RadTan5Truth(), testing::RadTan5Truth()};
  rig.cam_from_rig = {geometry::Rigid3{}, CamFromRig(0.12, -4)};
  rig.rig_from_board = TiltedPoses(rig.lenses[0], Checkerboard9x6(), views, 7);
  return rig;
}

int ViewsSeen(const RigCameraViews& camera) {
  int seen = 0;
  for (const ViewObservations& view : camera.views) seen += !view.corners.empty();
  return seen;
}

TEST(CalibrateRig, RecoversAStereoPairsBaselineRotationAndIntrinsics) {
  const SyntheticRig truth = Stereo();
  const std::vector<RigCameraViews> cameras = Observe(truth, 0.2, 1);
  // Camera 1 misses some boards that camera 0 sees whole, as on a real rig.
  ASSERT_LT(ViewsSeen(cameras[1]), ViewsSeen(cameras[0]));
  ASSERT_GE(ViewsSeen(cameras[1]), 8);

  absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(rig.ok()) << rig.status();
  ASSERT_EQ(rig->cameras.size(), 2u);
  const RigCameraResult& right = rig->cameras[1];
  EXPECT_EQ(right.parent, 0);
  EXPECT_NEAR(right.baseline_m, 0.12, 1e-3);
  EXPECT_LT(TranslationErrorMm(right.cam_from_rig, truth.cam_from_rig[1]), 1.0);
  // Within 4 sigma of the predicted rotation error (the angle-axis sigmas
  // combined): a fixed bound would hold for one noise draw and not another.
  const double rotation_sigma_deg = Eigen::Vector3d(right.rotation_std_deg.data()).norm();
  EXPECT_GT(rotation_sigma_deg, 0);
  std::printf("rotation error %.4f deg, predicted sigma %.4f deg\n",
              AngleDeg(right.cam_from_rig, truth.cam_from_rig[1]), rotation_sigma_deg);
  EXPECT_LT(AngleDeg(right.cam_from_rig, truth.cam_from_rig[1]), 4 * rotation_sigma_deg)
      << "sigma " << rotation_sigma_deg << " deg";
  // The error is within what the error bars allow.
  EXPECT_GT(right.baseline_std_mm, 0);
  EXPECT_LT(std::abs(right.baseline_m - 0.12) * 1e3, 4 * right.baseline_std_mm);
  for (size_t c = 0; c < 2; ++c) {
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(rig->cameras[c].camera.params[size_t(i)], truth.lenses[c].params[size_t(i)],
                  4 * rig->cameras[c].param_std[size_t(i)] + 0.05)
          << "camera " << c << " parameter " << i;
    }
  }
  EXPECT_NEAR(rig->rms_px, 0.2 * std::sqrt(2.0), 0.05);
  EXPECT_TRUE(rig->warnings.empty()) << rig->warnings[0].message;
  EXPECT_EQ(rig->shared_views[0][1], ViewsSeen(cameras[1]));
  EXPECT_EQ(rig->rig_from_board.size(), truth.rig_from_board.size());
}

TEST(CalibrateRig, ReachesACameraThatSharesNoViewWithCameraZeroThroughAnother) {
  // Three cameras in a row, 10 cm apart, the boards held before the middle
  // one; camera 0 and camera 2 never see a board at the same instant.
  SyntheticRig rig;
  rig.lenses = {testing::RadTan5Truth(), testing::PinholeTruth(), testing::RadTan5Truth()};
  rig.cam_from_rig = {geometry::Rigid3{}, CamFromRig(0.1, 0), CamFromRig(0.2, 0)};
  for (const geometry::Rigid3& cam1_from_board :
       TiltedPoses(rig.lenses[1], Checkerboard9x6(), 40, 11)) {
    rig.rig_from_board.push_back(rig.cam_from_rig[1].Inverse() * cam1_from_board);
  }
  std::vector<RigCameraViews> cameras = Observe(rig, 0.2, 2);
  for (size_t v = 0; v < rig.rig_from_board.size(); ++v) {
    cameras[v % 2 == 0 ? 2 : 0].views[v].corners.clear();
  }
  absl::StatusOr<RigCalibrationResult> result = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->shared_views[0][2], 0);
  ASSERT_GT(result->shared_views[1][2], 4);
  EXPECT_EQ(result->cameras[2].parent, 1);
  EXPECT_NEAR(result->cameras[2].baseline_m, 0.2, 2e-3);
  EXPECT_LT(TranslationErrorMm(result->cameras[2].cam_from_rig, rig.cam_from_rig[2]), 2.0);
  EXPECT_LT(AngleDeg(result->cameras[2].cam_from_rig, rig.cam_from_rig[2]), 0.1);
}

TEST(CalibrateRig, CalibratesAFisheyeBesideANarrowLensOfAnotherSize) {
  SyntheticRig rig;
  const std::vector<double> mild = {-0.05, 0.02, 0, 0, 0};
  absl::StatusOr<geometry::Camera> narrow =
      geometry::Camera::Create(geometry::ModelId::kRadTan5, 640, 480, 1100, 1100, 321, 243, mild);
  ASSERT_TRUE(narrow.ok());
  rig.lenses = {testing::KannalaBrandt4Truth(), *narrow};
  rig.cam_from_rig = {geometry::Rigid3{}, CamFromRig(0.06, 0)};
  // Boards far enough for the narrow lens; the fisheye sees them small.
  testing::PoseRange range;
  range.max_tilt_deg = 35;
  rig.rig_from_board = TiltedPoses(*narrow, Checkerboard9x6(), 30, 5, range);
  const std::vector<RigCameraViews> cameras = Observe(rig, 0.1, 3);
  absl::StatusOr<RigCalibrationResult> result = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->cameras[0].camera.model, geometry::ModelId::kKannalaBrandt4);
  EXPECT_EQ(result->cameras[1].camera.width, 640);
  EXPECT_NEAR(result->cameras[1].baseline_m, 0.06, 1e-3);
  EXPECT_LT(AngleDeg(result->cameras[1].cam_from_rig, rig.cam_from_rig[1]), 0.1);
}

TEST(CalibrateRig, PredictsTheBaselinesSpreadOverRepeatedNoise) {
  const SyntheticRig truth = Stereo();
  std::vector<double> baselines;
  double predicted = 0;
  constexpr int kDraws = 40;
  for (int draw = 0; draw < kDraws; ++draw) {
    RigCalibrationOptions options;
    absl::StatusOr<RigCalibrationResult> rig =
        CalibrateRig(Checkerboard9x6(), Observe(truth, 0.3, 100 + uint32_t(draw)), options);
    ASSERT_TRUE(rig.ok()) << rig.status();
    baselines.push_back(rig->cameras[1].baseline_m * 1e3);
    predicted += rig->cameras[1].baseline_std_mm / kDraws;
  }
  double mean = 0, variance = 0;
  for (double b : baselines) mean += b / kDraws;
  for (double b : baselines) variance += (b - mean) * (b - mean) / (kDraws - 1);
  const double ratio = predicted / std::sqrt(variance);
  // 40 draws know a standard deviation to about 11%.
  EXPECT_GT(ratio, 0.7);
  EXPECT_LT(ratio, 1.4);
}

TEST(CalibrateRig, WarnsWhenOneCamerasBoardsMovedBetweenItsFrames) {
  SyntheticRig truth = Stereo();
  std::vector<RigCameraViews> cameras = Observe(truth, 0.2, 4);
  // Camera 1's frames taken a moment later while the board moved 5 mm.
  SyntheticRig moved = truth;
  for (geometry::Rigid3& pose : moved.rig_from_board) pose.translation[0] += 0.005;
  cameras[1] = Observe(moved, 0.2, 4)[1];
  absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(rig.ok()) << rig.status();
  // A constant shift is a shifted camera; the warning needs views to disagree.
  bool warned = false;
  for (const Warning& warning : rig->warnings) warned |= warning.code == "extrinsics_disagree";
  EXPECT_FALSE(warned);

  for (size_t v = 0; v < moved.rig_from_board.size(); v += 2) {
    moved.rig_from_board[v].translation[0] -= 0.010;
  }
  cameras[1] = Observe(moved, 0.2, 4)[1];
  rig = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(rig.ok()) << rig.status();
  warned = false;
  for (const Warning& warning : rig->warnings) {
    if (warning.code != "extrinsics_disagree") continue;
    warned = true;
    EXPECT_NE(warning.message.find("cam1"), std::string::npos) << warning.message;
  }
  EXPECT_TRUE(warned);
}

TEST(CalibrateRig, WarnsOfABaselineFarFromTheNominalOne) {
  const std::vector<RigCameraViews> cameras = Observe(Stereo(), 0.2, 5);
  RigCalibrationOptions options;
  options.nominal_baseline_m = 0.121;
  absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(Checkerboard9x6(), cameras, options);
  ASSERT_TRUE(rig.ok()) << rig.status();
  EXPECT_TRUE(rig->warnings.empty());
  options.nominal_baseline_m = 0.15;
  rig = CalibrateRig(Checkerboard9x6(), cameras, options);
  ASSERT_TRUE(rig.ok()) << rig.status();
  ASSERT_EQ(rig->warnings.size(), 1u);
  EXPECT_EQ(rig->warnings[0].code, "baseline_off_nominal");
  EXPECT_NE(rig->warnings[0].message.find("150.0 mm"), std::string::npos)
      << rig->warnings[0].message;
}

TEST(CalibrateRig, WarnsOfCamerasThatShareTooFewViews) {
  std::vector<RigCameraViews> cameras = Observe(Stereo(), 0.2, 6);
  int kept = 0;
  for (ViewObservations& view : cameras[1].views) {
    if (!view.corners.empty() && ++kept > 2) view.corners.clear();
  }
  absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(Checkerboard9x6(), cameras, {});
  ASSERT_TRUE(rig.ok()) << rig.status();
  ASSERT_FALSE(rig->warnings.empty());
  EXPECT_EQ(rig->warnings[0].code, "few_shared_views");
}

TEST(CalibrateRig, HoldsTheDistortionTermsAskedForInEveryCamera) {
  RigCalibrationOptions options;
  options.solve.fixed_distortion = {4};  // radtan5's k3
  absl::StatusOr<RigCalibrationResult> rig =
      CalibrateRig(Checkerboard9x6(), Observe(Stereo(), 0.2, 8), options);
  ASSERT_TRUE(rig.ok()) << rig.status();
  for (const RigCameraResult& camera : rig->cameras) {
    EXPECT_EQ(camera.camera.params[8], 0.0) << camera.name;
    EXPECT_EQ(camera.param_std[8], 0.0) << camera.name;
    EXPECT_GT(camera.param_std[4], 0.0) << camera.name;  // k1 still solved, with its sigma
  }
}

TEST(CalibrateRig, RefusesInputsThatCannotMakeARig) {
  const std::vector<RigCameraViews> good = Observe(Stereo(), 0.2, 7);
  const geometry::TargetSpec target = Checkerboard9x6();
  auto expect_error = [&](std::vector<RigCameraViews> cameras, absl::StatusCode code,
                          const std::string& words) {
    absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(target, cameras, {});
    ASSERT_FALSE(rig.ok());
    EXPECT_EQ(rig.status().code(), code) << rig.status();
    EXPECT_NE(rig.status().message().find(words), std::string::npos) << rig.status();
  };
  expect_error({good[0]}, absl::StatusCode::kInvalidArgument, "at least 2 cameras");

  std::vector<RigCameraViews> cameras = good;
  cameras[1].views.pop_back();
  expect_error(cameras, absl::StatusCode::kInvalidArgument, "camera 'cam1' has 23 views");

  cameras = good;
  cameras[1].name = "cam0";
  expect_error(cameras, absl::StatusCode::kInvalidArgument, "'cam0' is given twice");

  cameras = good;
  for (ViewObservations& view : cameras[1].views) view.corners.clear();
  expect_error(cameras, absl::StatusCode::kFailedPrecondition,
               "camera 'cam1' found the target in none of its 24 views");

  // Each camera sees the board, never at the same instant as the other.
  cameras = good;
  for (size_t v = 0; v < cameras[0].views.size(); ++v) {
    (v % 2 == 0 ? cameras[0] : cameras[1]).views[v].corners.clear();
  }
  expect_error(cameras, absl::StatusCode::kFailedPrecondition,
               "camera cam1 shares no view with camera cam0");

  cameras = good;
  cameras[1].width = 0;
  expect_error(cameras, absl::StatusCode::kInvalidArgument, "camera 'cam1'");

  // Camera 1's views paired with the wrong instants (its folder sorted
  // another way): no rig fits them.
  cameras = good;
  std::rotate(cameras[1].views.begin(), cameras[1].views.begin() + 5, cameras[1].views.end());
  expect_error(cameras, absl::StatusCode::kFailedPrecondition, "the views do not fit one rig");

  RigCalibrationOptions bad_options;
  bad_options.nominal_baseline_m = -0.1;
  absl::StatusOr<RigCalibrationResult> refused = CalibrateRig(target, good, bad_options);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("nominal_baseline_m=-0.1"), std::string::npos)
      << refused.status();
}

}  // namespace
}  // namespace iris::calib
