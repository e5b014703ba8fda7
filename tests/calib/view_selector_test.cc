#include "iris/calib/view_selector.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;
using ::testing::HasSubstr;

// The 9x6 board 0.8 m away, tilted 17 degrees about x, through the 1280 x
// 960 pinhole lens, its centre `centre_x_m` right of the optical axis.
std::vector<CornerObservation> BoardCorners(double centre_x_m = 0, double tilt_rad = 0.3) {
  const geometry::Rigid3 cam_from_board =
      geometry::Rigid3::FromAngleAxis({tilt_rad, 0, 0}, {centre_x_m - 0.12, -0.075, 0.8});
  std::mt19937 rng(1);
  return testing::ObserveViews(testing::PinholeTruth(), Checkerboard9x6(), {&cam_from_board, 1}, 0,
                               &rng)
      .front()
      .corners;
}

std::vector<CornerObservation> Shifted(std::vector<CornerObservation> corners, double dx_px) {
  for (CornerObservation& corner : corners) corner.pixel.x() += dx_px;
  return corners;
}

ViewSelector MakeSelector(const SelectionCriteria& criteria = {}) {
  absl::StatusOr<ViewSelector> selector =
      ViewSelector::Create(Checkerboard9x6(), 1280, 960, criteria);
  EXPECT_TRUE(selector.ok()) << selector.status();
  return *std::move(selector);
}

TEST(ViewSelector, TheFirstFrameOfAPoseIsMovingAndTheNextStillOneIsGood) {
  ViewSelector selector = MakeSelector();
  const std::vector<CornerObservation> corners = BoardCorners();
  const ViewVerdict first = selector.JudgeFrame(corners, 0.8);
  EXPECT_EQ(first.check, ViewCheck::kMoving);
  EXPECT_THAT(first.message, HasSubstr("not seen in the last frame"));
  const ViewVerdict second = selector.JudgeFrame(corners, 0.8);
  EXPECT_EQ(second.check, ViewCheck::kGood) << second.message;
  EXPECT_EQ(second.message, "");
}

TEST(ViewSelector, CornersThatMovedSayHowFar) {
  ViewSelector selector = MakeSelector();
  selector.JudgeFrame(BoardCorners(), 0.8);
  const ViewVerdict moved = selector.JudgeFrame(Shifted(BoardCorners(), 2), 0.8);
  EXPECT_EQ(moved.check, ViewCheck::kMoving);
  EXPECT_THAT(moved.message, HasSubstr("corners moved 2.00 px since the last frame"));
}

TEST(ViewSelector, LosingSightOfTheBoardMakesTheNextFrameMoving) {
  ViewSelector selector = MakeSelector();
  selector.JudgeFrame(BoardCorners(), 0.8);
  selector.LoseSight();
  EXPECT_EQ(selector.JudgeFrame(BoardCorners(), 0.8).check, ViewCheck::kMoving);
}

TEST(ViewSelector, BlurredStillFramesAreRejectedWithTheBlur) {
  ViewSelector selector = MakeSelector();
  selector.JudgeFrame(BoardCorners(), 2.5);
  const ViewVerdict blurred = selector.JudgeFrame(BoardCorners(), 2.5);
  EXPECT_EQ(blurred.check, ViewCheck::kBlurred);
  EXPECT_THAT(blurred.message, HasSubstr("edges blurred by 2.50 px (at most 1.50)"));
  EXPECT_EQ(selector.JudgeSharpness(2.5).check, ViewCheck::kBlurred);
  EXPECT_EQ(selector.JudgeSharpness(1.5).check, ViewCheck::kGood);

  SelectionCriteria any_blur;
  any_blur.max_edge_blur_px = 0;
  EXPECT_EQ(MakeSelector(any_blur).JudgeSharpness(10).check, ViewCheck::kGood);
}

TEST(ViewSelector, AViewLikeATakenOneIsARepeatNamingIt) {
  ViewSelector selector = MakeSelector();
  const std::vector<CornerObservation> corners = BoardCorners();
  const TakenView& taken = selector.Take("img_02.png", corners);
  EXPECT_EQ(taken.name, "img_02.png");
  EXPECT_GT(taken.new_cells, 0);

  const std::optional<ViewRepeat> repeat = selector.FindRepeat(corners);
  ASSERT_TRUE(repeat);
  EXPECT_EQ(repeat->taken, 0u);
  EXPECT_EQ(repeat->moved, 0);
  EXPECT_NEAR(repeat->turned_deg, 0, 1e-6);
  EXPECT_EQ(repeat->scale_change, 0);

  selector.JudgeFrame(corners, 0.8);
  const ViewVerdict verdict = selector.JudgeFrame(corners, 0.8);
  EXPECT_EQ(verdict.check, ViewCheck::kRepeat);
  EXPECT_THAT(verdict.message, HasSubstr("too like img_02.png"));
  ASSERT_TRUE(verdict.repeat);
  EXPECT_EQ(verdict.repeat->taken, 0u);
}

TEST(ViewSelector, AViewMovedTiltedOrScaledEnoughIsNew) {
  ViewSelector selector = MakeSelector();
  selector.Take("first", BoardCorners());
  EXPECT_FALSE(selector.FindRepeat(Shifted(BoardCorners(), 400)));  // 31% of the image
  EXPECT_FALSE(selector.FindRepeat(BoardCorners(0, -0.3)));         // tilted the other way
  // Nearer: the same board, larger.
  const geometry::Rigid3 near = geometry::Rigid3::FromAngleAxis({0.3, 0, 0}, {-0.12, -0.075, 0.5});
  std::mt19937 rng(1);
  EXPECT_FALSE(selector.FindRepeat(
      testing::ObserveViews(testing::PinholeTruth(), Checkerboard9x6(), {&near, 1}, 0, &rng)
          .front()
          .corners));
}

TEST(ViewSelector, FillingEmptyCoverageCellsMakesAViewNewInTheSamePose) {
  // Two cells: the image's left and right halves. The board sits in the
  // left one; moved 100 px right (8% of the image) it reaches the right one.
  SelectionCriteria halves;
  halves.grid_cols = 2;
  halves.grid_rows = 1;
  const std::vector<CornerObservation> left = BoardCorners(-0.19);
  const std::vector<CornerObservation> across = Shifted(left, 100);
  for (const CornerObservation& corner : left) ASSERT_LT(corner.pixel.x(), 639);
  ASSERT_GT(across.back().pixel.x(), 641);

  halves.min_new_cells = 1;
  ViewSelector one_cell_enough = MakeSelector(halves);
  one_cell_enough.Take("left", left);
  EXPECT_FALSE(one_cell_enough.FindRepeat(across));

  halves.min_new_cells = 2;
  ViewSelector two_cells_needed = MakeSelector(halves);
  two_cells_needed.Take("left", left);
  EXPECT_TRUE(two_cells_needed.FindRepeat(across));
}

TEST(ViewSelector, CoverageCountsTheTakenViewsCorners) {
  ViewSelector selector = MakeSelector();
  EXPECT_EQ(selector.Coverage().covered_fraction, 0);
  selector.Take("a", BoardCorners());
  selector.Take("b", Shifted(BoardCorners(), 400));
  const CoverageGrid coverage = selector.Coverage();
  EXPECT_EQ(coverage.cols, 8);
  EXPECT_EQ(coverage.rows, 6);
  EXPECT_EQ(std::accumulate(coverage.counts.begin(), coverage.counts.end(), 0), 2 * 54);
  EXPECT_GT(coverage.covered_fraction, 0);
  EXPECT_LT(coverage.covered_fraction, 1);
  ASSERT_EQ(selector.taken().size(), 2u);
}

TEST(ViewSelector, ShapesComeFromTheGuessedCamera) {
  const double tilt_deg = 0.3 * 180 / M_PI;
  // The default guess (f = image width) is rough; the true lens is exact.
  const ViewShape rough = MakeSelector().ShapeOf(BoardCorners());
  EXPECT_NEAR(rough.tilt_deg, tilt_deg, 2);
  absl::StatusOr<ViewSelector> exact =
      ViewSelector::Create(Checkerboard9x6(), 1280, 960, {}, testing::PinholeTruth());
  ASSERT_TRUE(exact.ok()) << exact.status();
  const ViewShape shape = exact->ShapeOf(BoardCorners());
  EXPECT_NEAR(shape.tilt_deg, tilt_deg, 0.01);
  EXPECT_NEAR(shape.normal.x(), 0, 1e-3);
  EXPECT_GT(shape.size_px, 0);
}

TEST(ViewSelector, RefusesANonPositiveSizeOrCriteriaOutOfRange) {
  EXPECT_EQ(ViewSelector::Create(Checkerboard9x6(), 0, 960).status().code(),
            absl::StatusCode::kInvalidArgument);
  SelectionCriteria no_grid;
  no_grid.grid_cols = 0;
  EXPECT_EQ(ViewSelector::Create(Checkerboard9x6(), 1280, 960, no_grid).status().code(),
            absl::StatusCode::kInvalidArgument);
  SelectionCriteria no_stillness;
  no_stillness.max_still_motion_px = 0;
  EXPECT_EQ(CheckSelectionCriteria(no_stillness).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(CheckSelectionCriteria({}).ok());
}

}  // namespace
}  // namespace iris::calib
