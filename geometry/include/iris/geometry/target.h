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
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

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

struct TargetSpec {
  std::variant<CheckerboardSpec, AprilGridSpec> board;

  bool IsCheckerboard() const { return std::holds_alternative<CheckerboardSpec>(board); }
  bool IsAprilGrid() const { return std::holds_alternative<AprilGridSpec>(board); }
  // Ids of every corner the target defines (not all need be seen).
  int NumCorners() const;
  // Corner position in the board frame, metres. `id` in [0, NumCorners()).
  std::array<double, 3> CornerInBoard(int id) const;
  // Bounding box of the printed pattern in the board frame (x0, y0, x1, y1).
  std::array<double, 4> PatternExtent() const;
};

// Parses Kalibr's target.yaml text; errors name the missing or bad key.
absl::StatusOr<TargetSpec> ParseTargetYaml(std::string_view yaml_text);
absl::StatusOr<TargetSpec> LoadTargetYaml(const std::string& path);
// The YAML text Kalibr would read for `spec`.
std::string TargetToYaml(const TargetSpec& spec);

}  // namespace iris::geometry
