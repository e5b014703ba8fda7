#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "iris/calib/quality.h"
#include "used_corners.h"

namespace iris::calib {

absl::StatusOr<ModelChoice> ChooseModel(const geometry::TargetSpec& target,
                                        std::span<const ViewObservations> views, int width,
                                        int height, std::span<const geometry::ModelId> models,
                                        const CalibrationOptions& options,
                                        const ModelChoiceOptions& choice_options) {
  if (models.empty()) return absl::InvalidArgumentError("ChooseModel: no models to choose from");
  ModelChoice choice;
  std::optional<size_t> chosen;
  std::vector<std::string> reasons;
  for (geometry::ModelId model : models) {
    ModelCandidate& candidate = choice.candidates.emplace_back();
    candidate.model = model;
    CalibrationOptions model_options = options;
    model_options.model = model;
    absl::StatusOr<CalibrationResult> result =
        Calibrate(target, views, width, height, model_options);
    const std::string_view name = geometry::ModelName(model);
    if (!result.ok()) {
      candidate.status = result.status();
      reasons.push_back(fmt::format("{} failed: {}", name, std::string(result.status().message())));
      continue;
    }
    candidate.result = *std::move(result);
    candidate.monotonicity = CheckRadialMonotonicity(candidate.result.camera);
    const size_t index = choice.candidates.size() - 1;
    if (!chosen) {
      chosen = index;
      continue;
    }
    const ModelCandidate& simpler = choice.candidates[*chosen];
    const std::string_view simpler_name = geometry::ModelName(simpler.model);
    const double old_rms = simpler.result.rms_px, new_rms = candidate.result.rms_px;
    const double gain = old_rms > 0 ? (old_rms - new_rms) / old_rms : 0;
    if (gain < choice_options.min_rms_gain) {
      reasons.push_back(fmt::format(
          "{} cuts the RMS by only {:.1f}% ({:.4f} -> {:.4f} px; {:.0f}% needed): {} kept", name,
          100 * gain, old_rms, new_rms, 100 * choice_options.min_rms_gain, simpler_name));
      continue;
    }
    if (!candidate.monotonicity.monotonic) {
      reasons.push_back(fmt::format(
          "{} cuts the RMS by {:.1f}% but its distortion folds back {:.0f} px from the principal "
          "point, inside the image: {} kept",
          name, 100 * gain, candidate.monotonicity.fold_radius_px, simpler_name));
      continue;
    }
    absl::StatusOr<std::vector<Eigen::Vector2d>> corners =
        internal::UsedCorners(views, candidate.result);
    if (!corners.ok()) return corners.status();
    const SupportedRegion region = SupportedRegionOf(*corners, candidate.result.camera);
    absl::StatusOr<ModelDifference> difference =
        CompareModels(simpler.result.camera, candidate.result.camera, region);
    if (!difference.ok()) return difference.status();
    // Image corners inside the data are fitted, not extrapolated.
    const double w = width, h = height;
    bool corners_outside = false;
    for (const Eigen::Vector2d& corner :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(w - 1, 0), Eigen::Vector2d(w - 1, h - 1),
          Eigen::Vector2d(0, h - 1)}) {
      corners_outside |= !region.Contains(corner);
    }
    if (corners_outside && difference->image_corners_max_px > choice_options.max_extrapolation_px &&
        difference->image_corners_max_px >
            choice_options.max_extrapolation_ratio * difference->inside_rms_px) {
      reasons.push_back(fmt::format(
          "{} cuts the RMS by {:.1f}% but differs from {} by {:.1f} px at the image corners, "
          "outside the data, where they agree to {:.2f} px RMS: it extrapolates; {} kept",
          name, 100 * gain, simpler_name, difference->image_corners_max_px,
          difference->inside_rms_px, simpler_name));
      continue;
    }
    reasons.push_back(fmt::format(
        "{} cuts the RMS by {:.1f}% ({:.4f} -> {:.4f} px), stays monotonic and within {:.1f} px "
        "of {} at the image corners: {} chosen",
        name, 100 * gain, old_rms, new_rms, difference->image_corners_max_px, simpler_name, name));
    chosen = index;
  }
  if (!chosen) return choice.candidates.front().status;
  choice.chosen = *chosen;
  for (const std::string& reason : reasons) {
    choice.reason += (choice.reason.empty() ? "" : "; ") + reason;
  }
  if (choice.reason.empty()) {
    choice.reason = fmt::format("{} is the only model tried",
                                geometry::ModelName(choice.candidates[*chosen].model));
  }
  return choice;
}

}  // namespace iris::calib
