#include "iris/calib/quality.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;
using ::testing::HasSubstr;

// Views of the 9x6 board through `camera`, and a result that claims exactly
// that camera and those poses with `residual_px` on every corner: what a
// perfect solve would give, without running one.
struct Synthetic {
  std::vector<ViewObservations> views;
  CalibrationResult result;
};

Synthetic MakeSynthetic(const geometry::Camera& camera, const std::vector<geometry::Rigid3>& poses,
                        double residual_px = 0.2) {
  std::mt19937 rng(7);
  Synthetic data;
  data.views = testing::ObserveViews(camera, Checkerboard9x6(), poses, 0, &rng);
  CalibrationResult& result = data.result;
  result.camera = camera;
  result.param_std.assign(size_t(geometry::NumParams(camera.model)), 0.1);
  result.rms_px = residual_px;
  for (size_t v = 0; v < poses.size(); ++v) {
    ViewResult& view = result.views.emplace_back();
    view.name = data.views[v].name;
    view.cam_from_board = poses[v];
    view.rms_px = residual_px;
    view.corners_used = int(data.views[v].corners.size());
    view.outliers = 0;
    for (const CornerObservation& corner : data.views[v].corners) {
      view.residuals.push_back(
          {corner.corner_id, corner.pixel, Eigen::Vector2d(residual_px, 0), false});
    }
    result.corners_used += view.corners_used;
  }
  return data;
}

std::vector<geometry::Rigid3> GoodPoses(const geometry::Camera& camera, int count = 15) {
  return testing::TiltedPoses(camera, Checkerboard9x6(), count, 11);
}

std::vector<std::string> Codes(const QualityReport& report) {
  std::vector<std::string> codes;
  for (const Warning& warning : report.warnings) codes.push_back(warning.code);
  return codes;
}

std::string Describe(const QualityReport& report) {
  std::string text;
  for (const Warning& warning : report.warnings) {
    text += warning.code + ": " + warning.message + "\n";
  }
  return text;
}

QualityReport Assess(const Synthetic& data) {
  absl::StatusOr<QualityReport> report =
      AssessCalibration(Checkerboard9x6(), data.views, data.result);
  EXPECT_TRUE(report.ok()) << report.status();
  return report.ok() ? *report : QualityReport{};
}

geometry::Camera WithDistortion(geometry::ModelId model, std::vector<double> distortion) {
  return *geometry::Camera::Create(model, 1280, 960, 900, 905, 652.3, 471.8, distortion);
}

TEST(Quality, GoodSyntheticCalibrationRaisesNoWarnings) {
  const geometry::Camera camera = testing::RadTan5Truth();
  const QualityReport report = Assess(MakeSynthetic(camera, GoodPoses(camera)));
  EXPECT_TRUE(report.warnings.empty()) << Describe(report);
  EXPECT_EQ(report.views_used, 15);
  EXPECT_TRUE(report.distortion.monotonic);
  EXPECT_GT(report.poses.tilt_spread_deg, 40);
  EXPECT_GT(report.coverage.covered_fraction, 0.5);
}

TEST(Quality, WarnsAboutAPrincipalPointFarFromTheCentre) {
  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  data.result.camera.params[2] = 0.75 * camera.width;  // cx
  const QualityReport report = Assess(data);
  EXPECT_THAT(Codes(report), ::testing::Contains("principal_point_off_centre")) << Describe(report);
}

TEST(Quality, WarnsAboutNonSquarePixels) {
  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  data.result.camera.params[1] = 1.1 * data.result.camera.params[0];  // fy
  const QualityReport report = Assess(data);
  EXPECT_THAT(Codes(report), ::testing::ElementsAre("aspect_ratio")) << Describe(report);
}

TEST(Quality, WarnsAboutImplausibleFieldsOfView) {
  const geometry::Camera camera = testing::PinholeTruth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  for (const double f : {20000.0, 50.0}) {  // hfov 3.7 and 171 degrees
    data.result.camera.params[0] = data.result.camera.params[1] = f;
    const QualityReport report = Assess(data);
    EXPECT_THAT(Codes(report), ::testing::Contains("implausible_fov")) << f << Describe(report);
  }
  data.result.camera.params[0] = data.result.camera.params[1] = 300;  // 130 degrees: plausible
  EXPECT_THAT(Codes(Assess(data)), ::testing::Not(::testing::Contains("implausible_fov")));
}

TEST(Quality, WarnsAboutTooFewViews) {
  const geometry::Camera camera = testing::RadTan5Truth();
  const QualityReport report = Assess(MakeSynthetic(camera, GoodPoses(camera, 5)));
  EXPECT_THAT(Codes(report), ::testing::Contains("few_views")) << Describe(report);
  EXPECT_THAT(report.warnings.front().message, HasSubstr("5 view(s)"));
}

TEST(Quality, WarnsWhenCornersAreSeenOnlyInTheCentre) {
  const geometry::Camera camera = testing::RadTan5Truth();
  // Poses drawn for a lens three times longer: the boards sit three times
  // farther away, in the middle of the real camera's image.
  geometry::Camera narrow = camera;
  narrow.params[0] *= 3;
  narrow.params[1] *= 3;
  const QualityReport report =
      Assess(MakeSynthetic(camera, testing::TiltedPoses(narrow, Checkerboard9x6(), 15, 12)));
  EXPECT_THAT(Codes(report), ::testing::Contains("poor_coverage")) << Describe(report);
  EXPECT_THAT(Codes(report), ::testing::Contains("corners_extrapolated")) << Describe(report);
  EXPECT_LT(report.coverage.covered_fraction, 0.5);
  EXPECT_LT(report.region.area_fraction, 0.2);
}

TEST(Quality, WarnsWhenEveryBoardIsParallel) {
  const geometry::Camera camera = testing::RadTan5Truth();
  testing::PoseRange untilted;
  untilted.min_tilt_deg = untilted.max_tilt_deg = 0;  // rolled only
  const QualityReport report = Assess(
      MakeSynthetic(camera, testing::TiltedPoses(camera, Checkerboard9x6(), 15, 13, untilted)));
  EXPECT_THAT(Codes(report), ::testing::Contains("little_tilt_variety")) << Describe(report);
  EXPECT_NEAR(report.poses.tilt_spread_deg, 0, 1e-6);
  EXPECT_EQ(report.poses.tilt_deg.counts[0], 15);
}

TEST(Quality, FlagsTheOneViewWithLargeResiduals) {
  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  data.result.views[4].rms_px = 1.5;  // 7.5x the others
  const QualityReport report = Assess(data);
  ASSERT_THAT(Codes(report), ::testing::ElementsAre("view_rms_high")) << Describe(report);
  EXPECT_THAT(report.warnings[0].message, HasSubstr("'view_4'"));
  data.result.views[4].rms_px = 0.5;  // 2.5x: within the spread of real data
  EXPECT_TRUE(Assess(data).warnings.empty()) << Describe(Assess(data));
}

TEST(Quality, FlagsNonMonotonicDistortion) {
  // radtan5 with k1 = -0.5 turns back at r = 0.82 (490 px), well inside the image.
  const geometry::Camera wild5 = WithDistortion(geometry::ModelId::kRadTan5, {-0.5, 0, 0, 0, 0});
  const MonotonicityCheck check5 = CheckRadialMonotonicity(wild5);
  EXPECT_FALSE(check5.monotonic);
  EXPECT_NEAR(check5.fold_radius_px, 490, 15);
  const geometry::Camera wild8 =
      WithDistortion(geometry::ModelId::kRadTan8, {0.5, -2, 0, 0, 0.5, 0.3, 0, 0});
  const MonotonicityCheck check8 = CheckRadialMonotonicity(wild8);
  EXPECT_FALSE(check8.monotonic);
  EXPECT_NEAR(check8.fold_radius_px, 464, 15);

  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  data.result.camera = wild5;
  const QualityReport report = Assess(data);
  EXPECT_THAT(Codes(report), ::testing::Contains("distortion_not_monotonic")) << Describe(report);
}

TEST(Quality, AcceptsMildDistortion) {
  for (const geometry::Camera& camera :
       {testing::PinholeTruth(), testing::RadTan5Truth(), testing::KannalaBrandt4Truth(),
        WithDistortion(geometry::ModelId::kRadTan5, {-0.1, 0.01, 0.001, -0.001, 0}),
        WithDistortion(geometry::ModelId::kRadTan8, {-0.28, 0.09, 0, 0, 0, 0.05, 0, 0})}) {
    const MonotonicityCheck check = CheckRadialMonotonicity(camera);
    EXPECT_TRUE(check.monotonic) << geometry::ModelName(camera.model) << " folds at "
                                 << check.fold_radius_px << " px";
  }
}

TEST(Quality, CoverageCountsTheUsedCornersOnly) {
  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  // One outlier, and one view the solver could not use.
  data.result.views[0].residuals[0].outlier = true;
  data.result.views[0].corners_used -= 1;
  data.result.views[1].corners_used = 0;
  data.result.views[1].residuals.clear();
  const QualityReport report = Assess(data);
  int total = 0;
  for (int count : report.coverage.counts) total += count;
  EXPECT_EQ(total, 15 * 54 - 1 - 54);
  EXPECT_EQ(report.views_used, 14);
  ASSERT_EQ(report.coverage.counts.size(), 48u);

  // A corner's cell from its pixel: the image spans [-0.5, w - 0.5].
  const Eigen::Vector2d pixel = data.views[2].corners[0].pixel;
  const int col = int((pixel.x() + 0.5) / (1280 / 8.0));
  const int row = int((pixel.y() + 0.5) / (960 / 6.0));
  EXPECT_GT(report.coverage.Count(row, col), 0);
}

TEST(Quality, RejectsObservationsOfAnotherResult) {
  const geometry::Camera camera = testing::RadTan5Truth();
  Synthetic data = MakeSynthetic(camera, GoodPoses(camera));
  data.views.pop_back();
  absl::StatusOr<QualityReport> report =
      AssessCalibration(Checkerboard9x6(), data.views, data.result);
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()), HasSubstr("15 views but 14"));
}

TEST(SupportedRegion, IsTheConvexHullOfTheCorners) {
  const geometry::Camera camera = testing::PinholeTruth();  // principal point (652.3, 471.8)
  const std::vector<Eigen::Vector2d> corners = {{100, 100}, {300, 100}, {300, 200},
                                                {100, 200}, {200, 150}, {200, 100}};
  const SupportedRegion region = SupportedRegionOf(corners, camera);
  EXPECT_EQ(region.hull.size(), 4u);
  EXPECT_NEAR(region.area_fraction, 200.0 * 100 / (1280 * 960), 1e-12);
  EXPECT_TRUE(region.Contains({200, 150}));
  EXPECT_TRUE(region.Contains({100, 150}));  // on an edge
  EXPECT_FALSE(region.Contains({50, 50}));
  EXPECT_FALSE(region.Contains({301, 150}));
  EXPECT_NEAR(region.max_radius_px,
              (Eigen::Vector2d(100, 100) - Eigen::Vector2d(652.3, 471.8)).norm(), 1e-9);
  EXPECT_NEAR(region.corner_radius_px,
              (Eigen::Vector2d(-0.5, 959.5) - Eigen::Vector2d(652.3, 471.8)).norm(), 1e-9);
}

TEST(CompareModels, IdenticalCamerasAgreeEverywhere) {
  const geometry::Camera camera = testing::RadTan5Truth();
  const SupportedRegion region = SupportedRegionOf(
      std::vector<Eigen::Vector2d>{{300, 200}, {900, 200}, {900, 700}, {300, 700}}, camera);
  absl::StatusOr<ModelDifference> difference = CompareModels(camera, camera, region);
  ASSERT_TRUE(difference.ok()) << difference.status();
  EXPECT_LT(difference->inside_max_px, 1e-6);
  EXPECT_LT(difference->outside_max_px, 1e-6);
  EXPECT_LT(difference->image_corners_max_px, 1e-6);
  EXPECT_GT(difference->samples_inside, 0);
  EXPECT_GT(difference->samples_outside, 0);
  EXPECT_EQ(difference->not_invertible, 0);
}

TEST(CompareModels, SeparatesTheSupportedRegionFromTheRest) {
  // A k3 term barely moves the centre and bends the corners.
  const geometry::Camera a = WithDistortion(geometry::ModelId::kRadTan5, {-0.28, 0.09, 0, 0, 0});
  const geometry::Camera b = WithDistortion(geometry::ModelId::kRadTan5, {-0.28, 0.09, 0, 0, 0.05});
  const SupportedRegion region = SupportedRegionOf(
      std::vector<Eigen::Vector2d>{{450, 300}, {850, 300}, {850, 650}, {450, 650}}, a);
  absl::StatusOr<ModelDifference> difference = CompareModels(a, b, region);
  ASSERT_TRUE(difference.ok()) << difference.status();
  EXPECT_LT(difference->inside_max_px, 0.1);
  EXPECT_GT(difference->outside_max_px, 5);
  EXPECT_GT(difference->image_corners_max_px, 5);

  geometry::Camera smaller = b;
  smaller.width = 640;
  EXPECT_EQ(CompareModels(a, smaller, region).status().code(), absl::StatusCode::kInvalidArgument);
}

std::vector<ViewObservations> NoisyViews(const geometry::Camera& truth, int count) {
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), count, 21);
  std::mt19937 rng(22);
  return testing::ObserveViews(truth, Checkerboard9x6(), poses, 0.2, &rng);
}

TEST(ChooseModel, TakesTheRicherModelWhenItFitsMuchBetter) {
  const geometry::Camera truth = testing::RadTan5Truth();
  const auto views = NoisyViews(truth, 12);
  const geometry::ModelId models[] = {geometry::ModelId::kPinhole, geometry::ModelId::kRadTan5};
  absl::StatusOr<ModelChoice> choice =
      ChooseModel(Checkerboard9x6(), views, truth.width, truth.height, models, {});
  ASSERT_TRUE(choice.ok()) << choice.status();
  ASSERT_EQ(choice->candidates.size(), 2u);
  EXPECT_EQ(choice->chosen, 1u) << choice->reason;
  EXPECT_THAT(choice->reason, HasSubstr("radtan5 chosen"));
  EXPECT_NEAR(choice->result().camera.params[0], truth.params[0], 2);
}

TEST(ChooseModel, KeepsTheSimplerModelWhenTheRicherBuysLittle) {
  const geometry::Camera truth = testing::RadTan5Truth();
  const auto views = NoisyViews(truth, 12);
  const geometry::ModelId models[] = {geometry::ModelId::kRadTan5, geometry::ModelId::kRadTan8};
  absl::StatusOr<ModelChoice> choice =
      ChooseModel(Checkerboard9x6(), views, truth.width, truth.height, models, {});
  ASSERT_TRUE(choice.ok()) << choice.status();
  EXPECT_EQ(choice->chosen, 0u) << choice->reason;
  EXPECT_EQ(choice->result().camera.model, geometry::ModelId::kRadTan5);
  EXPECT_THAT(choice->reason, HasSubstr("radtan8 cuts the RMS by only"));
  EXPECT_TRUE(choice->candidates[1].status.ok());
}

TEST(ChooseModel, KeepsTheSimplerModelWhenTheRicherExtrapolates) {
  // Boards only in the middle of the image: radtan8's extra terms are free
  // to bend the corners. Any RMS gain is accepted, so only the
  // extrapolation test can keep radtan5.
  const geometry::Camera truth = testing::RadTan5Truth();
  geometry::Camera narrow = truth;
  narrow.params[0] *= 2;
  narrow.params[1] *= 2;
  const auto poses = testing::TiltedPoses(narrow, Checkerboard9x6(), 12, 23);
  std::mt19937 rng(24);
  const auto views = testing::ObserveViews(truth, Checkerboard9x6(), poses, 0.2, &rng);
  const geometry::ModelId models[] = {geometry::ModelId::kRadTan5, geometry::ModelId::kRadTan8};
  ModelChoiceOptions choice_options;
  choice_options.min_rms_gain = -1;
  choice_options.max_extrapolation_px = 1;
  absl::StatusOr<ModelChoice> choice =
      ChooseModel(Checkerboard9x6(), views, truth.width, truth.height, models, {}, choice_options);
  ASSERT_TRUE(choice.ok()) << choice.status();
  EXPECT_EQ(choice->chosen, 0u) << choice->reason;
  EXPECT_THAT(choice->reason, HasSubstr("extrapolates")) << choice->reason;
}

TEST(ChooseModel, NeedsAModel) {
  const auto views = NoisyViews(testing::RadTan5Truth(), 3);
  EXPECT_EQ(ChooseModel(Checkerboard9x6(), views, 1280, 960, {}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace iris::calib
