#include "iris/calib/zhang.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <numbers>
#include <vector>

#include "iris/calib/homography.h"
#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;

Eigen::Matrix3d KOf(const geometry::Camera& camera) {
  Eigen::Matrix3d k;
  k << camera.params[0], 0, camera.params[2], 0, camera.params[1], camera.params[3], 0, 0, 1;
  return k;
}

geometry::Camera Pinhole(double fx, double fy, double cx, double cy) {
  return *geometry::Camera::Create(geometry::ModelId::kPinhole, 1280, 960, fx, fy, cx, cy, {});
}

// Homographies fitted to the noise-free corners of each pose.
std::vector<Eigen::Matrix3d> Homographies(const geometry::Camera& camera,
                                          const std::vector<geometry::Rigid3>& poses) {
  const geometry::TargetSpec target = Checkerboard9x6();
  std::vector<Eigen::Matrix3d> homographies;
  for (const ViewObservations& view : testing::ObserveViews(camera, target, poses, 0, nullptr)) {
    std::vector<Eigen::Vector2d> in_board, pixels;
    for (const CornerObservation& corner : view.corners) {
      const std::array<double, 3> p = target.CornerInBoard(corner.corner_id);
      in_board.emplace_back(p[0], p[1]);
      pixels.push_back(corner.pixel);
    }
    const std::optional<Eigen::Matrix3d> h = FitHomography(in_board, pixels);
    EXPECT_TRUE(h.has_value());
    if (h) homographies.push_back(*h);
  }
  return homographies;
}

void ExpectRelativelyNear(const Eigen::Matrix3d& actual, const Eigen::Matrix3d& expected,
                          double tolerance) {
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 3; ++c) {
      if (expected(r, c) == 0) {
        EXPECT_NEAR(actual(r, c), 0, tolerance * expected(0, 0)) << "K(" << r << "," << c << ")";
      } else {
        EXPECT_NEAR(actual(r, c) / expected(r, c), 1, tolerance) << "K(" << r << "," << c << ")";
      }
    }
  }
}

TEST(Zhang, RecoversIntrinsicsFromThreeSyntheticViews) {
  const geometry::Camera truth = testing::PinholeTruth();
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 3, /*seed=*/11);
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(Homographies(truth, poses), truth.width, truth.height);
  ASSERT_TRUE(k.ok()) << k.status();
  ExpectRelativelyNear(*k, KOf(truth), 1e-6);
}

TEST(Zhang, RecoversIntrinsicsFromManyViews) {
  const geometry::Camera truth = testing::PinholeTruth();
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 20, /*seed=*/12);
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(Homographies(truth, poses), truth.width, truth.height);
  ASSERT_TRUE(k.ok()) << k.status();
  ExpectRelativelyNear(*k, KOf(truth), 1e-6);
}

TEST(Zhang, TwoViewsFixThePrincipalPointAtTheImageCentre) {
  // The documented fallback: cx, cy at ((w-1)/2, (h-1)/2), fx and fy solved.
  const geometry::Camera truth = Pinhole(880, 910, 639.5, 479.5);
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 2, /*seed=*/13);
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(Homographies(truth, poses), truth.width, truth.height);
  ASSERT_TRUE(k.ok()) << k.status();
  EXPECT_DOUBLE_EQ((*k)(0, 2), 639.5);
  EXPECT_DOUBLE_EQ((*k)(1, 2), 479.5);
  EXPECT_EQ((*k)(0, 1), 0);
  EXPECT_NEAR((*k)(0, 0) / 880, 1, 1e-6);
  EXPECT_NEAR((*k)(1, 1) / 910, 1, 1e-6);
}

TEST(Zhang, TwoViewsWithAnOffCentrePrincipalPointGiveAnApproximateFocalLength) {
  // The centre assumption is wrong by (12.8, -7.7) px here; the focal lengths
  // stay within a few percent, good enough to start the refinement from.
  const geometry::Camera truth = testing::PinholeTruth();
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 2, /*seed=*/13);
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(Homographies(truth, poses), truth.width, truth.height);
  ASSERT_TRUE(k.ok()) << k.status();
  EXPECT_NEAR((*k)(0, 0) / truth.params[0], 1, 0.05);
  EXPECT_NEAR((*k)(1, 1) / truth.params[1], 1, 0.05);
}

TEST(Zhang, OneViewSolvesASingleFocalLength) {
  const geometry::Camera truth = Pinhole(900, 900, 639.5, 479.5);
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 1, /*seed=*/14);
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(Homographies(truth, poses), truth.width, truth.height);
  ASSERT_TRUE(k.ok()) << k.status();
  EXPECT_EQ((*k)(0, 0), (*k)(1, 1));
  EXPECT_NEAR((*k)(0, 0) / 900, 1, 1e-6);
  EXPECT_DOUBLE_EQ((*k)(0, 2), 639.5);
  EXPECT_DOUBLE_EQ((*k)(1, 2), 479.5);
}

// Boards in front of the camera, all with the same orientation.
std::vector<geometry::Rigid3> ParallelPoses(const std::array<double, 3>& angle_axis) {
  std::vector<geometry::Rigid3> poses;
  for (const std::array<double, 3>& t :
       {std::array<double, 3>{-0.15, -0.1, 0.45}, std::array<double, 3>{-0.05, -0.05, 0.6},
        std::array<double, 3>{-0.1, 0.0, 0.5}}) {
    poses.push_back(geometry::Rigid3::FromAngleAxis(angle_axis, t));
  }
  return poses;
}

TEST(Zhang, FrontoParallelViewsAreFailedPrecondition) {
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<Eigen::Matrix3d> homographies;
  // Rolled about the optical axis by different angles: still fronto-parallel.
  for (double roll : {0.0, 0.3, -0.5}) {
    for (const geometry::Rigid3& pose : ParallelPoses({0, 0, roll})) {
      homographies.push_back(Homographies(truth, {pose})[0]);
    }
  }
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(homographies, truth.width, truth.height);
  EXPECT_EQ(k.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(k.status().message().find("lack tilt"), std::string::npos) << k.status();
}

TEST(Zhang, ParallelTiltedViewsAreFailedPrecondition) {
  // Parallel boards share their circular points: no more constraints than one.
  const geometry::Camera truth = testing::PinholeTruth();
  absl::StatusOr<Eigen::Matrix3d> k = IntrinsicsFromHomographies(
      Homographies(truth, ParallelPoses({0.4, 0.3, 0})), truth.width, truth.height);
  EXPECT_EQ(k.status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(Zhang, OneFrontoParallelViewIsFailedPrecondition) {
  const geometry::Camera truth = Pinhole(900, 900, 639.5, 479.5);
  absl::StatusOr<Eigen::Matrix3d> k = IntrinsicsFromHomographies(
      Homographies(truth, {ParallelPoses({0, 0, 0.2})[0]}), truth.width, truth.height);
  EXPECT_EQ(k.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(k.status().message().find("lack tilt"), std::string::npos) << k.status();
}

TEST(Zhang, NoViewsOrABadImageSizeAreInvalidArgument) {
  EXPECT_EQ(IntrinsicsFromHomographies({}, 1280, 960).status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::vector<Eigen::Matrix3d> one = {Eigen::Matrix3d::Identity()};
  EXPECT_EQ(IntrinsicsFromHomographies(one, 0, 960).status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::vector<Eigen::Matrix3d> singular = {Eigen::Matrix3d::Zero()};
  EXPECT_EQ(IntrinsicsFromHomographies(singular, 1280, 960).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Zhang, CamFromBoardFromHomographyRecoversThePose) {
  const geometry::Camera truth = testing::PinholeTruth();
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), 3, /*seed=*/15);
  const std::vector<Eigen::Matrix3d> homographies = Homographies(truth, poses);
  for (size_t i = 0; i < poses.size(); ++i) {
    // Any scale and sign of H gives the same pose.
    const geometry::Rigid3 cam_from_board =
        CamFromBoardFromHomography(KOf(truth), -2.5 * homographies[i]);
    for (int j = 0; j < 9; ++j) {
      EXPECT_NEAR(cam_from_board.rotation[size_t(j)], poses[i].rotation[size_t(j)], 1e-9);
    }
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(cam_from_board.translation[size_t(j)], poses[i].translation[size_t(j)], 1e-9);
    }
    EXPECT_GT(cam_from_board.translation[2], 0);
  }
}

}  // namespace
}  // namespace iris::calib
