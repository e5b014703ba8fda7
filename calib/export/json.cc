// The JSON export: the camera (as the sim's camera.json), its uncertainty,
// the views, the warnings and the quality report.
#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string_view>

#include "iris/calib/export.h"

namespace iris::calib {
namespace {

using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The length of the UTF-8 sequence that starts text[at], or 0 when the bytes
// there are not one (a stray continuation byte, an overlong form, a
// surrogate, a cut sequence).
size_t Utf8SequenceAt(std::string_view text, size_t at) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char lead = byte(at);
  if (lead < 0x80) return 1;
  size_t length = 0;
  uint32_t code = 0;
  if ((lead & 0xE0) == 0xC0) {
    length = 2, code = lead & 0x1F;
  } else if ((lead & 0xF0) == 0xE0) {
    length = 3, code = lead & 0x0F;
  } else if ((lead & 0xF8) == 0xF0) {
    length = 4, code = lead & 0x07;
  } else {
    return 0;
  }
  if (at + length > text.size()) return 0;
  for (size_t i = 1; i < length; ++i) {
    if ((byte(at + i) & 0xC0) != 0x80) return 0;
    code = (code << 6) | (byte(at + i) & 0x3F);
  }
  constexpr uint32_t kShortest[] = {0, 0, 0x80, 0x800, 0x10000};
  if (code < kShortest[length] || code > 0x10FFFF || (code >= 0xD800 && code <= 0xDFFF)) return 0;
  return length;
}

// JSON text is UTF-8, but file names on Linux are any bytes: a byte that is
// not UTF-8 is written as the four characters \xNN, so that nothing is lost
// and the file stays valid JSON.
std::string JsonText(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (size_t at = 0; at < text.size();) {
    if (const size_t length = Utf8SequenceAt(text, at); length > 0) {
      out.append(text.substr(at, length));
      at += length;
    } else {
      out += fmt::format("\\x{:02X}", static_cast<unsigned char>(text[at]));
      ++at;
    }
  }
  return out;
}

// JSON has no NaN or infinity: both become null.
json Number(double value) { return std::isfinite(value) ? json(value) : json(nullptr); }

json HistogramJson(const Histogram& histogram) {
  return {{"lo", histogram.lo}, {"hi", histogram.hi}, {"counts", histogram.counts}};
}

json CoverageJson(const QualityReport& quality) {
  const CoverageGrid& grid = quality.coverage;
  json counts = json::array();
  for (int row = 0; row < grid.rows; ++row) {
    json cells = json::array();
    for (int col = 0; col < grid.cols; ++col) cells.push_back(grid.Count(row, col));
    counts.push_back(cells);
  }
  return {{"views_used", quality.views_used},
          {"grid", {{"cols", grid.cols}, {"rows", grid.rows}, {"counts", counts}}},
          {"covered_fraction", grid.covered_fraction},
          {"tilt_deg", HistogramJson(quality.poses.tilt_deg)},
          {"distance_m", HistogramJson(quality.poses.distance_m)},
          {"tilt_spread_deg", quality.poses.tilt_spread_deg}};
}

json ValidityJson(const QualityReport& quality) {
  json hull = json::array();
  for (const Eigen::Vector2d& point : quality.region.hull) hull.push_back({point.x(), point.y()});
  return {{"hull", hull},
          {"area_fraction", quality.region.area_fraction},
          {"max_radius_px", quality.region.max_radius_px},
          {"corner_radius_px", quality.region.corner_radius_px},
          {"monotonic", quality.distortion.monotonic},
          {"fold_radius_px", Number(quality.distortion.fold_radius_px)},
          {"fold_angle_deg", Number(quality.distortion.fold_angle_deg)},
          {"hfov_deg", quality.hfov_deg}};
}

json CameraFields(const geometry::Camera& camera) {
  const auto params = camera.Params();
  return {{"model", std::string(geometry::ModelName(camera.model))},
          {"width", camera.width},
          {"height", camera.height},
          {"fx", params[0]},
          {"fy", params[1]},
          {"cx", params[2]},
          {"cy", params[3]},
          {"distortion", std::vector<double>(params.begin() + 4, params.end())}};
}

absl::Status Bad(std::string message) { return absl::InvalidArgumentError(std::move(message)); }

absl::StatusOr<double> NumberAt(const json& object, const char* key) {
  const auto it = object.find(key);
  if (it == object.end() || !it->is_number()) {
    return Bad(fmt::format("'{}' must be a number", key));
  }
  return it->get<double>();
}

// A number, or null for NaN / infinity (`null_value`).
absl::StatusOr<double> NumberOrNull(const json& value, const char* key, double null_value) {
  if (value.is_null()) return null_value;
  if (!value.is_number()) return Bad(fmt::format("'{}' must be a number or null", key));
  return value.get<double>();
}

absl::StatusOr<CalibrationRecord> RecordFromJson(const json& root) {
  if (!root.is_object()) return Bad("the top level must be an object");
  CalibrationRecord record;
  const auto model_it = root.find("model");
  if (model_it == root.end() || !model_it->is_string()) return Bad("'model' must be a string");
  absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(model_it->get<std::string>());
  if (!model.ok()) return Bad(fmt::format("'model': {}", std::string(model.status().message())));
  for (const char* key : {"width", "height"}) {
    if (!root.contains(key) || !root[key].is_number_integer()) {
      return Bad(fmt::format("'{}' must be an integer", key));
    }
  }
  std::array<double, 4> pinhole{};
  const char* pinhole_keys[] = {"fx", "fy", "cx", "cy"};
  for (size_t i = 0; i < 4; ++i) {
    absl::StatusOr<double> value = NumberAt(root, pinhole_keys[i]);
    if (!value.ok()) return value.status();
    pinhole[i] = *value;
  }
  std::vector<double> distortion;
  if (const auto it = root.find("distortion"); it != root.end()) {
    if (!it->is_array()) return Bad("'distortion' must be an array of numbers");
    for (const json& term : *it) {
      if (!term.is_number()) return Bad("'distortion' must be an array of numbers");
      distortion.push_back(term.get<double>());
    }
  }
  absl::StatusOr<geometry::Camera> camera =
      geometry::Camera::Create(*model, root["width"].get<int>(), root["height"].get<int>(),
                               pinhole[0], pinhole[1], pinhole[2], pinhole[3], distortion);
  if (!camera.ok()) return Bad(std::string(camera.status().message()));
  record.camera = *camera;

  if (const auto it = root.find("rms_px"); it != root.end()) {
    absl::StatusOr<double> rms = NumberOrNull(*it, "rms_px", kNaN);
    if (!rms.ok()) return rms.status();
    record.rms_px = *rms;
  }
  if (const auto it = root.find("std"); it != root.end()) {
    if (!it->is_object()) return Bad("'std' must be an object");
    for (const char* key : pinhole_keys) {
      if (!it->contains(key)) return Bad(fmt::format("'std' lacks '{}'", key));
      absl::StatusOr<double> value = NumberOrNull((*it)[key], key, kInfinity);
      if (!value.ok()) return value.status();
      record.param_std.push_back(*value);
    }
    const json& terms = it->value("distortion", json::array());
    if (!terms.is_array() || terms.size() != distortion.size()) {
      return Bad(fmt::format("'std.distortion' must hold {} values", distortion.size()));
    }
    for (const json& term : terms) {
      absl::StatusOr<double> value = NumberOrNull(term, "std.distortion", kInfinity);
      if (!value.ok()) return value.status();
      record.param_std.push_back(*value);
    }
  }
  if (const auto it = root.find("calibration_time"); it != root.end() && it->is_string()) {
    record.calibration_time = it->get<std::string>();
  }
  if (const auto it = root.find("camera_name"); it != root.end() && it->is_string()) {
    record.camera_name = it->get<std::string>();
  }
  if (const auto it = root.find("views"); it != root.end()) {
    if (!it->is_array()) return Bad("'views' must be an array");
    for (const json& view : *it) {
      if (!view.is_object() || !view.contains("name") || !view["name"].is_string()) {
        return Bad("every entry of 'views' must be an object with a 'name'");
      }
      ViewRecord& out = record.views.emplace_back();
      out.name = view["name"].get<std::string>();
      const json& rms = view.value("rms_px", json(nullptr));
      out.rms_px = rms.is_number() ? rms.get<double>() : kNaN;
      out.corners = view.value("corners", 0);
      out.outliers = view.value("outliers", 0);
      out.rejected = view.value("rejected", false);
      out.reason = view.value("reason", std::string());
    }
  }
  if (const auto it = root.find("warnings"); it != root.end()) {
    if (!it->is_array()) return Bad("'warnings' must be an array");
    for (const json& warning : *it) {
      if (!warning.is_object()) return Bad("every entry of 'warnings' must be an object");
      record.warnings.push_back(
          {warning.value("code", std::string()), warning.value("message", std::string())});
    }
  }
  return record;
}

}  // namespace

std::string ToJson(const CalibrationRecord& record) {
  const geometry::Camera& camera = record.camera;
  const auto params = camera.Params();
  json root = CameraFields(camera);
  root["rms_px"] = Number(record.rms_px);
  root["calibration_time"] = JsonText(record.calibration_time);
  root["camera_name"] = JsonText(record.camera_name);
  if (record.param_std.size() == params.size()) {
    json distortion = json::array();
    for (size_t i = 4; i < params.size(); ++i) distortion.push_back(Number(record.param_std[i]));
    root["std"] = {{"fx", Number(record.param_std[0])},
                   {"fy", Number(record.param_std[1])},
                   {"cx", Number(record.param_std[2])},
                   {"cy", Number(record.param_std[3])},
                   {"distortion", distortion}};
  }
  json views = json::array();
  for (const ViewRecord& view : record.views) {
    views.push_back({{"name", JsonText(view.name)},
                     {"rms_px", Number(view.rms_px)},
                     {"corners", view.corners},
                     {"outliers", view.outliers},
                     {"rejected", view.rejected},
                     {"reason", JsonText(view.reason)}});
  }
  root["views"] = views;
  json warnings = json::array();
  for (const Warning& warning : record.warnings) {
    warnings.push_back({{"code", warning.code}, {"message", JsonText(warning.message)}});
  }
  root["warnings"] = warnings;
  if (record.quality) {
    root["coverage"] = CoverageJson(*record.quality);
    root["validity"] = ValidityJson(*record.quality);
  }
  return root.dump(2) + "\n";
}

std::string CameraToJson(const geometry::Camera& camera) {
  return CameraFields(camera).dump(2) + "\n";
}

absl::StatusOr<CalibrationRecord> ParseJson(std::string_view text) {
  const json root = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return Bad("not valid JSON");
  // value() and get<>() throw on a type mismatch in fields we did not check.
  try {
    return RecordFromJson(root);
  } catch (const json::exception& e) {
    return Bad(fmt::format("malformed calibration JSON: {}", e.what()));
  }
}

}  // namespace iris::calib
