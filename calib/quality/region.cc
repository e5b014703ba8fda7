// The supported region, the radial monotonicity check and model comparison.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <optional>

#include "absl/status/status.h"
#include "iris/calib/quality.h"

namespace iris::calib {
namespace {

constexpr double kRadToDeg = 180 / std::numbers::pi;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain; collinear points dropped.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> points) {
  std::sort(points.begin(), points.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  points.erase(std::unique(points.begin(), points.end()), points.end());
  if (points.size() < 3) return points;
  std::vector<Eigen::Vector2d> hull(2 * points.size());
  size_t k = 0;
  for (const Eigen::Vector2d& p : points) {  // lower chain
    while (k >= 2 && Cross(hull[k - 2], hull[k - 1], p) <= 0) --k;
    hull[k++] = p;
  }
  for (size_t i = points.size() - 1, lower = k + 1; i-- > 0;) {  // upper chain
    while (k >= lower && Cross(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  hull.resize(k - 1);  // the last point repeats the first
  return hull;
}

double ShoelaceArea(const std::vector<Eigen::Vector2d>& polygon) {
  double twice = 0;
  for (size_t i = 0; i < polygon.size(); ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % polygon.size()];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return twice / 2;
}

std::array<Eigen::Vector2d, 4> ImageCornerPixels(const geometry::Camera& camera) {
  const double w = camera.width, h = camera.height;
  return {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(w - 0.5, -0.5),
          Eigen::Vector2d(w - 0.5, h - 0.5), Eigen::Vector2d(-0.5, h - 0.5)};
}

bool InImage(const geometry::Camera& camera, const std::array<double, 2>& pixel) {
  return pixel[0] >= -0.5 && pixel[0] <= camera.width - 0.5 && pixel[1] >= -0.5 &&
         pixel[1] <= camera.height - 0.5;
}

// |b(a^-1(p)) - p|, or the other way round where a cannot be inverted.
std::optional<double> MappingDifference(const geometry::Camera& a, const geometry::Camera& b,
                                        const Eigen::Vector2d& pixel) {
  const std::array<double, 2> p{pixel.x(), pixel.y()};
  for (const auto& [from, to] : {std::pair(&a, &b), std::pair(&b, &a)}) {
    const auto ray = from->CamFromImg(p);
    if (!ray) continue;
    const auto projected = to->ImgFromCam({(*ray)[0], (*ray)[1], 1.0});
    if (!projected) continue;
    return std::hypot((*projected)[0] - p[0], (*projected)[1] - p[1]);
  }
  return std::nullopt;
}

}  // namespace

bool SupportedRegion::Contains(const Eigen::Vector2d& pixel) const {
  if (hull.size() < 3) return false;
  for (size_t i = 0; i < hull.size(); ++i) {
    if (Cross(hull[i], hull[(i + 1) % hull.size()], pixel) < 0) return false;
  }
  return true;
}

SupportedRegion SupportedRegionOf(std::span<const Eigen::Vector2d> corners,
                                  const geometry::Camera& camera) {
  SupportedRegion region;
  region.hull = ConvexHull(std::vector<Eigen::Vector2d>(corners.begin(), corners.end()));
  if (region.hull.size() >= 3) {
    region.area_fraction = ShoelaceArea(region.hull) / (double(camera.width) * camera.height);
  }
  const Eigen::Vector2d principal(camera.params[2], camera.params[3]);
  for (const Eigen::Vector2d& corner : corners) {
    region.max_radius_px = std::max(region.max_radius_px, (corner - principal).norm());
  }
  for (const Eigen::Vector2d& corner : ImageCornerPixels(camera)) {
    region.corner_radius_px = std::max(region.corner_radius_px, (corner - principal).norm());
  }
  return region;
}

MonotonicityCheck CheckRadialMonotonicity(const geometry::Camera& camera) {
  constexpr int kSteps = 2000;
  constexpr double kMaxFieldAngle = 89.5 / 180 * std::numbers::pi;
  const double fx = camera.params[0], fy = camera.params[1];
  const double cx = camera.params[2], cy = camera.params[3];
  MonotonicityCheck check;
  for (const Eigen::Vector2d& corner : ImageCornerPixels(camera)) {
    // The undistorted direction towards the image corner, in normalised
    // coordinates.
    Eigen::Vector2d direction((corner.x() - cx) / fx, (corner.y() - cy) / fy);
    if (!(direction.norm() > 0)) continue;
    direction.normalize();
    double previous_radius = 0;
    double previous_angle = 0;
    for (int step = 1; step <= kSteps; ++step) {
      const double angle = kMaxFieldAngle * step / kSteps;
      const double r = std::tan(angle);
      const auto pixel = camera.ImgFromCam({r * direction.x(), r * direction.y(), 1.0});
      if (!pixel || !InImage(camera, *pixel)) break;  // reached the border: fine so far
      const double radius = std::hypot((*pixel)[0] - cx, (*pixel)[1] - cy);
      if (!(radius > previous_radius)) {
        if (check.monotonic || previous_radius < check.fold_radius_px) {
          check.monotonic = false;
          check.fold_radius_px = previous_radius;
          check.fold_angle_deg = previous_angle * kRadToDeg;
        }
        break;
      }
      previous_radius = radius;
      previous_angle = angle;
    }
  }
  return check;
}

absl::StatusOr<ModelDifference> CompareModels(const geometry::Camera& a, const geometry::Camera& b,
                                              const SupportedRegion& region) {
  if (a.width != b.width || a.height != b.height) {
    return absl::InvalidArgumentError(
        fmt::format("CompareModels: cameras of different image sizes, {}x{} and {}x{}", a.width,
                    a.height, b.width, b.height));
  }
  constexpr int kCols = 64;
  constexpr int kRows = 48;
  ModelDifference difference;
  double inside_squared = 0, outside_squared = 0;
  for (int row = 0; row < kRows; ++row) {
    for (int col = 0; col < kCols; ++col) {
      const Eigen::Vector2d pixel((col + 0.5) * a.width / kCols - 0.5,
                                  (row + 0.5) * a.height / kRows - 0.5);
      const std::optional<double> d = MappingDifference(a, b, pixel);
      if (!d) {
        ++difference.not_invertible;
        continue;
      }
      if (region.Contains(pixel)) {
        ++difference.samples_inside;
        inside_squared += *d * *d;
        difference.inside_max_px = std::max(difference.inside_max_px, *d);
      } else {
        ++difference.samples_outside;
        outside_squared += *d * *d;
        difference.outside_max_px = std::max(difference.outside_max_px, *d);
      }
    }
  }
  if (difference.samples_inside > 0) {
    difference.inside_rms_px = std::sqrt(inside_squared / difference.samples_inside);
  }
  if (difference.samples_outside > 0) {
    difference.outside_rms_px = std::sqrt(outside_squared / difference.samples_outside);
  }
  const double w = a.width, h = a.height;
  for (const Eigen::Vector2d& corner : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w - 1, 0),
                                        Eigen::Vector2d(w - 1, h - 1), Eigen::Vector2d(0, h - 1)}) {
    const std::optional<double> d = MappingDifference(a, b, corner);
    difference.image_corners_max_px =
        std::max(difference.image_corners_max_px, d.value_or(kInfinity));
  }
  return difference;
}

}  // namespace iris::calib
