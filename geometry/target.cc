#include "iris/geometry/target.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "absl/status/status.h"

namespace iris::geometry {
namespace {

// OpenCV 4.6's cv::aruco::PREDEFINED_DICTIONARY_NAME, in enum order.
constexpr ArucoDictionary kArucoDictionaries[] = {
    {"DICT_4X4_50", 0, 4, 50},
    {"DICT_4X4_100", 1, 4, 100},
    {"DICT_4X4_250", 2, 4, 250},
    {"DICT_4X4_1000", 3, 4, 1000},
    {"DICT_5X5_50", 4, 5, 50},
    {"DICT_5X5_100", 5, 5, 100},
    {"DICT_5X5_250", 6, 5, 250},
    {"DICT_5X5_1000", 7, 5, 1000},
    {"DICT_6X6_50", 8, 6, 50},
    {"DICT_6X6_100", 9, 6, 100},
    {"DICT_6X6_250", 10, 6, 250},
    {"DICT_6X6_1000", 11, 6, 1000},
    {"DICT_7X7_50", 12, 7, 50},
    {"DICT_7X7_100", 13, 7, 100},
    {"DICT_7X7_250", 14, 7, 250},
    {"DICT_7X7_1000", 15, 7, 1000},
    {"DICT_ARUCO_ORIGINAL", 16, 5, 1024},
    {"DICT_APRILTAG_16h5", 17, 4, 30},
    {"DICT_APRILTAG_25h9", 18, 5, 35},
    {"DICT_APRILTAG_36h10", 19, 6, 2320},
    {"DICT_APRILTAG_36h11", 20, 6, 587},
};

constexpr int kMaxSquares = 1000;

template <typename T>
absl::StatusOr<T> Required(const YAML::Node& node, const char* key) {
  const YAML::Node value = node[key];
  if (!value) return absl::InvalidArgumentError(fmt::format("target.yaml: missing key '{}'", key));
  try {
    return value.as<T>();
  } catch (const YAML::Exception&) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml: key '{}' has a value of the wrong type", key));
  }
}

absl::Status CheckPositive(double value, const char* key) {
  if (value > 0 && std::isfinite(value)) return absl::OkStatus();
  return absl::InvalidArgumentError(
      fmt::format("target.yaml: '{}' must be positive and finite, got {}", key, value));
}

absl::Status CheckCount(int value, int lo, int hi, const char* key, const char* what) {
  if (value >= lo && value <= hi) return absl::OkStatus();
  return absl::InvalidArgumentError(
      fmt::format("target.yaml: '{}' is {}: expected {}..{} {}", key, value, lo, hi, what));
}

absl::Status CheckCheckerboard(const CheckerboardSpec& board) {
  for (const auto& [key, value] :
       {std::pair("targetCols", board.cols), std::pair("targetRows", board.rows)}) {
    if (absl::Status s = CheckCount(value, 2, kMaxSquares, key, "inner corners"); !s.ok()) {
      return s;
    }
  }
  if (auto s = CheckPositive(board.row_spacing_m, "rowSpacingMeters"); !s.ok()) return s;
  return CheckPositive(board.col_spacing_m, "colSpacingMeters");
}

absl::Status CheckAprilGrid(const AprilGridSpec& grid) {
  for (const auto& [key, value] :
       {std::pair("tagCols", grid.tag_cols), std::pair("tagRows", grid.tag_rows)}) {
    if (absl::Status s = CheckCount(value, 1, kMaxSquares, key, "tags"); !s.ok()) return s;
  }
  if (grid.tag_cols * grid.tag_rows > 587) {
    return absl::InvalidArgumentError(fmt::format(
        "target.yaml: tag36h11 has 587 ids, the grid needs {}", grid.tag_cols * grid.tag_rows));
  }
  if (auto s = CheckPositive(grid.tag_size_m, "tagSize"); !s.ok()) return s;
  if (!(grid.tag_spacing >= 0) || !std::isfinite(grid.tag_spacing)) {
    return absl::InvalidArgumentError(fmt::format(
        "target.yaml: 'tagSpacing' must be finite and at least 0, got {}", grid.tag_spacing));
  }
  if (grid.border_bits < 1 || grid.border_bits > 4) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml: 'tagBorderBits' is {}: expected 1..4 bits", grid.border_bits));
  }
  return absl::OkStatus();
}

absl::StatusOr<TargetSpec> ParseCheckerboard(const YAML::Node& root) {
  CheckerboardSpec spec;
  auto cols = Required<int>(root, "targetCols");
  auto rows = Required<int>(root, "targetRows");
  auto row_spacing = Required<double>(root, "rowSpacingMeters");
  auto col_spacing = Required<double>(root, "colSpacingMeters");
  for (const absl::Status& s :
       {cols.status(), rows.status(), row_spacing.status(), col_spacing.status()})
    if (!s.ok()) return s;
  spec.cols = *cols;
  spec.rows = *rows;
  spec.row_spacing_m = *row_spacing;
  spec.col_spacing_m = *col_spacing;
  if (absl::Status s = CheckCheckerboard(spec); !s.ok()) return s;
  return TargetSpec{spec};
}

absl::StatusOr<TargetSpec> ParseAprilGrid(const YAML::Node& root) {
  AprilGridSpec spec;
  auto cols = Required<int>(root, "tagCols");
  auto rows = Required<int>(root, "tagRows");
  auto size = Required<double>(root, "tagSize");
  auto spacing = Required<double>(root, "tagSpacing");
  for (const absl::Status& s : {cols.status(), rows.status(), size.status(), spacing.status()})
    if (!s.ok()) return s;
  spec.tag_cols = *cols;
  spec.tag_rows = *rows;
  spec.tag_size_m = *size;
  spec.tag_spacing = *spacing;
  if (root["tagBorderBits"]) {
    auto border = Required<int>(root, "tagBorderBits");
    if (!border.ok()) return border.status();
    spec.border_bits = *border;
  }
  if (absl::Status s = CheckAprilGrid(spec); !s.ok()) return s;
  if (auto s = CheckPositive(spec.tag_spacing, "tagSpacing"); !s.ok()) return s;
  if (spec.border_bits != 1 && spec.border_bits != 2) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml: tagBorderBits must be 1 or 2, got {}", spec.border_bits));
  }
  return TargetSpec{spec};
}

absl::StatusOr<TargetSpec> ParseCharuco(const YAML::Node& root) {
  CharucoSpec spec;
  auto squares_x = Required<int>(root, "squaresX");
  auto squares_y = Required<int>(root, "squaresY");
  auto square = Required<double>(root, "squareSizeMeters");
  auto marker = Required<double>(root, "markerSizeMeters");
  auto dictionary = Required<std::string>(root, "dictionary");
  for (const absl::Status& s : {squares_x.status(), squares_y.status(), square.status(),
                                marker.status(), dictionary.status()})
    if (!s.ok()) return s;
  spec.squares_x = *squares_x;
  spec.squares_y = *squares_y;
  spec.square_size_m = *square;
  spec.marker_size_m = *marker;
  spec.dictionary = *dictionary;
  if (root["legacyPattern"]) {
    auto legacy = Required<bool>(root, "legacyPattern");
    if (!legacy.ok()) return legacy.status();
    spec.legacy_pattern = *legacy;
  }
  if (absl::Status valid = CheckCharucoSpec(spec); !valid.ok()) {
    return absl::InvalidArgumentError(fmt::format("target.yaml: {}", std::string(valid.message())));
  }
  return TargetSpec{spec};
}

}  // namespace

std::span<const ArucoDictionary> ArucoDictionaries() { return kArucoDictionaries; }

const ArucoDictionary* FindArucoDictionary(std::string_view name) {
  for (const ArucoDictionary& d : kArucoDictionaries) {
    if (d.name == name) return &d;
  }
  return nullptr;
}

int CharucoSpec::NumMarkers() const {
  const int squares = squares_x * squares_y;
  // The top-left square is white (holds a marker) only on even-row legacy boards.
  return HasMarker(0, 0) ? (squares + 1) / 2 : squares / 2;
}

bool CharucoSpec::HasMarker(int col, int row) const {
  const bool legacy_layout = legacy_pattern && squares_y % 2 == 0;
  return ((col + row) % 2 == 1) != legacy_layout;
}

int CharucoSpec::MarkerIdAt(int col, int row) const {
  if (col < 0 || row < 0 || col >= squares_x || row >= squares_y || !HasMarker(col, row)) {
    return -1;
  }
  // Rows alternate between two marker counts: even rows have `even`, odd `odd`.
  const int even = HasMarker(0, 0) ? (squares_x + 1) / 2 : squares_x / 2;
  const int odd = squares_x - even;
  const int before = (row / 2) * (even + odd) + (row % 2) * even;
  return before + col / 2;
}

std::array<int, 2> CharucoSpec::MarkerSquare(int id) const {
  const int even = HasMarker(0, 0) ? (squares_x + 1) / 2 : squares_x / 2;
  const int odd = squares_x - even;
  const int pair = id / (even + odd);
  int in_row = id % (even + odd);
  int row = 2 * pair;
  if (in_row >= even) {
    in_row -= even;
    ++row;
  }
  const int first = HasMarker(0, row) ? 0 : 1;
  return {first + 2 * in_row, row};
}

std::array<std::array<double, 2>, 4> CharucoSpec::MarkerCornersInBoard(int id) const {
  const auto [col, row] = MarkerSquare(id);
  const double inset = (square_size_m - marker_size_m) / 2;
  const double x0 = col * square_size_m + inset, y0 = row * square_size_m + inset;
  const double x1 = x0 + marker_size_m, y1 = y0 + marker_size_m;
  return {{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}};
}

absl::Status CheckCharucoSpec(const CharucoSpec& spec) {
  for (const auto& [key, value] :
       {std::pair("squaresX", spec.squares_x), std::pair("squaresY", spec.squares_y)}) {
    if (value < 2 || value > kMaxSquares) {
      return absl::InvalidArgumentError(
          fmt::format("charuco '{}' is {}: expected 2..{} squares", key, value, kMaxSquares));
    }
  }
  if (!(spec.square_size_m > 0) || !std::isfinite(spec.square_size_m)) {
    return absl::InvalidArgumentError(
        fmt::format("'squareSizeMeters' must be positive, got {}", spec.square_size_m));
  }
  if (!(spec.marker_size_m > 0) || !std::isfinite(spec.marker_size_m)) {
    return absl::InvalidArgumentError(
        fmt::format("'markerSizeMeters' must be positive, got {}", spec.marker_size_m));
  }
  if (!(spec.marker_size_m < spec.square_size_m)) {
    return absl::InvalidArgumentError(
        fmt::format("'markerSizeMeters' is {} but must be smaller than 'squareSizeMeters' ({}): "
                    "a marker is printed inside a white square",
                    spec.marker_size_m, spec.square_size_m));
  }
  const ArucoDictionary* dictionary = FindArucoDictionary(spec.dictionary);
  if (dictionary == nullptr) {
    std::string names;
    for (const ArucoDictionary& d : kArucoDictionaries) {
      names += (names.empty() ? "" : ", ") + std::string(d.name);
    }
    return absl::InvalidArgumentError(
        fmt::format("'dictionary' is '{}', which is not one of OpenCV's predefined "
                    "dictionaries: {}",
                    spec.dictionary, names));
  }
  if (spec.NumMarkers() > dictionary->num_markers) {
    return absl::InvalidArgumentError(
        fmt::format("a {}x{} charuco board has {} markers but 'dictionary' {} has only {}; use "
                    "a larger dictionary or fewer squares",
                    spec.squares_x, spec.squares_y, spec.NumMarkers(), spec.dictionary,
                    dictionary->num_markers));
  }
  return absl::OkStatus();
}

absl::Status CheckTargetSpec(const TargetSpec& spec) {
  if (const auto* board = std::get_if<CheckerboardSpec>(&spec.board)) {
    return CheckCheckerboard(*board);
  }
  if (const auto* grid = std::get_if<AprilGridSpec>(&spec.board)) return CheckAprilGrid(*grid);
  if (absl::Status valid = CheckCharucoSpec(std::get<CharucoSpec>(spec.board)); !valid.ok()) {
    return absl::InvalidArgumentError(fmt::format("target.yaml: {}", std::string(valid.message())));
  }
  return absl::OkStatus();
}

int TargetSpec::NumCorners() const {
  if (const auto* cb = std::get_if<CheckerboardSpec>(&board)) return cb->cols * cb->rows;
  if (const auto* ch = std::get_if<CharucoSpec>(&board)) {
    return (ch->squares_x - 1) * (ch->squares_y - 1);
  }
  const auto& grid = std::get<AprilGridSpec>(board);
  return 4 * grid.tag_cols * grid.tag_rows;
}

std::array<double, 3> TargetSpec::CornerInBoard(int id) const {
  if (const auto* cb = std::get_if<CheckerboardSpec>(&board)) {
    return {(id % cb->cols) * cb->col_spacing_m, (id / cb->cols) * cb->row_spacing_m, 0.0};
  }
  if (const auto* ch = std::get_if<CharucoSpec>(&board)) {
    const int cols = ch->squares_x - 1;
    return {(id % cols + 1) * ch->square_size_m, (id / cols + 1) * ch->square_size_m, 0.0};
  }
  const auto& grid = std::get<AprilGridSpec>(board);
  const int tag = id / 4;
  const int corner = id % 4;  // bottom-left, bottom-right, top-right, top-left
  const double pitch = grid.tag_size_m * (1.0 + grid.tag_spacing);
  const double x0 = (tag % grid.tag_cols) * pitch;
  const double y0 = (tag / grid.tag_cols) * pitch;
  const double dx = (corner == 1 || corner == 2) ? grid.tag_size_m : 0.0;
  const double dy = (corner >= 2) ? grid.tag_size_m : 0.0;
  return {x0 + dx, y0 + dy, 0.0};
}

std::array<double, 4> TargetSpec::PatternExtent() const {
  if (const auto* cb = std::get_if<CheckerboardSpec>(&board)) {
    // One square beyond the outer inner corners on every side.
    return {-cb->col_spacing_m, -cb->row_spacing_m, cb->cols * cb->col_spacing_m,
            cb->rows * cb->row_spacing_m};
  }
  if (const auto* ch = std::get_if<CharucoSpec>(&board)) {
    return {0, 0, ch->squares_x * ch->square_size_m, ch->squares_y * ch->square_size_m};
  }
  const auto& grid = std::get<AprilGridSpec>(board);
  const double pitch = grid.tag_size_m * (1.0 + grid.tag_spacing);
  const double gap = grid.tag_size_m * grid.tag_spacing;
  // Kalibr prints black squares in the gaps at every tag corner, out to the edge.
  return {-gap, -gap, (grid.tag_cols - 1) * pitch + grid.tag_size_m + gap,
          (grid.tag_rows - 1) * pitch + grid.tag_size_m + gap};
}

absl::StatusOr<TargetSpec> ParseTargetYaml(std::string_view yaml_text) {
  if (yaml_text.size() > kMaxTargetYamlBytes) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml is {} bytes; a target spec is at most {} bytes", yaml_text.size(),
                    kMaxTargetYamlBytes));
  }
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("target.yaml is not valid YAML: {}", e.what()));
  }
  if (!root.IsMap()) return absl::InvalidArgumentError("target.yaml: expected a mapping of keys");
  auto type = Required<std::string>(root, "target_type");
  if (!type.ok()) return type.status();
  if (*type == "checkerboard") return ParseCheckerboard(root);
  if (*type == "aprilgrid") return ParseAprilGrid(root);
  if (*type == "charuco") return ParseCharuco(root);
  return absl::InvalidArgumentError(
      fmt::format("target.yaml: target_type '{}' is not supported; expected checkerboard, "
                  "aprilgrid or charuco",
                  *type));
}

absl::StatusOr<TargetSpec> LoadTargetYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("{}: cannot open the file", path));
  // Read one byte past the limit, so that a huge file is refused unread.
  std::string text(kMaxTargetYamlBytes + 1, '\0');
  in.read(text.data(), std::streamsize(text.size()));
  text.resize(size_t(in.gcount()));
  if (text.size() > kMaxTargetYamlBytes) {
    return absl::InvalidArgumentError(
        fmt::format("{}: larger than {} bytes, which no target spec is (a few hundred bytes)", path,
                    kMaxTargetYamlBytes));
  }
  auto spec = ParseTargetYaml(text);
  if (!spec.ok()) {
    return absl::Status(spec.status().code(),
                        fmt::format("{}: {}", path, std::string(spec.status().message())));
  }
  return spec;
}

std::string TargetToYaml(const TargetSpec& spec) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  if (const auto* cb = std::get_if<CheckerboardSpec>(&spec.board)) {
    out << YAML::Key << "target_type" << YAML::Value << "checkerboard";
    out << YAML::Key << "targetCols" << YAML::Value << cb->cols;
    out << YAML::Key << "targetRows" << YAML::Value << cb->rows;
    out << YAML::Key << "rowSpacingMeters" << YAML::Value << cb->row_spacing_m;
    out << YAML::Key << "colSpacingMeters" << YAML::Value << cb->col_spacing_m;
  } else if (const auto* ch = std::get_if<CharucoSpec>(&spec.board)) {
    out << YAML::Key << "target_type" << YAML::Value << "charuco";
    out << YAML::Key << "squaresX" << YAML::Value << ch->squares_x;
    out << YAML::Key << "squaresY" << YAML::Value << ch->squares_y;
    out << YAML::Key << "squareSizeMeters" << YAML::Value << ch->square_size_m;
    out << YAML::Key << "markerSizeMeters" << YAML::Value << ch->marker_size_m;
    out << YAML::Key << "dictionary" << YAML::Value << ch->dictionary;
    out << YAML::Key << "legacyPattern" << YAML::Value << ch->legacy_pattern;
  } else {
    const auto& grid = std::get<AprilGridSpec>(spec.board);
    out << YAML::Key << "target_type" << YAML::Value << "aprilgrid";
    out << YAML::Key << "tagCols" << YAML::Value << grid.tag_cols;
    out << YAML::Key << "tagRows" << YAML::Value << grid.tag_rows;
    out << YAML::Key << "tagSize" << YAML::Value << grid.tag_size_m;
    out << YAML::Key << "tagSpacing" << YAML::Value << grid.tag_spacing;
    out << YAML::Key << "tagBorderBits" << YAML::Value << grid.border_bits;
  }
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace iris::geometry
