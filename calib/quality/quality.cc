#include "iris/calib/quality.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "absl/status/status.h"
#include "used_corners.h"

namespace iris::calib {
namespace {

constexpr double kRadToDeg = 180 / std::numbers::pi;

// A value into [lo, hi] bins; values outside are clamped into the end bins.
void AddToHistogram(double value, Histogram* histogram) {
  const int bins = int(histogram->counts.size());
  const double width = histogram->BinWidth();
  int bin = width > 0 ? int(std::floor((value - histogram->lo) / width)) : 0;
  bin = std::clamp(bin, 0, bins - 1);
  ++histogram->counts[size_t(bin)];
}

CoverageGrid CoverageOf(std::span<const Eigen::Vector2d> corners, const geometry::Camera& camera,
                        const QualityOptions& options) {
  CoverageGrid grid;
  grid.cols = options.grid_cols;
  grid.rows = options.grid_rows;
  grid.counts.assign(size_t(grid.cols * grid.rows), 0);
  for (const Eigen::Vector2d& pixel : corners) {
    const int col = int(std::floor((pixel.x() + 0.5) * grid.cols / camera.width));
    const int row = int(std::floor((pixel.y() + 0.5) * grid.rows / camera.height));
    if (col < 0 || col >= grid.cols || row < 0 || row >= grid.rows) continue;  // off the image
    ++grid.counts[size_t(row * grid.cols + col)];
  }
  const auto covered =
      std::count_if(grid.counts.begin(), grid.counts.end(), [](int count) { return count > 0; });
  grid.covered_fraction = double(covered) / double(grid.counts.size());
  return grid;
}

PoseCoverage PosesOf(const geometry::TargetSpec& target, const CalibrationResult& result,
                     const QualityOptions& options) {
  PoseCoverage poses;
  poses.tilt_deg = {0, 90, std::vector<int>(9, 0)};
  const std::array<double, 4> extent = target.PatternExtent();
  const std::array<double, 3> centre_in_board{(extent[0] + extent[2]) / 2,
                                              (extent[1] + extent[3]) / 2, 0};
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> distances;
  for (const ViewResult& view : result.views) {
    if (view.corners_used == 0) continue;
    const auto& r = view.cam_from_board.rotation;
    // The board's z axis in the camera frame: the third column.
    const Eigen::Vector3d normal(r[2], r[5], r[8]);
    normals.push_back(normal);
    AddToHistogram(std::acos(std::clamp(std::abs(normal.z()), 0.0, 1.0)) * kRadToDeg,
                   &poses.tilt_deg);
    const std::array<double, 3> centre = view.cam_from_board.Apply(centre_in_board);
    distances.push_back(std::hypot(centre[0], centre[1], centre[2]));
  }
  for (size_t i = 0; i < normals.size(); ++i) {
    for (size_t j = i + 1; j < normals.size(); ++j) {
      const double cosine = std::clamp(normals[i].dot(normals[j]), -1.0, 1.0);
      poses.tilt_spread_deg = std::max(poses.tilt_spread_deg, std::acos(cosine) * kRadToDeg);
    }
  }
  poses.distance_m.counts.assign(size_t(options.distance_bins), 0);
  if (!distances.empty()) {
    const auto [lo, hi] = std::minmax_element(distances.begin(), distances.end());
    poses.distance_m.lo = *lo;
    poses.distance_m.hi = *hi;
    for (double distance : distances) AddToHistogram(distance, &poses.distance_m);
  }
  return poses;
}

// Angle between the rays through the middle of the left and right image
// edges; the pinhole's angle where the lens cannot be inverted there.
double HorizontalFovDeg(const geometry::Camera& camera) {
  const double cy = camera.params[3];
  const auto left = camera.CamFromImg({-0.5, cy});
  const auto right = camera.CamFromImg({camera.width - 0.5, cy});
  if (left && right) {
    const Eigen::Vector3d a((*left)[0], (*left)[1], 1), b((*right)[0], (*right)[1], 1);
    return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * kRadToDeg;
  }
  const double fx = camera.params[0], cx = camera.params[2];
  return (std::atan((cx + 0.5) / fx) + std::atan((camera.width - 0.5 - cx) / fx)) * kRadToDeg;
}

double Median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto middle = values.begin() + std::ptrdiff_t(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  if (values.size() % 2 == 1) return *middle;
  return (*middle + *std::max_element(values.begin(), middle)) / 2;
}

void AddWarnings(const CalibrationResult& result, const QualityOptions& options,
                 QualityReport* report) {
  auto warn = [&](std::string code, std::string message) {
    report->warnings.push_back({std::move(code), std::move(message)});
  };
  const geometry::Camera& camera = result.camera;
  const double fx = camera.params[0], fy = camera.params[1];
  const double cx = camera.params[2], cy = camera.params[3];
  const double w = camera.width, h = camera.height;

  if (report->views_used < options.min_views) {
    warn("few_views",
         fmt::format("only {} view(s) used (at least {} recommended): the intrinsics rest on few "
                     "board poses; add views at varied tilts and positions",
                     report->views_used, options.min_views));
  }
  if (std::any_of(result.param_std.begin(), result.param_std.end(),
                  [](double s) { return std::isinf(s); })) {
    warn("undetermined",
         "the views do not determine every free parameter (infinite std): tilt the board about "
         "varied axes, or fix the parameters the data cannot reach");
  }
  const double dx = cx - (w - 1) / 2, dy = cy - (h - 1) / 2;
  if (std::abs(dx) > options.max_principal_offset * w ||
      std::abs(dy) > options.max_principal_offset * h) {
    warn("principal_point_off_centre",
         fmt::format("principal point ({:.1f}, {:.1f}) is {:.1f}, {:.1f} px from the image centre "
                     "(more than {:.0f}% of {}x{}): unusual for a real lens; suspect too few or "
                     "too similar views, or try --fix-principal-point",
                     cx, cy, dx, dy, 100 * options.max_principal_offset, camera.width,
                     camera.height));
  }
  if (std::abs(fx / fy - 1) > options.max_aspect_deviation) {
    warn("aspect_ratio",
         fmt::format("fx / fy = {:.3f} (fx {:.1f}, fy {:.1f}) is more than {:.0f}% from 1: square "
                     "pixels are the norm; check the target's spacing or try --fix-aspect-ratio",
                     fx / fy, fx, fy, 100 * options.max_aspect_deviation));
  }
  const bool fisheye = camera.model == geometry::ModelId::kKannalaBrandt4;
  if (report->hfov_deg < options.min_hfov_deg ||
      (!fisheye && report->hfov_deg > options.max_hfov_deg)) {
    warn("implausible_fov",
         fmt::format("horizontal field of view {:.1f} deg (fx {:.1f} px over {} px) is outside "
                     "{:g}..{:g} deg{}: the focal length is probably wrong",
                     report->hfov_deg, fx, camera.width, options.min_hfov_deg, options.max_hfov_deg,
                     fisheye ? "" : " (use kb4 for a fisheye)"));
  }
  if (report->coverage.covered_fraction < options.min_covered_fraction) {
    warn("poor_coverage",
         fmt::format("corners cover only {:.0f}% of the {}x{} grid cells (at least {:.0f}% "
                     "recommended): distortion is then a guess where no corner was seen; move "
                     "the board into the empty cells, especially the image corners and edges",
                     100 * report->coverage.covered_fraction, report->coverage.cols,
                     report->coverage.rows, 100 * options.min_covered_fraction));
  }
  const double reach = report->region.max_radius_px / report->region.corner_radius_px;
  if (reach < options.min_radius_fraction) {
    warn("corners_extrapolated",
         fmt::format("the data reach {:.0f} px from the principal point, {:.0f}% of the way to "
                     "the farthest image corner ({:.0f} px): the distortion beyond is "
                     "extrapolated; add views with the board near the image corners",
                     report->region.max_radius_px, 100 * reach, report->region.corner_radius_px));
  }
  if (report->views_used >= 2 && report->poses.tilt_spread_deg < options.min_tilt_spread_deg) {
    warn("little_tilt_variety",
         fmt::format("the board normals span only {:.1f} deg across the views (at least {:g} deg "
                     "recommended): the focal length is then poorly determined; tilt the board "
                     "20-45 deg about different axes",
                     report->poses.tilt_spread_deg, options.min_tilt_spread_deg));
  }
  std::vector<double> view_rms;
  for (const ViewResult& view : result.views) {
    if (view.corners_used > 0) view_rms.push_back(view.rms_px);
  }
  const double median = Median(view_rms);
  if (view_rms.size() >= 3 && median > 0) {
    for (const ViewResult& view : result.views) {
      if (view.corners_used > 0 && view.rms_px > options.max_view_rms_ratio * median) {
        warn("view_rms_high",
             fmt::format("view '{}' has RMS {:.3f} px, {:.1f}x the median view's {:.3f} px: a "
                         "blurred, moving or mis-detected board; check it or leave it out",
                         view.name, view.rms_px, view.rms_px / median, median));
      }
    }
  }
  if (!report->distortion.monotonic) {
    const bool in_data = report->distortion.fold_radius_px <= report->region.max_radius_px;
    warn("distortion_not_monotonic",
         fmt::format("the {} distortion folds back {:.0f} px from the principal point (field angle "
                     "{:.1f} deg), inside the image{}: pixels beyond map to the wrong rays; use a "
                     "simpler model, fix the high-order terms, or cover the image corners",
                     geometry::ModelName(camera.model), report->distortion.fold_radius_px,
                     report->distortion.fold_angle_deg,
                     in_data ? " and inside the data" : ", beyond the data"));
  }
}

}  // namespace

namespace internal {

absl::StatusOr<std::vector<Eigen::Vector2d>> UsedCorners(std::span<const ViewObservations> views,
                                                         const CalibrationResult& result) {
  if (views.size() != result.views.size()) {
    return absl::InvalidArgumentError(
        fmt::format("the calibration result has {} views but {} observations were given",
                    result.views.size(), views.size()));
  }
  std::vector<Eigen::Vector2d> corners;
  for (size_t v = 0; v < views.size(); ++v) {
    const ViewResult& view = result.views[v];
    if (view.corners_used == 0) continue;
    if (view.residuals.size() != views[v].corners.size()) {
      return absl::InvalidArgumentError(
          fmt::format("view {} ('{}'): the result has {} corners, the observations {}", v,
                      views[v].name, view.residuals.size(), views[v].corners.size()));
    }
    for (size_t c = 0; c < view.residuals.size(); ++c) {
      if (!view.residuals[c].outlier) corners.push_back(views[v].corners[c].pixel);
    }
  }
  return corners;
}

}  // namespace internal

absl::StatusOr<QualityReport> AssessCalibration(const geometry::TargetSpec& target,
                                                std::span<const ViewObservations> views,
                                                const CalibrationResult& result,
                                                const QualityOptions& options) {
  if (options.grid_cols < 1 || options.grid_rows < 1 || options.distance_bins < 1) {
    return absl::InvalidArgumentError(
        fmt::format("AssessCalibration: grid {}x{} and distance_bins {} must be >= 1",
                    options.grid_cols, options.grid_rows, options.distance_bins));
  }
  absl::StatusOr<std::vector<Eigen::Vector2d>> corners = internal::UsedCorners(views, result);
  if (!corners.ok()) {
    return absl::InvalidArgumentError(
        fmt::format("AssessCalibration: {}", std::string(corners.status().message())));
  }
  QualityReport report;
  for (const ViewResult& view : result.views) report.views_used += view.corners_used > 0;
  report.coverage = CoverageOf(*corners, result.camera, options);
  report.poses = PosesOf(target, result, options);
  report.region = SupportedRegionOf(*corners, result.camera);
  report.distortion = CheckRadialMonotonicity(result.camera);
  report.hfov_deg = HorizontalFovDeg(result.camera);
  AddWarnings(result, options, &report);
  return report;
}

}  // namespace iris::calib
