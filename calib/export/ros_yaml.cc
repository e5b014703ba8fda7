// ROS camera_info YAML, as camera_calibration_parsers writes and reads it.
#include <fmt/format.h>

#include <cmath>
#include <string>
#include <vector>

#include "iris/calib/export.h"

namespace iris::calib {
namespace {

// A number every YAML reader takes as a float: YAML 1.1 (PyYAML, as rospy
// uses) needs a '.' in "1.0e-05" and would read "1e-05" as a string.
std::string YamlDouble(double value) {
  if (std::isnan(value)) return ".nan";
  if (std::isinf(value)) return value > 0 ? ".inf" : "-.inf";
  std::string text = fmt::format("{}", value);
  if (text.find('.') != std::string::npos) return text;
  const size_t exponent = text.find('e');
  if (exponent == std::string::npos) return text + ".0";
  text.insert(exponent, ".0");
  return text;
}

std::string YamlQuoted(std::string_view text) {
  std::string quoted = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      quoted += '\\';
      quoted += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      quoted += fmt::format("\\x{:02x}", int(c));
    } else {
      quoted += c;
    }
  }
  return quoted + "\"";
}

std::string Matrix(std::string_view key, int rows, int cols, const std::vector<double>& data) {
  std::string list;
  for (double value : data) list += (list.empty() ? "" : ", ") + YamlDouble(value);
  return fmt::format("{}:\n  rows: {}\n  cols: {}\n  data: [{}]\n", key, rows, cols, list);
}

}  // namespace

std::string_view RosDistortionModel(geometry::ModelId model) {
  return geometry::VisitModel(model, [](auto m) { return decltype(m)::kRosDistortionModel; });
}

std::string ToRosYaml(const CalibrationRecord& record) {
  const geometry::Camera& camera = record.camera;
  const auto p = camera.Params();
  const double fx = p[0], fy = p[1], cx = p[2], cy = p[3];
  std::vector<double> distortion(p.begin() + 4, p.end());
  if (distortion.empty()) distortion.assign(5, 0.0);  // plumb_bob has five terms
  std::string yaml = fmt::format("image_width: {}\nimage_height: {}\ncamera_name: {}\n",
                                 camera.width, camera.height, YamlQuoted(record.camera_name));
  yaml += Matrix("camera_matrix", 3, 3, {fx, 0, cx, 0, fy, cy, 0, 0, 1});
  yaml += fmt::format("distortion_model: {}\n", RosDistortionModel(camera.model));
  yaml += Matrix("distortion_coefficients", 1, int(distortion.size()), distortion);
  if (const auto& rectified = record.rectified) {
    yaml += Matrix("rectification_matrix", 3, 3,
                   std::vector<double>(rectified->rotation.begin(), rectified->rotation.end()));
    yaml += Matrix("projection_matrix", 3, 4,
                   std::vector<double>(rectified->projection.begin(), rectified->projection.end()));
  } else {
    yaml += Matrix("rectification_matrix", 3, 3, {1, 0, 0, 0, 1, 0, 0, 0, 1});
    yaml += Matrix("projection_matrix", 3, 4, {fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0});
  }
  return yaml;
}

}  // namespace iris::calib
