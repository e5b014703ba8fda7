#include "iris/geometry/target.h"

#include <gtest/gtest.h>

#include <fstream>

namespace iris::geometry {
namespace {

TEST(TargetYaml, ParsesKalibrCheckerboard) {
  auto spec = ParseTargetYaml(
      "target_type: 'checkerboard'\ntargetCols: 9\ntargetRows: 6\n"
      "rowSpacingMeters: 0.025\ncolSpacingMeters: 0.03\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_TRUE(spec->IsCheckerboard());
  EXPECT_EQ(spec->NumCorners(), 54);
  // Corner (row 1, col 2) is id 11 at x = 2 columns, y = 1 row.
  const auto corner = spec->CornerInBoard(11);
  EXPECT_DOUBLE_EQ(corner[0], 0.06);
  EXPECT_DOUBLE_EQ(corner[1], 0.025);
  EXPECT_DOUBLE_EQ(corner[2], 0.0);
}

TEST(TargetYaml, ParsesKalibrAprilGridWithKalibrCornerLayout) {
  auto spec = ParseTargetYaml(
      "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 5\ntagSize: 0.088\ntagSpacing: 0.3\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_TRUE(spec->IsAprilGrid());
  EXPECT_EQ(spec->NumCorners(), 4 * 30);
  EXPECT_EQ(std::get<AprilGridSpec>(spec->board).border_bits, 2);
  // Tag 7 is at tag row 1, tag column 1; its corners go bottom-left,
  // bottom-right, top-right, top-left with y up.
  const double pitch = 0.088 * 1.3;
  const auto bottom_left = spec->CornerInBoard(4 * 7 + 0);
  const auto top_right = spec->CornerInBoard(4 * 7 + 2);
  const auto top_left = spec->CornerInBoard(4 * 7 + 3);
  EXPECT_NEAR(bottom_left[0], pitch, 1e-12);
  EXPECT_NEAR(bottom_left[1], pitch, 1e-12);
  EXPECT_NEAR(top_right[0], pitch + 0.088, 1e-12);
  EXPECT_NEAR(top_right[1], pitch + 0.088, 1e-12);
  EXPECT_NEAR(top_left[0], pitch, 1e-12);
  EXPECT_NEAR(top_left[1], pitch + 0.088, 1e-12);
}

TEST(TargetYaml, RoundTripsThroughText) {
  auto spec = ParseTargetYaml(
      "target_type: aprilgrid\ntagCols: 4\ntagRows: 3\ntagSize: 0.05\ntagSpacing: 0.25\n"
      "tagBorderBits: 1\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto again = ParseTargetYaml(TargetToYaml(*spec));
  ASSERT_TRUE(again.ok()) << again.status();
  const auto& grid = std::get<AprilGridSpec>(again->board);
  EXPECT_EQ(grid.tag_cols, 4);
  EXPECT_EQ(grid.tag_rows, 3);
  EXPECT_DOUBLE_EQ(grid.tag_size_m, 0.05);
  EXPECT_DOUBLE_EQ(grid.tag_spacing, 0.25);
  EXPECT_EQ(grid.border_bits, 1);
}

struct BadTarget {
  const char* yaml;
  const char* message_part;
};

class TargetYamlErrors : public ::testing::TestWithParam<BadTarget> {};

TEST_P(TargetYamlErrors, SayWhatIsWrong) {
  auto spec = ParseTargetYaml(GetParam().yaml);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(spec.status().message().find(GetParam().message_part), std::string::npos)
      << spec.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    All, TargetYamlErrors,
    ::testing::Values(
        BadTarget{"target_type: [unclosed", "not valid YAML"},
        BadTarget{"- a\n- b\n", "expected a mapping"},
        BadTarget{"targetCols: 3\n", "missing key 'target_type'"},
        BadTarget{"target_type: circlegrid\n", "'circlegrid' is not supported"},
        BadTarget{
            "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.02\n",
            "missing key 'colSpacingMeters'"},
        BadTarget{"target_type: checkerboard\ntargetCols: nine\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "'targetCols' has a value of the wrong type"},
        BadTarget{"target_type: checkerboard\ntargetCols: 1\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "at least 2x2"},
        BadTarget{"target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\n"
                  "rowSpacingMeters: -0.02\ncolSpacingMeters: 0.02\n",
                  "'rowSpacingMeters' must be positive"},
        BadTarget{
            "target_type: aprilgrid\ntagCols: 30\ntagRows: 30\ntagSize: 0.02\ntagSpacing: 0.3\n",
            "587 ids"},
        BadTarget{"target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.02\ntagSpacing: 0.3\n"
                  "tagBorderBits: 3\n",
                  "tagBorderBits must be 1 or 2"}));

TEST(TargetYaml, MissingFileIsNotFoundWithThePath) {
  auto spec = LoadTargetYaml("no/such/target.yaml");
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(spec.status().message().find("no/such/target.yaml"), std::string::npos);
}

TEST(TargetExtent, CheckerboardExtendsOneSquareBeyondTheCorners) {
  TargetSpec spec{CheckerboardSpec{9, 6, 0.02, 0.03}};
  const auto extent = spec.PatternExtent();
  EXPECT_DOUBLE_EQ(extent[0], -0.03);
  EXPECT_DOUBLE_EQ(extent[1], -0.02);
  EXPECT_DOUBLE_EQ(extent[2], 9 * 0.03);
  EXPECT_DOUBLE_EQ(extent[3], 6 * 0.02);
}

}  // namespace
}  // namespace iris::geometry
