// Writing a rig calibration (rig.h) for people and other tools.
//
// - rig.json: {"cameras": [{"name", "model", "width", "height", "fx", "fy",
//   "cx", "cy", "distortion": [...], "std": {...}, "rms_px", "views": [...]
//   (as a single camera's calib.json), "camera_from_rig": {"rotation": [9,
//   row-major], "translation_m": [3]}, "camera_from_rig_std":
//   {"rotation_deg": [3], "translation_mm": [3]}, "baseline_m",
//   "baseline_std_mm", "parent"}], "rms_px", "calibration_time", "views":
//   [{"name", "seen_by": [camera names]}], "shared_views" (matrix),
//   "warnings": [{code, message}]}. Camera 0 defines the rig frame; camera
//   i's camera_from_rig is cam_i_from_cam0.
// - The stereo YAML of OpenCV's stereo sample, for the first two cameras
//   (cv::FileStorage): image_width, image_height, M1 D1 M2 D2 R T E F R1 R2
//   P1 P2 Q (x2 = R x1 + T), rms_px.
// - Kalibr's camchain.yaml: cam0, cam1, ... each with camera_model pinhole,
//   distortion_model (radtan, equidistant or none), distortion_coeffs,
//   intrinsics [fx fy cx cy], resolution [w h], and from cam1 on T_cn_cnm1
//   (4x4, this camera from the previous one). Kalibr's radtan has k1 k2 p1
//   p2: a radtan5 camera's k3 is left out, with a comment saying so when it
//   is not 0 (calibrate with k3 fixed for a faithful file).
// - ROS camera_info per camera: ToRosYaml of RigRecord::cameras, which hold
//   the rectification of the first two cameras when it was computed.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/export.h"
#include "iris/calib/rig.h"
#include "iris/calib/stereo.h"

namespace iris::calib {

struct RigRecord {
  RigCalibrationResult rig;
  // One per camera, as a single camera's record (camera_name its name), its
  // views rejected where it did not find the target (with the reason given
  // to MakeRigRecord) or the solver could not use them.
  std::vector<CalibrationRecord> cameras;
  std::string calibration_time;  // free text; the CLI writes ISO 8601 UTC
  // Of cameras 0 and 1, when computed (then cameras[0..1].rectified are set).
  std::optional<StereoRectification> rectification;
};

// `not_found[c][v]`: why camera c did not find the target in view v (empty
// where it did); may be empty as a whole. `rectification`: of cameras 0 and 1.
RigRecord MakeRigRecord(const RigCalibrationResult& rig,
                        const std::vector<std::vector<std::string>>& not_found,
                        std::optional<StereoRectification> rectification);

std::string RigToJson(const RigRecord& record);
// FailedPrecondition without a rectification (it needs two perspective or
// two fisheye cameras, RectifyStereo).
absl::StatusOr<std::string> ToStereoOpenCvYaml(const RigRecord& record);
// InvalidArgument for a camera Kalibr has no model for (radtan8).
absl::StatusOr<std::string> ToKalibrCamchain(const RigRecord& record);

// rig.json read back: each camera's name, lens, param_std and cam_from_rig
// (the rest of RigCalibrationResult is left empty). InvalidArgument, naming
// the camera and field, for malformed JSON, fewer than 2 cameras, a repeated
// name, or a camera_from_rig that is not a rotation and a translation.
absl::StatusOr<RigCalibrationResult> ParseRigJson(std::string_view text);
absl::StatusOr<RigCalibrationResult> LoadRigJson(const std::string& path);

}  // namespace iris::calib
