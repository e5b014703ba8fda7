// Views in, calibration out: the one pipeline from a camera's views of a
// target (the target found in some, with its corners; not in others, with
// the reason) to the solution, its quality report and the record the
// exports and the store keep. `iris calibrate`, the live calibration session
// and any later caller (e.g. one camera of a rig) go through it, so that they
// solve, assess and record alike.
//
// The pipeline:
//   1. the views found are counted: fewer than 2 (1 with
//      fix_principal_point) is an error naming the counts and the reasons of
//      the views not found;
//   2. one model: Calibrate (calibrate.h); several: ChooseModel (quality.h),
//      simplest first, keeps the simplest that no richer one beats;
//   3. AssessCalibration of the solution over the views found;
//   4. the record (export.h): every input view, in input order, those not
//      found marked rejected with their reason, those the solver could not
//      use marked rejected as MakeCalibrationRecord says; the quality
//      report's warnings. calibration_time and camera_name are left at their
//      defaults for the caller.
//
// Detection is the caller's (a folder reads files, a session frames), and
// so is what to show while it runs.
//
// Example:
//   std::vector<CalibrationView> views;
//   for (const Image& image : images) {
//     absl::StatusOr<TargetDetection> found = DetectTarget(target, image.grey);
//     views.push_back(found.ok() ? CalibrationView::Found({image.name, found->corners})
//                                : CalibrationView::Rejected(
//                                      image.name, std::string(found.status().message())));
//   }
//   const std::vector<geometry::ModelId> models = {geometry::ModelId::kRadTan5,
//                                                  geometry::ModelId::kRadTan8};
//   absl::StatusOr<ViewsCalibration> calibration =
//       CalibrateViews(target, views, 1280, 960, models, CalibrationOptions{});
//   if (!calibration.ok()) return calibration.status();
//   fmt::print("{}: rms {:.3f} px ({})\n", geometry::ModelName(calibration->result.camera.model),
//              calibration->result.rms_px, calibration->model_choice->reason);
//   calibration->record.camera_name = "front";
//   absl::Status written = WriteJson(calibration->record, "calib.json");
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/export.h"
#include "iris/calib/quality.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"

namespace iris::calib {

// One view offered to the calibration: the target found in it, or not.
struct CalibrationView {
  ViewObservations observations;  // its name always; its corners when found
  bool found = false;
  std::string reason;  // why not, when not found

  static CalibrationView Found(ViewObservations observations);
  static CalibrationView Rejected(std::string name, std::string reason);
};

// Everything one calibration gives.
struct ViewsCalibration {
  // The views found, in input order: what `result` and `quality` describe
  // (result.views[i] is solved_views[i]).
  std::vector<ViewObservations> solved_views;
  CalibrationResult result;
  QualityReport quality;
  CalibrationRecord record;  // one ViewRecord per input view, in input order
  // With several models: every candidate and why the chosen one won
  // (model_choice->result() is `result`). nullopt with one model.
  std::optional<ModelChoice> model_choice;
};

// Calibrates the camera that took `views` of `target` in images of `width`
// x `height` pixels, with each of `models` in turn (`options.model` is
// replaced by it; one model: that one; several, simplest first: the choice
// of ChooseModel with `choice_options`), and assesses the result with
// `quality_options`.
//
// Errors:
// - InvalidArgument: an empty `models`; Calibrate's and AssessCalibration's
//   (a corner id outside the target, a non-positive image size, options out
//   of range, ...).
// - FailedPrecondition: fewer views found than the solve needs (the message
//   names the counts and lists each view not found with its reason); views
//   that do not determine the intrinsics (Calibrate's).
// - Internal: the solver failed.
//
// WARNING: the record names rejected views by CalibrationView's name and
// says nothing of views never offered: a caller that skips a view (e.g. a
// session's duplicate frames) and wants it on record must offer it as
// Rejected.
absl::StatusOr<ViewsCalibration> CalibrateViews(
    const geometry::TargetSpec& target, std::span<const CalibrationView> views, int width,
    int height, std::span<const geometry::ModelId> models, const CalibrationOptions& options,
    const QualityOptions& quality_options = {}, const ModelChoiceOptions& choice_options = {});

}  // namespace iris::calib
