#include "sharpness.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace iris::calib {
namespace {

constexpr double kTenToNinetyPerSigma = 2.5631;  // 2 * 1.2816, the 90% quantile of N(0, 1)
constexpr double kStepPx = 0.25;                 // profile sampling along the normal

// The caller keeps (x, y) inside [0, cols - 2] x [0, rows - 2], where
// truncation is floor.
double BilinearU8(const uint8_t* pixels, size_t step, double x, double y) {
  const int x0 = int(x), y0 = int(y);
  const double fx = x - x0, fy = y - y0;
  const uint8_t* top = pixels + size_t(y0) * step + size_t(x0);
  const uint8_t* bottom = top + step;
  return (1 - fy) * ((1 - fx) * top[0] + fx * top[1]) +
         fy * ((1 - fx) * bottom[0] + fx * bottom[1]);
}

}  // namespace

std::optional<double> EdgeBlurSigma(const cv::Mat& grey, const cv::Point2d& a, const cv::Point2d& b,
                                    double reach_px, double min_step, double along_step_px) {
  const cv::Point2d along = b - a;
  const double length = std::hypot(along.x, along.y);
  if (!(length > 2) || !(reach_px >= 2) || !(along_step_px > 0)) return std::nullopt;
  const cv::Point2d e = along * (1 / length);
  const cv::Point2d n(-e.y, e.x);
  const cv::Point2d middle = (a + b) * 0.5;
  const double half_span = 0.2 * length;
  const int along_samples = std::max(1, int(2 * half_span / along_step_px) + 1);
  const int steps = int(std::ceil(reach_px / kStepPx));

  // Every sample must be inside the image for the bilinear read.
  for (const double t : {-double(steps) * kStepPx, double(steps) * kStepPx}) {
    for (const double s : {-half_span, half_span}) {
      const cv::Point2d p = middle + t * n + s * e;
      if (p.x < 0 || p.y < 0 || p.x > grey.cols - 2 || p.y > grey.rows - 2) return std::nullopt;
    }
  }
  // The samples' offsets along the edge, the same for every profile point.
  std::vector<cv::Point2d> along_offsets(static_cast<size_t>(along_samples));
  for (int k = 0; k < along_samples; ++k) {
    const double s = along_samples == 1 ? 0 : -half_span + 2 * half_span * k / (along_samples - 1);
    along_offsets[size_t(k)] = s * e;
  }
  std::vector<double> profile(size_t(2 * steps + 1));
  for (int i = -steps; i <= steps; ++i) {
    const cv::Point2d across = middle + (i * kStepPx) * n;
    double sum = 0;
    for (const cv::Point2d& offset : along_offsets) {
      sum += BilinearU8(grey.data, grey.step, across.x + offset.x, across.y + offset.y);
    }
    profile[size_t(i + steps)] = sum / along_samples;
  }
  // The flat levels: the outer quarter of the profile on each side.
  const int plateau = std::max(1, steps / 4);
  double low = 0, high = 0;
  for (int i = 0; i < plateau; ++i) {
    low += profile[size_t(i)];
    high += profile[profile.size() - 1 - size_t(i)];
  }
  low /= plateau;
  high /= plateau;
  if (low > high) {
    std::reverse(profile.begin(), profile.end());
    std::swap(low, high);
  }
  if (!(high - low >= min_step)) return std::nullopt;
  for (double& v : profile) v = (v - low) / (high - low);

  // From the 50% crossing nearest the middle, out to 10% and 90%.
  const int centre = steps;
  int mid = -1;
  for (int d = 0; d < steps && mid < 0; ++d) {
    for (const int i : {centre - d, centre + d}) {
      if (i >= 0 && i + 1 < int(profile.size()) && profile[size_t(i)] <= 0.5 &&
          profile[size_t(i + 1)] > 0.5) {
        mid = i;
        break;
      }
    }
  }
  if (mid < 0) return std::nullopt;
  auto crossing = [&](int i, double level) {  // between samples i and i + 1
    const double v0 = profile[size_t(i)], v1 = profile[size_t(i + 1)];
    return (i + (level - v0) / (v1 - v0)) * kStepPx;
  };
  int i10 = mid;
  while (i10 > 0 && profile[size_t(i10)] > 0.1) --i10;
  int i90 = mid + 1;
  while (i90 + 1 < int(profile.size()) && profile[size_t(i90)] < 0.9) ++i90;
  if (profile[size_t(i10)] > 0.1 || profile[size_t(i90)] < 0.9) {
    return 1.5 * reach_px / kTenToNinetyPerSigma;  // wider than the profile between its plateaus
  }
  const double t10 = crossing(i10, 0.1);
  const double t90 = crossing(i90 - 1, 0.9);
  return (t90 - t10) / kTenToNinetyPerSigma;
}

double Median(std::span<const double> values) {
  if (values.empty()) return std::nan("");
  std::vector<double> sorted(values.begin(), values.end());
  const size_t half = sorted.size() / 2;
  std::nth_element(sorted.begin(), sorted.begin() + long(half), sorted.end());
  if (sorted.size() % 2 == 1) return sorted[half];
  const double upper = sorted[half];
  return 0.5 * (upper + *std::max_element(sorted.begin(), sorted.begin() + long(half)));
}

absl::Status CheckEdgeBlur(std::string_view board, double edge_blur_px, double max_edge_blur_px) {
  if (max_edge_blur_px > 0 && !(edge_blur_px <= max_edge_blur_px)) {
    return absl::NotFoundError(fmt::format(
        "{} found but too blurred to trust: edge spread {:.2f} px (Gaussian sigma), at most "
        "{:.2f} px accepted (DetectOptions::max_edge_blur_px); hold the board still and in focus",
        board, edge_blur_px, max_edge_blur_px));
  }
  return absl::OkStatus();
}

}  // namespace iris::calib
