#include "iris/calib/calibrate_views.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;
using ::testing::HasSubstr;

// `count` noisy views of the 9x6 board through `truth`, named view_<i>.
std::vector<ViewObservations> NoisyViews(const geometry::Camera& truth, int count) {
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), count, 31);
  std::mt19937 rng(131);
  return testing::ObserveViews(truth, Checkerboard9x6(), poses, 0.2, &rng);
}

CalibrationOptions OptionsFor(geometry::ModelId model) {
  CalibrationOptions options;
  options.model = model;
  return options;
}

TEST(CalibrateViews, RecordsEveryViewInInputOrderWithTheRejectedOnesReasons) {
  const geometry::Camera truth = testing::RadTan5Truth();
  const std::vector<ViewObservations> found = NoisyViews(truth, 8);
  std::vector<CalibrationView> views;
  views.push_back(CalibrationView::Rejected("blank.png", "no checkerboard found"));
  for (size_t i = 0; i < found.size(); ++i) {
    views.push_back(CalibrationView::Found(found[i]));
    if (i == 3) views.push_back(CalibrationView::Rejected("corrupt.png", "cannot be read"));
  }
  const geometry::ModelId model = geometry::ModelId::kRadTan5;
  absl::StatusOr<ViewsCalibration> calibration = CalibrateViews(
      Checkerboard9x6(), views, truth.width, truth.height, {&model, 1}, OptionsFor(model));
  ASSERT_TRUE(calibration.ok()) << calibration.status();

  const std::vector<ViewRecord>& records = calibration->record.views;
  ASSERT_EQ(records.size(), views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(records[i].name, views[i].observations.name) << i;
    EXPECT_EQ(records[i].rejected, !views[i].found) << records[i].name;
  }
  EXPECT_EQ(records[0].reason, "no checkerboard found");
  EXPECT_EQ(records[5].name, "corrupt.png");
  EXPECT_EQ(records[5].reason, "cannot be read");
  EXPECT_EQ(records[1].corners + records[1].outliers, 54);
  // The solution is Calibrate's on the views found, and so is the report.
  ASSERT_EQ(calibration->solved_views.size(), found.size());
  absl::StatusOr<CalibrationResult> direct =
      Calibrate(Checkerboard9x6(), found, truth.width, truth.height, OptionsFor(model));
  ASSERT_TRUE(direct.ok()) << direct.status();
  EXPECT_EQ(calibration->result.rms_px, direct->rms_px);
  EXPECT_EQ(calibration->result.camera.params, direct->camera.params);
  EXPECT_EQ(calibration->record.rms_px, direct->rms_px);
  EXPECT_EQ(calibration->quality.views_used, 8);
  EXPECT_EQ(calibration->record.warnings.size(), calibration->quality.warnings.size());
  EXPECT_FALSE(calibration->model_choice);
}

TEST(CalibrateViews, AViewTheSolverCannotUseIsRecordedInItsPlace) {
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<ViewObservations> found = NoisyViews(truth, 5);
  found[2].corners.resize(3);
  std::vector<CalibrationView> views;
  for (const ViewObservations& view : found) views.push_back(CalibrationView::Found(view));
  views.insert(views.begin() + 1, CalibrationView::Rejected("blurred.png", "too blurred"));
  const geometry::ModelId model = geometry::ModelId::kPinhole;
  absl::StatusOr<ViewsCalibration> calibration = CalibrateViews(
      Checkerboard9x6(), views, truth.width, truth.height, {&model, 1}, OptionsFor(model));
  ASSERT_TRUE(calibration.ok()) << calibration.status();
  const std::vector<ViewRecord>& records = calibration->record.views;
  ASSERT_EQ(records.size(), 6u);
  EXPECT_EQ(records[1].reason, "too blurred");
  EXPECT_EQ(records[3].name, "view_2");
  EXPECT_TRUE(records[3].rejected);
  EXPECT_THAT(records[3].reason, HasSubstr("fewer than 4 usable corners"));
  EXPECT_FALSE(records[4].rejected);
}

TEST(CalibrateViews, TooFewFoundViewsNameTheCountsAndTheReasons) {
  const geometry::Camera truth = testing::PinholeTruth();
  const std::vector<ViewObservations> found = NoisyViews(truth, 1);
  const std::vector<CalibrationView> views = {
      CalibrationView::Rejected("a.png", "no checkerboard found"),
      CalibrationView::Found(found[0]),
      CalibrationView::Rejected("b.png", "cannot be read"),
  };
  const geometry::ModelId model = geometry::ModelId::kPinhole;
  absl::StatusOr<ViewsCalibration> calibration = CalibrateViews(
      Checkerboard9x6(), views, truth.width, truth.height, {&model, 1}, OptionsFor(model));
  ASSERT_EQ(calibration.status().code(), absl::StatusCode::kFailedPrecondition)
      << calibration.status();
  const std::string message(calibration.status().message());
  EXPECT_THAT(message, HasSubstr("found in 1 of 3 image(s), at least 2 needed"));
  EXPECT_THAT(message, HasSubstr("a.png: no checkerboard found"));
  EXPECT_THAT(message, HasSubstr("b.png: cannot be read"));

  // A fixed principal point makes do with one view.
  CalibrationOptions fixed = OptionsFor(model);
  fixed.fix_principal_point = true;
  EXPECT_TRUE(
      CalibrateViews(Checkerboard9x6(), views, truth.width, truth.height, {&model, 1}, fixed).ok());
}

TEST(CalibrateViews, SeveralModelsGiveTheChoiceAndItsReason) {
  const geometry::Camera truth = testing::RadTan5Truth();
  std::vector<CalibrationView> views;
  for (const ViewObservations& view : NoisyViews(truth, 12)) {
    views.push_back(CalibrationView::Found(view));
  }
  const geometry::ModelId models[] = {geometry::ModelId::kPinhole, geometry::ModelId::kRadTan5};
  absl::StatusOr<ViewsCalibration> calibration =
      CalibrateViews(Checkerboard9x6(), views, truth.width, truth.height, models, {});
  ASSERT_TRUE(calibration.ok()) << calibration.status();
  ASSERT_TRUE(calibration->model_choice);
  ASSERT_EQ(calibration->model_choice->candidates.size(), 2u);
  EXPECT_EQ(calibration->model_choice->chosen, 1u);
  EXPECT_THAT(calibration->model_choice->reason, HasSubstr("radtan5 chosen"));
  EXPECT_EQ(calibration->result.camera.model, geometry::ModelId::kRadTan5);
  EXPECT_EQ(calibration->record.camera.model, geometry::ModelId::kRadTan5);
  EXPECT_EQ(calibration->result.rms_px, calibration->model_choice->result().rms_px);
}

TEST(CalibrateViews, NeedsAModel) {
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<CalibrationView> views;
  for (const ViewObservations& view : NoisyViews(truth, 3)) {
    views.push_back(CalibrationView::Found(view));
  }
  EXPECT_EQ(
      CalibrateViews(Checkerboard9x6(), views, truth.width, truth.height, {}, {}).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(CalibrateViews, PassesCalibratesErrorsOn) {
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<CalibrationView> views;
  for (const ViewObservations& view : NoisyViews(truth, 3)) {
    views.push_back(CalibrationView::Found(view));
  }
  views[1].observations.corners[0].corner_id = 1000;
  const geometry::ModelId model = geometry::ModelId::kPinhole;
  absl::StatusOr<ViewsCalibration> calibration = CalibrateViews(
      Checkerboard9x6(), views, truth.width, truth.height, {&model, 1}, OptionsFor(model));
  EXPECT_EQ(calibration.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(calibration.status().message()), HasSubstr("corner id 1000"));
}

}  // namespace
}  // namespace iris::calib
