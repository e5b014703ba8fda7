// Calibration of a rig of cameras that see one planar target at the same
// instants: every camera's intrinsics, where each camera sits relative to
// camera 0 (`cam_from_rig`, camera 0's frame being the rig frame), and the
// board's pose at each instant, in one least-squares problem.
//
// The pipeline:
//   1. each camera alone (Calibrate, calibrate.h) on the views it sees;
//   2. the observation graph (cameras joined by the views they share); its
//      maximum spanning tree from camera 0, so that a camera that shares no
//      view with camera 0 is reached through the others. A camera the tree
//      cannot reach is an error naming it;
//   3. along the tree, each camera's pose relative to its parent: of the
//      per-view estimates cam_child_from_board * inverse(cam_parent_from_board)
//      over their shared views, the medoid (the one closest to all others);
//   4. each view's rig_from_board from the camera that saw most of its corners;
//   5. one Ceres problem over all intrinsics, all cam_from_rig (camera 0's
//      held at the identity) and all rig_from_board, Huber-robustified, with
//      the board poses eliminated (Schur), then the outlier rounds of
//      CalibrationOptions;
//   6. the covariance of the intrinsics and extrinsics, and the checks
//      (RigCalibrationResult::warnings).
//
// Example:
//   std::vector<RigCameraViews> cameras(2);
//   cameras[0] = {"left", geometry::ModelId::kRadTan5, 640, 480, left_views};
//   cameras[1] = {"right", geometry::ModelId::kRadTan5, 640, 480, right_views};
//   absl::StatusOr<RigCalibrationResult> rig = CalibrateRig(target, cameras, {});
//   if (!rig.ok()) return rig.status();
//   fmt::print("baseline {:.1f} +- {:.2f} mm\n", rig->cameras[1].baseline_m * 1e3,
//              rig->cameras[1].baseline_std_mm);
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/quality.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

namespace iris::calib {

// One camera's share of the rig's views.
struct RigCameraViews {
  std::string name;  // unique within the rig, e.g. "cam0"
  geometry::ModelId model = geometry::ModelId::kRadTan5;
  int width = 0;
  int height = 0;
  // One per view of the rig: views[v] of every camera were taken at the same
  // instant. A view where this camera did not find the target has no corners.
  std::vector<ViewObservations> views;
};

struct RigCalibrationOptions {
  // Robust loss, outlier rounds, iterations and covariance, for each camera
  // alone and for the joint solve; fixed_distortion for every camera (each
  // camera's model must have those indices). Its model is ignored (each
  // camera has its own), and so are initial_camera, fix_aspect_ratio and
  // fix_principal_point.
  CalibrationOptions solve;
  // A spanning-tree edge (two cameras) with fewer shared views than this is
  // warned of: the relative pose rests on too few instants.
  int min_shared_views = 3;
  // Camera 1's nominal distance from camera 0, metres; when given, a
  // calibrated baseline more than 5% and 3 sigma from it is warned of.
  std::optional<double> nominal_baseline_m;
  // A camera whose RMS in the joint solve exceeds its RMS alone by this
  // factor (and by 0.1 px) is warned of: its views disagree with one rig
  // pose (a loose mount, or frames of a moving board taken at different
  // instants).
  double disagreement_ratio = 1.5;
};

struct RigCameraResult {
  std::string name;
  geometry::Camera camera;
  // As CalibrationResult::param_std (fx fy cx cy then distortion), from the
  // joint solve; +infinity when undetermined.
  std::vector<double> param_std;
  geometry::Rigid3 cam_from_rig;  // identity for camera 0
  // Standard deviations of cam_from_rig: of its angle-axis components in
  // degrees, of its translation in millimetres. Zero for camera 0.
  std::array<double, 3> rotation_std_deg{};
  std::array<double, 3> translation_std_mm{};
  // Distance of this camera's centre from camera 0's, and its standard
  // deviation (from the translation's covariance).
  double baseline_m = 0;
  double baseline_std_mm = 0;
  double rms_px = 0;        // over its used corners in the joint solve
  double rms_alone_px = 0;  // of step 1, on the same views
  int corners_used = 0;
  int outliers = 0;
  int views_seen = 0;  // views in which it found the target
  int parent = -1;     // its parent in the spanning tree; -1 for camera 0
  // One per rig view, in input order: its pose (cam_from_rig *
  // rig_from_board), RMS and residuals; corners_used 0 where it saw nothing.
  std::vector<ViewResult> views;
};

struct RigCalibrationResult {
  std::vector<RigCameraResult> cameras;  // in input order; camera 0 is the rig frame
  // One per rig view, in input order: the board's pose in the rig frame,
  // nullopt where no camera could use the view.
  std::vector<std::optional<geometry::Rigid3>> rig_from_board;
  // shared_views[i][j]: views in which cameras i and j both found the target.
  std::vector<std::vector<int>> shared_views;
  double rms_px = 0;  // over every used corner of every camera
  int corners_used = 0;
  int outliers = 0;
  std::vector<Warning> warnings;  // codes: few_shared_views, baseline_off_nominal,
                                  // extrinsics_disagree
  int iterations = 0;
  double solve_seconds = 0;
};

// Calibrates the rig that took `cameras`' views of `target`.
//
// Errors:
// - InvalidArgument: fewer than 2 cameras, an empty or repeated name, views
//   counts that differ between cameras, a non-positive image size, options
//   out of range, Calibrate's (corner ids outside the target, ...). Messages
//   name the camera.
// - FailedPrecondition: a camera that found the target in fewer views than
//   its calibration needs, a camera that shares no view with the others
//   (the message names it and the cameras it is cut off from), views that fit
//   no rig (a camera's RMS in the rig 10 times its RMS alone, and 2 px more:
//   unsynchronised or misordered views), Calibrate's.
// - Internal: the solver failed.
//
// WARNING: frames of a moving board that were not taken at the same instant
// look like a loose mount: the views still solve, with a larger RMS (see
// disagreement_ratio). Synchronise the capture.
absl::StatusOr<RigCalibrationResult> CalibrateRig(const geometry::TargetSpec& target,
                                                  std::span<const RigCameraViews> cameras,
                                                  const RigCalibrationOptions& options);

}  // namespace iris::calib
