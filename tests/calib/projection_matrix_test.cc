#include "iris/calib/projection_matrix.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <vector>

namespace iris::calib {
namespace {

struct KnownCamera {
  Eigen::Matrix3d k;
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
  Eigen::Matrix<double, 3, 4> P() const {
    Eigen::Matrix<double, 3, 4> rt;
    rt << rotation, translation;
    return k * rt;
  }
};

KnownCamera MakeCamera(double skew = 0) {
  KnownCamera camera;
  camera.k << 910, skew, 652.3, 0, 905, 471.8, 0, 0, 1;
  camera.rotation = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, -0.9, 0.3).normalized());
  camera.translation << 0.1, -0.2, 1.5;
  return camera;
}

// Points in a 0.6 m box in front of the camera (world frame).
std::vector<Eigen::Vector3d> BoxPoints(const KnownCamera& camera, int count) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> coordinate(-0.3, 0.3);
  std::vector<Eigen::Vector3d> points;
  while (int(points.size()) < count) {
    const Eigen::Vector3d p(coordinate(rng), coordinate(rng), coordinate(rng));
    if ((camera.rotation * p + camera.translation).z() > 0.5) points.push_back(p);
  }
  return points;
}

std::vector<Eigen::Vector2d> Project(const Eigen::Matrix<double, 3, 4>& p,
                                     const std::vector<Eigen::Vector3d>& points) {
  std::vector<Eigen::Vector2d> pixels;
  for (const Eigen::Vector3d& x : points) pixels.push_back((p * x.homogeneous()).hnormalized());
  return pixels;
}

Eigen::Matrix3d RotationOf(const geometry::Rigid3& rigid) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(rigid.rotation.data());
}

TEST(FitProjectionMatrix, RecoversTheMatrixUpToScaleWithoutNoise) {
  const KnownCamera camera = MakeCamera();
  const std::vector<Eigen::Vector3d> points = BoxPoints(camera, 20);
  absl::StatusOr<Eigen::Matrix<double, 3, 4>> p =
      FitProjectionMatrix(points, Project(camera.P(), points));
  ASSERT_TRUE(p.ok()) << p.status();
  // The documented scale: unit third row of the left block, positive det.
  EXPECT_NEAR((p->block<1, 3>(2, 0).norm()), 1, 1e-12);
  EXPECT_GT(p->leftCols<3>().determinant(), 0);
  // K [R|t] already has a unit rotation row there, so it matches as is.
  EXPECT_LT((*p - camera.P()).norm() / camera.P().norm(), 1e-10);
  // Row 2 of P X is the depth.
  for (const Eigen::Vector3d& x : points) {
    const double depth = (camera.rotation * x + camera.translation).z();
    EXPECT_NEAR((*p * x.homogeneous())(2), depth, 1e-9);
  }
}

TEST(FitProjectionMatrix, RecoversFromTheMinimumOfSixPoints) {
  const KnownCamera camera = MakeCamera();
  const std::vector<Eigen::Vector3d> points = BoxPoints(camera, 6);
  absl::StatusOr<Eigen::Matrix<double, 3, 4>> p =
      FitProjectionMatrix(points, Project(camera.P(), points));
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_LT((*p - camera.P()).norm() / camera.P().norm(), 1e-8);
}

TEST(FitProjectionMatrix, RejectsCoplanarPoints) {
  const KnownCamera camera = MakeCamera();
  std::vector<Eigen::Vector3d> points = BoxPoints(camera, 30);
  for (Eigen::Vector3d& x : points) x.z() = 0.1;  // a board
  absl::StatusOr<Eigen::Matrix<double, 3, 4>> p =
      FitProjectionMatrix(points, Project(camera.P(), points));
  EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(p.status().message().find("coplanar"), std::string::npos) << p.status();

  // A tilted plane too, not only z = const.
  for (Eigen::Vector3d& x : points) x.z() = 0.3 * x.x() - 0.2 * x.y() + 0.05;
  EXPECT_EQ(FitProjectionMatrix(points, Project(camera.P(), points)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(FitProjectionMatrix, RejectsFewerThanSixPointsAndMismatchedSpans) {
  const KnownCamera camera = MakeCamera();
  const std::vector<Eigen::Vector3d> points = BoxPoints(camera, 5);
  const std::vector<Eigen::Vector2d> pixels = Project(camera.P(), points);
  EXPECT_EQ(FitProjectionMatrix(points, pixels).status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::vector<Eigen::Vector3d> more = BoxPoints(camera, 8);
  EXPECT_EQ(FitProjectionMatrix(more, pixels).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(DecomposeProjectionMatrix, RecoversTheIntrinsicsAndPoseOfAKnownCamera) {
  const KnownCamera camera = MakeCamera();
  const std::vector<Eigen::Vector3d> points = BoxPoints(camera, 20);
  absl::StatusOr<Eigen::Matrix<double, 3, 4>> p =
      FitProjectionMatrix(points, Project(camera.P(), points));
  ASSERT_TRUE(p.ok()) << p.status();
  const CameraFromProjection decomposed = DecomposeProjectionMatrix(*p);
  EXPECT_LT((decomposed.K - camera.k).norm(), 1e-7);
  EXPECT_EQ(decomposed.K(2, 2), 1);
  EXPECT_EQ(decomposed.K(1, 0), 0);
  const Eigen::Matrix3d rotation = RotationOf(decomposed.cam_from_world);
  EXPECT_LT((rotation - camera.rotation).norm(), 1e-10);
  EXPECT_NEAR(rotation.determinant(), 1, 1e-12);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(decomposed.cam_from_world.translation[size_t(i)], camera.translation(i), 1e-10);
  }
}

TEST(DecomposeProjectionMatrix, IgnoresTheScaleAndSignOfP) {
  const KnownCamera camera = MakeCamera(/*skew=*/1.5);
  for (double scale : {1.0, -1.0, 0.003, -250.0}) {
    const CameraFromProjection decomposed = DecomposeProjectionMatrix(scale * camera.P());
    EXPECT_LT((decomposed.K - camera.k).norm(), 1e-9) << "scale " << scale;
    EXPECT_GT(decomposed.K(0, 0), 0);
    EXPECT_GT(decomposed.K(1, 1), 0);
    EXPECT_LT((RotationOf(decomposed.cam_from_world) - camera.rotation).norm(), 1e-12)
        << "scale " << scale;
    EXPECT_NEAR(decomposed.cam_from_world.translation[2], camera.translation.z(), 1e-12);
  }
}

}  // namespace
}  // namespace iris::calib
