#include "iris/geometry/target.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <utility>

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

constexpr char kCharucoYaml[] =
    "target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
    "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\nlegacyPattern: false\n";

TEST(TargetYaml, ParsesCharucoWithOpenCvCornerIds) {
  auto spec = ParseTargetYaml(kCharucoYaml);
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_TRUE(spec->IsCharuco());
  const auto& board = std::get<CharucoSpec>(spec->board);
  EXPECT_EQ(board.squares_x, 5);
  EXPECT_EQ(board.squares_y, 7);
  EXPECT_EQ(board.dictionary, "DICT_6X6_250");
  EXPECT_FALSE(board.legacy_pattern);
  EXPECT_EQ(spec->NumCorners(), 4 * 6);
  EXPECT_EQ(board.NumMarkers(), 17);
  // Corner 5 is inner row 1, column 1: two squares right and down of the origin.
  const auto corner = spec->CornerInBoard(5);
  EXPECT_DOUBLE_EQ(corner[0], 0.08);
  EXPECT_DOUBLE_EQ(corner[1], 0.08);
  EXPECT_DOUBLE_EQ(corner[2], 0.0);
  const auto extent = spec->PatternExtent();
  EXPECT_DOUBLE_EQ(extent[2], 0.2);
  EXPECT_DOUBLE_EQ(extent[3], 0.28);
}

TEST(TargetYaml, CharucoLegacyPatternDefaultsToFalse) {
  auto spec = ParseTargetYaml(
      "target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
      "markerSizeMeters: 0.02\ndictionary: DICT_4X4_50\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_FALSE(std::get<CharucoSpec>(spec->board).legacy_pattern);
}

TEST(TargetYaml, CharucoRoundTripsThroughText) {
  auto spec = ParseTargetYaml(
      "target_type: charuco\nsquaresX: 8\nsquaresY: 6\nsquareSizeMeters: 0.03\n"
      "markerSizeMeters: 0.022\ndictionary: DICT_APRILTAG_36h11\nlegacyPattern: true\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto again = ParseTargetYaml(TargetToYaml(*spec));
  ASSERT_TRUE(again.ok()) << again.status() << "\n" << TargetToYaml(*spec);
  const auto& board = std::get<CharucoSpec>(again->board);
  EXPECT_EQ(board.squares_x, 8);
  EXPECT_EQ(board.squares_y, 6);
  EXPECT_DOUBLE_EQ(board.square_size_m, 0.03);
  EXPECT_DOUBLE_EQ(board.marker_size_m, 0.022);
  EXPECT_EQ(board.dictionary, "DICT_APRILTAG_36h11");
  EXPECT_TRUE(board.legacy_pattern);
}

// OpenCV 4.6 (CharucoBoard::create) on a 5x7 board: markers 0, 1 on the top
// row's squares 1 and 3, marker 2 starting the second row.
TEST(CharucoLayout, MarkersFillWhiteSquaresRowByRowFromTheTopLeft) {
  CharucoSpec board{.squares_x = 5, .squares_y = 7, .square_size_m = 0.04, .marker_size_m = 0.02};
  EXPECT_FALSE(board.HasMarker(0, 0));
  EXPECT_EQ(board.MarkerIdAt(1, 0), 0);
  EXPECT_EQ(board.MarkerIdAt(3, 0), 1);
  EXPECT_EQ(board.MarkerIdAt(0, 1), 2);
  EXPECT_EQ(board.MarkerIdAt(3, 6), 16);  // the last: row 6 has squares 1 and 3 white
  EXPECT_EQ(board.MarkerIdAt(0, 0), -1);
  const auto corners = board.MarkerCornersInBoard(0);
  EXPECT_DOUBLE_EQ(corners[0][0], 0.05);  // top-left
  EXPECT_DOUBLE_EQ(corners[0][1], 0.01);
  EXPECT_DOUBLE_EQ(corners[2][0], 0.07);  // bottom-right
  EXPECT_DOUBLE_EQ(corners[2][1], 0.03);
  for (int id = 0; id < board.NumMarkers(); ++id) {
    const auto [col, row] = board.MarkerSquare(id);
    EXPECT_EQ(board.MarkerIdAt(col, row), id);
  }
}

TEST(CharucoLayout, LegacyPatternStartsEvenRowBoardsWithAMarker) {
  for (const int squares_x : {4, 5}) {
    CharucoSpec board{
        .squares_x = squares_x, .squares_y = 6, .square_size_m = 0.04, .marker_size_m = 0.03};
    EXPECT_FALSE(board.HasMarker(0, 0));
    EXPECT_EQ(board.NumMarkers(), squares_x * 6 / 2);
    board.legacy_pattern = true;
    EXPECT_TRUE(board.HasMarker(0, 0));
    EXPECT_EQ(board.MarkerIdAt(0, 0), 0);
    EXPECT_EQ(board.NumMarkers(), (squares_x * 6 + 1) / 2);
    for (int id = 0; id < board.NumMarkers(); ++id) {
      const auto [col, row] = board.MarkerSquare(id);
      EXPECT_TRUE(board.HasMarker(col, row));
      EXPECT_EQ(board.MarkerIdAt(col, row), id);
    }
    // Odd row counts have one layout: the flag changes nothing.
    board.squares_y = 7;
    EXPECT_FALSE(board.HasMarker(0, 0));
  }
}

TEST(ArucoDictionaries, NameEveryOpenCvPredefinedDictionary) {
  EXPECT_EQ(ArucoDictionaries().size(), 21u);
  const ArucoDictionary* dictionary = FindArucoDictionary("DICT_6X6_250");
  ASSERT_NE(dictionary, nullptr);
  EXPECT_EQ(dictionary->opencv_id, 10);
  EXPECT_EQ(dictionary->marker_bits, 6);
  EXPECT_EQ(dictionary->num_markers, 250);
  EXPECT_EQ(FindArucoDictionary("dict_6x6_250"), nullptr);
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
        BadTarget{"target_type: circlegrid\n", "checkerboard, aprilgrid or charuco"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\n",
                  "missing key 'dictionary'"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_6X6_25\n",
                  "'dictionary' is 'DICT_6X6_25', which is not one of OpenCV's predefined"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: ARUCO\n",
                  "DICT_4X4_50, DICT_4X4_100"},
        BadTarget{"target_type: charuco\nsquaresX: 11\nsquaresY: 11\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_4X4_50\n",
                  "11x11 charuco board has 60 markers but 'dictionary' DICT_4X4_50 has only 50"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.04\ndictionary: DICT_6X6_250\n",
                  "'markerSizeMeters' is 0.04 but must be smaller than 'squareSizeMeters' (0.04)"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0\ndictionary: DICT_6X6_250\n",
                  "'markerSizeMeters' must be positive, got 0"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: -1\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\n",
                  "'squareSizeMeters' must be positive, got -1"},
        BadTarget{"target_type: charuco\nsquaresX: 1\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\n",
                  "charuco 'squaresX' is 1: expected 2..1000 squares"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 1001\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_APRILTAG_36h10\n",
                  "charuco 'squaresY' is 1001: expected 2..1000 squares"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\nlegacyPattern: maybe\n",
                  "'legacyPattern' has a value of the wrong type"},
        BadTarget{
            "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.02\n",
            "missing key 'colSpacingMeters'"},
        BadTarget{"target_type: checkerboard\ntargetCols: nine\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "'targetCols' has a value of the wrong type"},
        BadTarget{"target_type: checkerboard\ntargetCols: 1\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "'targetCols' is 1: expected 2..1000 inner corners"},
        BadTarget{"target_type: checkerboard\ntargetCols: 100000\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "'targetCols' is 100000: expected 2..1000 inner corners"},
        BadTarget{"target_type: checkerboard\ntargetCols: 9\ntargetRows: 2147483647\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: 0.02\n",
                  "'targetRows' is 2147483647: expected 2..1000 inner corners"},
        BadTarget{"target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\n"
                  "rowSpacingMeters: .inf\ncolSpacingMeters: 0.02\n",
                  "'rowSpacingMeters' must be positive and finite, got inf"},
        BadTarget{"target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.02\ncolSpacingMeters: .nan\n",
                  "'colSpacingMeters' must be positive and finite, got nan"},
        BadTarget{"target_type: aprilgrid\ntagCols: 2147483647\ntagRows: 2147483647\n"
                  "tagSize: 0.02\ntagSpacing: 0.3\n",
                  "'tagCols' is 2147483647: expected 1..1000 tags"},
        BadTarget{
            "target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: .inf\ntagSpacing: 0.3\n",
            "'tagSize' must be positive and finite, got inf"},
        BadTarget{"target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
                  "markerSizeMeters: .nan\ndictionary: DICT_6X6_250\n",
                  "'markerSizeMeters' must be positive, got nan"},
        BadTarget{"target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\n"
                  "rowSpacingMeters: -0.02\ncolSpacingMeters: 0.02\n",
                  "'rowSpacingMeters' must be positive"},
        BadTarget{
            "target_type: aprilgrid\ntagCols: 30\ntagRows: 30\ntagSize: 0.02\ntagSpacing: 0.3\n",
            "587 ids"},
        BadTarget{"target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.02\ntagSpacing: 0.3\n"
                  "tagBorderBits: 3\n",
                  "tagBorderBits must be 1 or 2"}));

TEST(TargetYaml, RefusesATextLongerThanAnyTargetSpecBeforeParsingIt) {
  std::string text =
      "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.02\n"
      "colSpacingMeters: 0.02\n";
  ASSERT_TRUE(ParseTargetYaml(text).ok());
  for (size_t key = 0; text.size() <= kMaxTargetYamlBytes; ++key) {
    text += "extra" + std::to_string(key) + ": 1\n";
  }
  auto spec = ParseTargetYaml(text);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(spec.status().message().find("a target spec is at most 16384 bytes"), std::string::npos)
      << spec.status();
}

TEST(TargetYaml, RefusesAHugeFileUnread) {
  const std::string path = ::testing::TempDir() + "/huge_target.yaml";
  {
    std::ofstream out(path);
    out << "target_type: checkerboard\n" << std::string(8 << 20, '#') << "\n";
  }
  auto spec = LoadTargetYaml(path);
  std::remove(path.c_str());
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(spec.status().message().find("larger than 16384 bytes"), std::string::npos)
      << spec.status();
}

TEST(CheckTargetSpec, AcceptsPrintableBoardsAndNamesTheKeyOfAnAbsurdOne) {
  EXPECT_TRUE(CheckTargetSpec(TargetSpec{CheckerboardSpec{9, 6, 0.02, 0.02}}).ok());
  EXPECT_TRUE(CheckTargetSpec(TargetSpec{AprilGridSpec{6, 6, 0.04, 0.0, 2}}).ok());
  const double inf = std::numeric_limits<double>::infinity();
  for (const auto& [spec, key] : {
           std::pair(TargetSpec{CheckerboardSpec{100000, 6, 0.02, 0.02}}, "targetCols"),
           std::pair(TargetSpec{CheckerboardSpec{9, 6, 0.02, inf}}, "colSpacingMeters"),
           std::pair(TargetSpec{AprilGridSpec{6, 6, 0.04, -0.1, 2}}, "tagSpacing"),
           std::pair(TargetSpec{AprilGridSpec{6, 1 << 30, 0.04, 0.3, 2}}, "tagRows"),
           std::pair(TargetSpec{AprilGridSpec{6, 6, 0.04, 0.3, 5}}, "tagBorderBits"),
           std::pair(
               TargetSpec{CharucoSpec{
                   .squares_x = 5, .squares_y = 7, .square_size_m = inf, .marker_size_m = 0.02}},
               "squareSizeMeters"),
       }) {
    const absl::Status status = CheckTargetSpec(spec);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << key;
    EXPECT_NE(status.message().find(key), std::string::npos) << status;
  }
}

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
