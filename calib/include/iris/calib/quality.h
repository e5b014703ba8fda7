// How far a calibration can be trusted: sanity checks with explanations,
// how well the views cover the image and the range of poses, the part of the
// image the data support, and whether the lens model stays sensible there.
//
// Frames and units as in calibrate.h: pixels with (0,0) the centre of the
// top-left pixel (the image spans [-0.5, w-0.5] x [-0.5, h-0.5]), metres,
// angles in degrees only in fields named `*_deg`.
//
// Example:
//   absl::StatusOr<CalibrationResult> result = Calibrate(target, views, w, h, options);
//   absl::StatusOr<QualityReport> quality = AssessCalibration(target, views, *result);
//   for (const Warning& warning : quality->warnings)
//     fmt::print("{}: {}\n", warning.code, warning.message);
//
// WARNING: the checks look at geometry and residuals; none of them can tell
// a well-fitting wrong model (see calibrate.h) from a right one beyond the
// supported region. Treat distortion outside `SupportedRegion` as a guess.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"

namespace iris::calib {

// A finding a person should act on. `code` is stable (for scripts and
// tests), `message` says what was seen, with the value, and what to do.
//
// Codes:
//   few_views                  fewer used views than QualityOptions::min_views
//   undetermined               some free parameter has an infinite std
//   principal_point_off_centre cx or cy farther than max_principal_offset of
//                              the image size from the centre
//   aspect_ratio               fx / fy farther from 1 than max_aspect_deviation
//   implausible_fov            horizontal field of view outside
//                              [min_hfov_deg, max_hfov_deg] (upper bound not
//                              applied to kb4)
//   poor_coverage              fewer than min_covered_fraction of the grid
//                              cells hold a corner
//   corners_extrapolated       the data reach less than min_radius_fraction
//                              of the way from the principal point to the
//                              farthest image corner
//   little_tilt_variety        the board normals span less than
//                              min_tilt_spread_deg (focal length poorly
//                              determined)
//   view_rms_high              one view's RMS exceeds max_view_rms_ratio
//                              times the median view RMS (one per view)
//   distortion_not_monotonic   the radial mapping folds back inside the image
struct Warning {
  std::string code;
  std::string message;
};

struct QualityOptions {
  int grid_cols = 8;  // coverage grid over the image
  int grid_rows = 6;
  int min_views = 8;
  double max_principal_offset = 0.10;  // fraction of width (cx) / height (cy)
  double max_aspect_deviation = 0.05;  // |fx / fy - 1|
  double min_hfov_deg = 5;
  double max_hfov_deg = 170;
  double min_covered_fraction = 0.5;
  double min_radius_fraction = 0.7;
  double min_tilt_spread_deg = 15;
  double max_view_rms_ratio = 3;
  int distance_bins = 8;
};

// Corner counts over a grid of equal cells. Cell (row r, col c) covers
// x in [c, c+1) * width / cols - 0.5, y likewise with rows.
struct CoverageGrid {
  int cols = 0;
  int rows = 0;
  std::vector<int> counts;      // rows * cols, row-major
  double covered_fraction = 0;  // cells holding at least one corner

  int Count(int row, int col) const { return counts[size_t(row * cols + col)]; }
};

// Equal-width bins over [lo, hi]; a value equal to hi falls in the last bin.
struct Histogram {
  double lo = 0;
  double hi = 0;
  std::vector<int> counts;

  double BinWidth() const { return counts.empty() ? 0 : (hi - lo) / double(counts.size()); }
};

struct PoseCoverage {
  Histogram tilt_deg;    // board normal vs optical axis: 9 bins of 10 degrees over [0, 90]
  Histogram distance_m;  // camera centre to board centre, QualityOptions::distance_bins bins
  // Largest angle between the board normals of two used views: near 0 when
  // every board is parallel to every other (then Zhang's method, and the
  // focal length, are poorly determined).
  double tilt_spread_deg = 0;
};

// Where the data are: the convex hull of the used corners.
struct SupportedRegion {
  // Pixels, in order around the hull with a positive shoelace area in (x, y)
  // (clockwise on screen, where y points down).
  std::vector<Eigen::Vector2d> hull;
  double area_fraction = 0;     // hull area / image area
  double max_radius_px = 0;     // farthest used corner from the principal point
  double corner_radius_px = 0;  // farthest image corner from the principal point

  // True inside or on the hull (false when the hull has fewer than 3 points).
  bool Contains(const Eigen::Vector2d& pixel) const;
};

// The radial mapping sampled along rays from the principal point towards
// the four image corners, by field angle from 0 to 89.5 degrees, up to where
// the projected point leaves the image.
struct MonotonicityCheck {
  bool monotonic = true;
  // Where the mapping first turns back (its radius stops growing): distance
  // of the fold from the principal point in pixels, and its field angle.
  // NaN when monotonic.
  double fold_radius_px = std::numeric_limits<double>::quiet_NaN();
  double fold_angle_deg = std::numeric_limits<double>::quiet_NaN();
};

struct QualityReport {
  int views_used = 0;  // views with corners_used > 0
  CoverageGrid coverage;
  PoseCoverage poses;
  SupportedRegion region;
  MonotonicityCheck distortion;
  double hfov_deg = 0;  // horizontal field of view through the image's mid row
  std::vector<Warning> warnings;
};

// Assesses `result`, the output of Calibrate(target, views, ...). The image
// size is result.camera's. Only corners the solver used (views with
// corners_used > 0, outliers excluded) count as data.
//
// Errors: InvalidArgument when `views` and `result` do not match (another
// number of views, or a used view with another number of corners), or an
// option is out of range (grid or bin counts < 1).
absl::StatusOr<QualityReport> AssessCalibration(const geometry::TargetSpec& target,
                                                std::span<const ViewObservations> views,
                                                const CalibrationResult& result,
                                                const QualityOptions& options = {});

// The supported region of `corners` (pixels) for `camera` (its image size
// and principal point).
SupportedRegion SupportedRegionOf(std::span<const Eigen::Vector2d> corners,
                                  const geometry::Camera& camera);

MonotonicityCheck CheckRadialMonotonicity(const geometry::Camera& camera);

// How far apart two cameras' pixel mappings are: for pixels on a grid over
// the image, the ray through the pixel by one camera is projected by the
// other (a's inverse and b's projection; b's inverse and a's projection where
// a cannot be inverted). Pixels, split by whether the pixel lies in `region`.
struct ModelDifference {
  double inside_rms_px = 0;
  double inside_max_px = 0;
  double outside_rms_px = 0;  // 0 when the region covers every sample
  double outside_max_px = 0;
  double image_corners_max_px = 0;  // at the centres of the four corner pixels
  int samples_inside = 0;
  int samples_outside = 0;
  // Samples where neither camera could be inverted: left out of the figures
  // above, except that an image corner among them makes image_corners_max_px
  // infinite.
  int not_invertible = 0;
};

// Errors: InvalidArgument when the cameras' image sizes differ.
absl::StatusOr<ModelDifference> CompareModels(const geometry::Camera& a, const geometry::Camera& b,
                                              const SupportedRegion& region);

// Choosing between lens models of increasing richness.
struct ModelChoiceOptions {
  // A richer model must cut the RMS by at least this fraction to be chosen.
  double min_rms_gain = 0.05;
  // ... and must not wander off the simpler one at image corners outside
  // the supported region: it is rejected when they differ there by more
  // than max_extrapolation_px and by more than max_extrapolation_ratio times
  // their RMS difference inside the region (a simpler model that is simply
  // wrong differs inside as well).
  double max_extrapolation_px = 10;
  double max_extrapolation_ratio = 10;
};

struct ModelCandidate {
  geometry::ModelId model = geometry::ModelId::kPinhole;
  absl::Status status;       // why Calibrate failed; OK otherwise
  CalibrationResult result;  // valid when status.ok()
  MonotonicityCheck monotonicity;
};

struct ModelChoice {
  std::vector<ModelCandidate> candidates;  // in the order of `models`
  size_t chosen = 0;                       // index into candidates
  // One sentence per richer candidate: why it was chosen or not.
  std::string reason;

  const CalibrationResult& result() const { return candidates[chosen].result; }
};

// Calibrates every model of `models`, simplest first (e.g. radtan5 then
// radtan8), with `options` (its `model` replaced), and keeps the simplest
// one that no richer one beats. A richer model wins when it cuts the RMS by
// min_rms_gain, its distortion is monotonic over the image, and it does not
// extrapolate wildly at the image corners (see ModelChoiceOptions).
//
// WARNING: options.fixed_distortion is passed to every model as is; the
// radtan5 indices (k1 k2 p1 p2 k3 = 0..4) mean the same in radtan8, but not
// in kb4.
//
// Errors: InvalidArgument for an empty `models`; the first candidate's error
// when no model could be calibrated.
absl::StatusOr<ModelChoice> ChooseModel(const geometry::TargetSpec& target,
                                        std::span<const ViewObservations> views, int width,
                                        int height, std::span<const geometry::ModelId> models,
                                        const CalibrationOptions& options,
                                        const ModelChoiceOptions& choice_options = {});

}  // namespace iris::calib
