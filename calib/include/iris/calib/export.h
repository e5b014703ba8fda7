// Writing a calibration for other tools, and reading it back.
//
// Three formats:
// - calib.yaml, the file OpenCV's calibration sample writes and
//   cv::FileStorage reads: calibration_time, image_width, image_height,
//   camera_matrix (3x3 opencv-matrix), distortion_coefficients (1xN
//   opencv-matrix: k1 k2 p1 p2 k3 for radtan5, + k4 k5 k6 for radtan8, the
//   4 fisheye terms for kb4, 5 zeros for pinhole), avg_reprojection_error;
//   plus distortion_model (our name, e.g. radtan5), parameter_names and
//   parameter_std (1xN opencv-matrix, same order: fx fy cx cy then the
//   distortion terms).
// - ROS camera_info YAML (camera_calibration_parsers): image_width,
//   image_height, camera_name, camera_matrix, distortion_model (plumb_bob for
//   pinhole and radtan5, rational_polynomial for radtan8, equidistant for
//   kb4), distortion_coefficients, rectification_matrix and
//   projection_matrix (the identity and [K | 0] for a monocular camera; a
//   stereo pair's R1 and P1, or R2 and P2, when the record has them).
// - JSON with everything: model, width, height, fx, fy, cx, cy, distortion
//   (a superset of the sim's camera.json), rms_px, std {fx fy cx cy
//   distortion[]} (null for an infinite std), calibration_time, camera_name,
//   views [{name, rms_px, corners, outliers, rejected, reason}], warnings
//   [{code, message}], and when a quality report is present coverage
//   {views_used, grid {cols, rows, counts (rows of counts)},
//   covered_fraction, tilt_deg and distance_m (histograms {lo, hi, counts}),
//   tilt_spread_deg} and validity {hull [[x, y]], area_fraction,
//   max_radius_px, corner_radius_px, monotonic, fold_radius_px,
//   fold_angle_deg (null when monotonic), hfov_deg}.
//
// Writes are atomic: a temporary file in the destination's folder, fsync,
// then rename over the destination; a reader sees the old file or the new
// one, never half of one.
#pragma once

#include <array>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/quality.h"
#include "iris/geometry/camera_models.h"

namespace iris::calib {

// One image of a calibration run, used or not.
struct ViewRecord {
  std::string name;
  double rms_px = std::numeric_limits<double>::quiet_NaN();  // NaN when not used
  int corners = 0;                                           // corners used by the solver
  int outliers = 0;                                          // corners it rejected
  bool rejected = false;
  std::string reason;  // why it was rejected
};

// Everything the exports hold.
struct CalibrationRecord {
  geometry::Camera camera;
  // As CalibrationResult::param_std (fx fy cx cy then distortion); may be
  // empty (unknown).
  std::vector<double> param_std;
  double rms_px = std::numeric_limits<double>::quiet_NaN();
  std::string calibration_time;  // free text; the CLI writes ISO 8601 UTC
  std::string camera_name = "camera";
  std::vector<ViewRecord> views;
  std::vector<Warning> warnings;
  std::optional<QualityReport> quality;  // JSON only; not read back
  // A rectified camera of a stereo pair (stereo.h), for the ROS file's
  // rectification_matrix and projection_matrix (row-major); unset, the ROS
  // file has the identity and [K | 0]. Not read back.
  struct Rectified {
    std::array<double, 9> rotation;
    std::array<double, 12> projection;
  };
  std::optional<Rectified> rectified;
};

// "fx" "fy" "cx" "cy" then the model's distortion terms as OpenCV names them
// (k1 k2 p1 p2 k3 k4 k5 k6; kb4: k1 k2 k3 k4): NumParams(model) names.
std::vector<std::string> ParameterNames(geometry::ModelId model);

// The record of a Calibrate result: its views in order (those the solver
// could not use marked rejected with the reason), and the quality report's
// warnings when one is given.
CalibrationRecord MakeCalibrationRecord(const CalibrationResult& result,
                                        const QualityReport* quality = nullptr);

// ROS's name of the model's distortion in camera_info (and Foxglove's):
// plumb_bob (pinhole, radtan5), rational_polynomial (radtan8), equidistant
// (kb4).
std::string_view RosDistortionModel(geometry::ModelId model);

// The text of each format.
std::string ToOpenCvYaml(const CalibrationRecord& record);
std::string ToRosYaml(const CalibrationRecord& record);
std::string ToJson(const CalibrationRecord& record);
// The camera alone: the JSON export's leading fields (model, width, height,
// fx, fy, cx, cy, distortion), as `iris grab` writes a simulated camera's
// truth to camera.json.
std::string CameraToJson(const geometry::Camera& camera);

// Back from calib.yaml (ours, or OpenCV's sample's: without
// distortion_model, 4 or 5 terms are radtan5 and 8 are radtan8) and from our
// JSON. The yaml gives camera, param_std (when present), rms_px and
// calibration_time; the JSON also camera_name, views and warnings.
// Errors: InvalidArgument naming the missing or bad key (a skewed or
// non-3x3 camera matrix, a wrong number of terms for the model, ...).
absl::StatusOr<CalibrationRecord> ParseOpenCvYaml(std::string_view text);
absl::StatusOr<CalibrationRecord> ParseJson(std::string_view text);

// The same from and to files. Load: NotFound for a missing file, and parse
// errors prefixed with the path. Write: the error names the path and the
// system's reason.
absl::StatusOr<CalibrationRecord> LoadOpenCvYaml(const std::string& path);
absl::StatusOr<CalibrationRecord> LoadJson(const std::string& path);
absl::Status WriteOpenCvYaml(const CalibrationRecord& record, const std::string& path);
absl::Status WriteRosYaml(const CalibrationRecord& record, const std::string& path);
absl::Status WriteJson(const CalibrationRecord& record, const std::string& path);

// The whole of a file; NotFound when it does not exist, InvalidArgument when
// it cannot be read (the message names the path and the reason).
absl::StatusOr<std::string> ReadTextFile(const std::string& path);

// Replaces `path` by `contents` atomically (see above). The folder must
// exist.
absl::Status WriteFileAtomically(const std::string& path, std::string_view contents);

}  // namespace iris::calib
