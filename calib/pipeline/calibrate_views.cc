#include "iris/calib/calibrate_views.h"

#include <fmt/format.h>

#include <utility>

#include "absl/status/status.h"

namespace iris::calib {
namespace {

absl::Status TooFewViews(std::span<const CalibrationView> views, size_t found, size_t needed) {
  std::string reasons;
  for (const CalibrationView& view : views) {
    if (!view.found) reasons += fmt::format("\n  {}: {}", view.observations.name, view.reason);
  }
  return absl::FailedPreconditionError(
      fmt::format("too few usable views: the target was found in {} of {} image(s), at least {} "
                  "needed{}",
                  found, views.size(), needed, reasons));
}

// Calibrate with the one model, or ChooseModel among several.
absl::Status Solve(const geometry::TargetSpec& target, int width, int height,
                   std::span<const geometry::ModelId> models, const CalibrationOptions& options,
                   const ModelChoiceOptions& choice_options, ViewsCalibration* out) {
  if (models.size() == 1) {
    CalibrationOptions model_options = options;
    model_options.model = models.front();
    absl::StatusOr<CalibrationResult> result =
        Calibrate(target, out->solved_views, width, height, model_options);
    if (!result.ok()) return result.status();
    out->result = *std::move(result);
    return absl::OkStatus();
  }
  absl::StatusOr<ModelChoice> choice =
      ChooseModel(target, out->solved_views, width, height, models, options, choice_options);
  if (!choice.ok()) return choice.status();
  out->result = choice->result();
  out->model_choice = *std::move(choice);
  return absl::OkStatus();
}

// The solver's records of the found views, with the rejected views between
// them where they were offered.
std::vector<ViewRecord> RecordAllViews(std::span<const CalibrationView> views,
                                       std::vector<ViewRecord> solved) {
  std::vector<ViewRecord> all;
  all.reserve(views.size());
  size_t next_solved = 0;
  for (const CalibrationView& view : views) {
    if (view.found) {
      all.push_back(std::move(solved[next_solved++]));
    } else {
      all.push_back({.name = view.observations.name, .rejected = true, .reason = view.reason});
    }
  }
  return all;
}

}  // namespace

CalibrationView CalibrationView::Found(ViewObservations observations) {
  CalibrationView view;
  view.observations = std::move(observations);
  view.found = true;
  return view;
}

CalibrationView CalibrationView::Rejected(std::string name, std::string reason) {
  CalibrationView view;
  view.observations.name = std::move(name);
  view.reason = std::move(reason);
  return view;
}

absl::StatusOr<ViewsCalibration> CalibrateViews(
    const geometry::TargetSpec& target, std::span<const CalibrationView> views, int width,
    int height, std::span<const geometry::ModelId> models, const CalibrationOptions& options,
    const QualityOptions& quality_options, const ModelChoiceOptions& choice_options) {
  if (models.empty()) {
    return absl::InvalidArgumentError("CalibrateViews: no models to calibrate");
  }
  ViewsCalibration out;
  for (const CalibrationView& view : views) {
    if (view.found) out.solved_views.push_back(view.observations);
  }
  const size_t needed = options.fix_principal_point ? 1 : 2;
  if (out.solved_views.size() < needed) return TooFewViews(views, out.solved_views.size(), needed);

  if (absl::Status solved = Solve(target, width, height, models, options, choice_options, &out);
      !solved.ok()) {
    return solved;
  }
  absl::StatusOr<QualityReport> quality =
      AssessCalibration(target, out.solved_views, out.result, quality_options);
  if (!quality.ok()) return quality.status();
  out.quality = *std::move(quality);
  out.record = MakeCalibrationRecord(out.result, &out.quality);
  out.record.views = RecordAllViews(views, std::move(out.record.views));
  return out;
}

}  // namespace iris::calib
