// Planar calibration targets in Kalibr's `target.yaml` conventions.
//
// Board frame (docs/CONVENTIONS.md), metres, z = 0 on the printed surface:
// - checkerboard: inner corner (row r, col c) has id r * cols + c and lies at
//   (c * col_spacing, r * row_spacing, 0); x runs along a row, y down the
//   columns, so z points into the board when it faces the camera upright.
// - aprilgrid: tag t sits at tag row t / tag_cols, tag column t % tag_cols,
//   tag 0 bottom-left and y up, as Kalibr prints it. Its four corners, in the
//   AprilTag library's order (bottom-left, bottom-right, top-right, top-left),
//   have ids 4 * t + k.
// - charuco: squares_x x squares_y squares of square_size, as OpenCV >= 4.6
//   lays them out: origin at the board's outer top-left corner, x right along
//   a row, y down, z into the board. The inner corner (row r, col c), r in
//   [0, squares_y - 1), c in [0, squares_x - 1), has id r * (squares_x - 1) +
//   c (OpenCV's ChArUco corner id) and lies at ((c + 1) * square_size,
//   (r + 1) * square_size, 0). Square (col i, row j) is white and holds a
//   marker when i + j is odd (the top-left square is black), except on
//   legacy_pattern boards with an even squares_y, where it is i + j even.
//   Markers take the dictionary's first ids row by row from the top-left,
//   each centred in its square; its corners in OpenCV's order (top-left,
//   top-right, bottom-right, bottom-left as printed).
#pragma once

#include <array>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace iris::geometry {

struct CheckerboardSpec {
  int cols = 0;  // inner corners along a row (Kalibr: targetCols)
  int rows = 0;  // inner corners along a column (Kalibr: targetRows)
  double row_spacing_m = 0;
  double col_spacing_m = 0;
};

struct AprilGridSpec {
  int tag_cols = 0;
  int tag_rows = 0;
  double tag_size_m = 0;   // edge of a tag's black square
  double tag_spacing = 0;  // gap between tags as a fraction of tag_size_m
  // Black border width in bits: 2 on boards printed by Kalibr, 1 for the
  // stock tag36h11 family.
  int border_bits = 2;
};

// One of OpenCV's predefined ArUco dictionaries (cv::aruco::DICT_*). Kept
// here as a table so that geometry needs no OpenCV; calib's tests check it
// against OpenCV's own dictionaries.
struct ArucoDictionary {
  std::string_view name;  // "DICT_6X6_250", as OpenCV spells it
  int opencv_id = 0;      // its cv::aruco::PREDEFINED_DICTIONARY_NAME value
  int marker_bits = 0;    // data bits per side, inside a one-bit black border
  int num_markers = 0;
};

// Every dictionary OpenCV 4.6 predefines, in the order of its enum.
std::span<const ArucoDictionary> ArucoDictionaries();
// nullptr for a name OpenCV does not predefine (names are case-sensitive).
const ArucoDictionary* FindArucoDictionary(std::string_view name);

// A ChArUco board (see the board frame above). Kalibr-style keys in
// target.yaml: squaresX, squaresY, squareSizeMeters, markerSizeMeters,
// dictionary, legacyPattern.
struct CharucoSpec {
  int squares_x = 0;  // squares across (OpenCV's squaresX)
  int squares_y = 0;  // squares down (squaresY)
  double square_size_m = 0;
  double marker_size_m = 0;  // edge of a marker's black square, < square_size_m
  std::string dictionary = "DICT_6X6_250";
  // Only matters when squares_y is even: the layout OpenCV printed before
  // 4.6 (and prints from 4.8 on with CharucoBoard::setLegacyPattern(true)),
  // whose top-left square is white and holds marker 0. OpenCV 4.6 itself
  // knows only the other layout (top-left square black whatever the row
  // count). With an odd squares_y the two layouts are the same. Corner ids
  // and positions do not depend on it.
  bool legacy_pattern = false;

  int NumMarkers() const;
  // Whether square (col, row) is white and holds a marker.
  bool HasMarker(int col, int row) const;
  // The marker id printed on square (col, row); -1 on a black square.
  int MarkerIdAt(int col, int row) const;
  // Square (col, row) of marker `id`, in [0, NumMarkers()).
  std::array<int, 2> MarkerSquare(int id) const;
  // Corners of marker `id` in the board frame (x, y; z = 0), metres, in
  // OpenCV's order: top-left, top-right, bottom-right, bottom-left.
  std::array<std::array<double, 2>, 4> MarkerCornersInBoard(int id) const;
};

// What ParseTargetYaml checks of a ChArUco board: 2..1000 squares each way,
// positive sizes with the marker smaller than the square, a dictionary
// OpenCV predefines with at least NumMarkers() markers. InvalidArgument
// naming the target.yaml key and the value otherwise.
absl::Status CheckCharucoSpec(const CharucoSpec& spec);

struct TargetSpec {
  std::variant<CheckerboardSpec, AprilGridSpec, CharucoSpec> board;

  bool IsCheckerboard() const { return std::holds_alternative<CheckerboardSpec>(board); }
  bool IsAprilGrid() const { return std::holds_alternative<AprilGridSpec>(board); }
  bool IsCharuco() const { return std::holds_alternative<CharucoSpec>(board); }
  // Ids of every corner the target defines (not all need be seen).
  int NumCorners() const;
  // Corner position in the board frame, metres. `id` in [0, NumCorners()).
  std::array<double, 3> CornerInBoard(int id) const;
  // Bounding box of the printed pattern in the board frame (x0, y0, x1, y1).
  std::array<double, 4> PatternExtent() const;
};

// A target spec is a few hundred bytes; a longer text is refused before it
// is parsed, so that a hostile one costs nothing.
inline constexpr size_t kMaxTargetYamlBytes = 16 << 10;

// Whether `spec` describes a board that can be printed and detected:
// checkerboards 2..1000 inner corners each way, aprilgrids 1..1000 tags each
// way and at most 587 (tag36h11's ids) with a border of 1..4 bits, ChArUco
// boards as CheckCharucoSpec;
// sizes and spacings finite and positive (an aprilgrid's tagSpacing may be
// 0). InvalidArgument naming the target.yaml key and the value otherwise.
// Every spec that comes from outside (a file, a request) goes through it.
absl::Status CheckTargetSpec(const TargetSpec& spec);

// Parses Kalibr's target.yaml text (at most kMaxTargetYamlBytes); errors name
// the missing or bad key. The result has passed CheckTargetSpec, except that
// the file format also wants tagSpacing > 0 and tagBorderBits 1 or 2.
absl::StatusOr<TargetSpec> ParseTargetYaml(std::string_view yaml_text);
absl::StatusOr<TargetSpec> LoadTargetYaml(const std::string& path);
// The YAML text Kalibr would read for `spec`.
std::string TargetToYaml(const TargetSpec& spec);

}  // namespace iris::geometry
