// The record built from a calibration, and the file-level load and write.
#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "iris/calib/export.h"

namespace iris::calib {

absl::StatusOr<std::string> ReadTextFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::Status(
        errno == ENOENT ? absl::StatusCode::kNotFound : absl::StatusCode::kInvalidArgument,
        fmt::format("cannot read {}: {}", path, std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

namespace {

absl::StatusOr<CalibrationRecord> Prefixed(const std::string& path,
                                           absl::StatusOr<CalibrationRecord> record) {
  if (record.ok()) return record;
  return absl::Status(record.status().code(),
                      fmt::format("{}: {}", path, std::string(record.status().message())));
}

}  // namespace

std::vector<std::string> ParameterNames(geometry::ModelId model) {
  std::vector<std::string> names = {"fx", "fy", "cx", "cy"};
  switch (geometry::NumParams(model) - 4) {
    case 4:  // kb4
      names.insert(names.end(), {"k1", "k2", "k3", "k4"});
      break;
    case 5:
      names.insert(names.end(), {"k1", "k2", "p1", "p2", "k3"});
      break;
    case 8:
      names.insert(names.end(), {"k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"});
      break;
    default:
      break;
  }
  return names;
}

CalibrationRecord MakeCalibrationRecord(const CalibrationResult& result,
                                        const QualityReport* quality) {
  CalibrationRecord record;
  record.camera = result.camera;
  record.param_std = result.param_std;
  record.rms_px = result.rms_px;
  for (const ViewResult& view : result.views) {
    ViewRecord& out = record.views.emplace_back();
    out.name = view.name;
    out.rms_px = view.rms_px;
    out.corners = view.corners_used;
    out.outliers = view.outliers;
    if (view.corners_used == 0) {
      out.rejected = true;
      out.reason = view.residuals.empty() ? "fewer than 4 usable corners, or collinear ones"
                                          : "fewer than 4 corners left after outlier rejection";
    }
  }
  if (quality != nullptr) {
    record.warnings = quality->warnings;
    record.quality = *quality;
  }
  return record;
}

absl::StatusOr<CalibrationRecord> LoadOpenCvYaml(const std::string& path) {
  absl::StatusOr<std::string> text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  return Prefixed(path, ParseOpenCvYaml(*text));
}

absl::StatusOr<CalibrationRecord> LoadJson(const std::string& path) {
  absl::StatusOr<std::string> text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  return Prefixed(path, ParseJson(*text));
}

absl::Status WriteOpenCvYaml(const CalibrationRecord& record, const std::string& path) {
  return WriteFileAtomically(path, ToOpenCvYaml(record));
}

absl::Status WriteRosYaml(const CalibrationRecord& record, const std::string& path) {
  return WriteFileAtomically(path, ToRosYaml(record));
}

absl::Status WriteJson(const CalibrationRecord& record, const std::string& path) {
  return WriteFileAtomically(path, ToJson(record));
}

}  // namespace iris::calib
