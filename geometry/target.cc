#include "iris/geometry/target.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <sstream>

#include "absl/status/status.h"

namespace iris::geometry {
namespace {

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
  if (value > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(
      fmt::format("target.yaml: '{}' must be positive, got {}", key, value));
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
  if (spec.cols < 2 || spec.rows < 2) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml: a checkerboard needs at least 2x2 inner corners, got "
                    "targetCols={} targetRows={}",
                    spec.cols, spec.rows));
  }
  if (auto s = CheckPositive(spec.row_spacing_m, "rowSpacingMeters"); !s.ok()) return s;
  if (auto s = CheckPositive(spec.col_spacing_m, "colSpacingMeters"); !s.ok()) return s;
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
  if (spec.tag_cols < 1 || spec.tag_rows < 1) {
    return absl::InvalidArgumentError(fmt::format(
        "target.yaml: tagCols and tagRows must be >= 1, got {}x{}", spec.tag_cols, spec.tag_rows));
  }
  if (spec.tag_cols * spec.tag_rows > 587) {
    return absl::InvalidArgumentError(fmt::format(
        "target.yaml: tag36h11 has 587 ids, the grid needs {}", spec.tag_cols * spec.tag_rows));
  }
  if (auto s = CheckPositive(spec.tag_size_m, "tagSize"); !s.ok()) return s;
  if (auto s = CheckPositive(spec.tag_spacing, "tagSpacing"); !s.ok()) return s;
  if (spec.border_bits != 1 && spec.border_bits != 2) {
    return absl::InvalidArgumentError(
        fmt::format("target.yaml: tagBorderBits must be 1 or 2, got {}", spec.border_bits));
  }
  return TargetSpec{spec};
}

}  // namespace

int TargetSpec::NumCorners() const {
  if (const auto* cb = std::get_if<CheckerboardSpec>(&board)) return cb->cols * cb->rows;
  const auto& grid = std::get<AprilGridSpec>(board);
  return 4 * grid.tag_cols * grid.tag_rows;
}

std::array<double, 3> TargetSpec::CornerInBoard(int id) const {
  if (const auto* cb = std::get_if<CheckerboardSpec>(&board)) {
    return {(id % cb->cols) * cb->col_spacing_m, (id / cb->cols) * cb->row_spacing_m, 0.0};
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
  const auto& grid = std::get<AprilGridSpec>(board);
  const double pitch = grid.tag_size_m * (1.0 + grid.tag_spacing);
  const double gap = grid.tag_size_m * grid.tag_spacing;
  // Kalibr prints black squares in the gaps at every tag corner, out to the edge.
  return {-gap, -gap, (grid.tag_cols - 1) * pitch + grid.tag_size_m + gap,
          (grid.tag_rows - 1) * pitch + grid.tag_size_m + gap};
}

absl::StatusOr<TargetSpec> ParseTargetYaml(std::string_view yaml_text) {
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
  return absl::InvalidArgumentError(fmt::format(
      "target.yaml: target_type '{}' is not supported; expected checkerboard or aprilgrid", *type));
}

absl::StatusOr<TargetSpec> LoadTargetYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot open target file '{}'", path));
  std::stringstream text;
  text << in.rdbuf();
  auto spec = ParseTargetYaml(text.str());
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
