#include "saddle_refine.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace iris::calib {
namespace {

// Value and gradient of the bilinear interpolant of `patch` at (x, y), patch
// pixel coordinates; the caller keeps (x, y) at least one pixel inside.
float Bilinear(const cv::Mat& patch, double x, double y, float* gx, float* gy) {
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const float fx = float(x - x0), fy = float(y - y0);
  const float* top = patch.ptr<float>(y0) + x0;
  const float* bottom = patch.ptr<float>(y0 + 1) + x0;
  const float a = top[0], b = top[1], c = bottom[0], d = bottom[1];
  *gx = (1 - fy) * (b - a) + fy * (d - c);
  *gy = (1 - fx) * (c - a) + fx * (d - b);
  return (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
}

struct Offset {
  int u, v;
  double weight;
};

// One of each pair (v, -v) in the disc |v| < half, weighted (1 - r^2/h^2)^2:
// smooth to zero at the rim, so the integer grid's asymmetry about a
// non-integer centre does not bias the fit.
std::vector<Offset> HalfDisc(double half) {
  std::vector<Offset> offsets;
  const int n = int(std::ceil(half));
  for (int v = 0; v <= n; ++v) {
    for (int u = -n; u <= n; ++u) {
      if (v == 0 && u <= 0) continue;
      const double r2 = double(u * u + v * v) / (half * half);
      if (r2 >= 1) continue;
      offsets.push_back({u, v, (1 - r2) * (1 - r2)});
    }
  }
  return offsets;
}

}  // namespace

std::optional<SaddleFit> RefineSaddlePoint(const cv::Mat& grey, const cv::Point2d& start,
                                           double half_window_px,
                                           const SaddleRefineOptions& options) {
  CV_Assert(grey.type() == CV_8UC1);
  if (!(half_window_px >= 1) || !std::isfinite(start.x) || !std::isfinite(start.y)) {
    return std::nullopt;
  }
  // A patch around the start holding every sample the fit can reach, plus a
  // margin so that the smoothing does not see the patch's edge.
  const int smooth_margin =
      options.presmooth_sigma > 0 ? int(std::ceil(3 * options.presmooth_sigma)) : 0;
  const int reach = int(std::ceil(half_window_px + options.max_shift_px)) + 2;
  const int radius = reach + smooth_margin;
  const int cx = int(std::lround(start.x)), cy = int(std::lround(start.y));
  const cv::Rect rect(cx - radius, cy - radius, 2 * radius + 1, 2 * radius + 1);
  if (rect.x < 0 || rect.y < 0 || rect.x + rect.width > grey.cols ||
      rect.y + rect.height > grey.rows) {
    return std::nullopt;
  }
  cv::Mat patch;
  grey(rect).convertTo(patch, CV_32F);
  if (options.presmooth_sigma > 0) {
    cv::GaussianBlur(patch, patch, cv::Size(2 * smooth_margin + 1, 2 * smooth_margin + 1),
                     options.presmooth_sigma, options.presmooth_sigma, cv::BORDER_REPLICATE);
  }
  const std::vector<Offset> offsets = HalfDisc(half_window_px);
  if (offsets.size() < 8) return std::nullopt;

  // The estimate in patch coordinates.
  const cv::Point2d origin(rect.x, rect.y);
  const cv::Point2d begin = start - origin;
  cv::Point2d c = begin;
  bool converged = false;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    double h00 = 0, h01 = 0, h11 = 0, g0 = 0, g1 = 0;
    for (const Offset& o : offsets) {
      float ax, ay, bx, by;
      const float a = Bilinear(patch, c.x + o.u, c.y + o.v, &ax, &ay);
      const float b = Bilinear(patch, c.x - o.u, c.y - o.v, &bx, &by);
      // d/dc of I(c + v) - I(c - v).
      const double r = a - b, jx = ax - bx, jy = ay - by;
      h00 += o.weight * jx * jx;
      h01 += o.weight * jx * jy;
      h11 += o.weight * jy * jy;
      g0 += o.weight * jx * r;
      g1 += o.weight * jy * r;
    }
    const double det = h00 * h11 - h01 * h01;
    if (!(det > 1e-12 * (h00 + h11) * (h00 + h11))) return std::nullopt;
    cv::Point2d step(-(h11 * g0 - h01 * g1) / det, -(h00 * g1 - h01 * g0) / det);
    const double length = std::hypot(step.x, step.y);
    if (!std::isfinite(length)) return std::nullopt;
    if (length > 1) step *= 1 / length;  // Gauss-Newton can overshoot far from the junction
    c += step;
    if (std::hypot(c.x - begin.x, c.y - begin.y) > options.max_shift_px) return std::nullopt;
    if (length < 1e-3) {
      converged = true;
      break;
    }
  }
  if (!converged) return std::nullopt;

  // How symmetric the window is about the result.
  double sum_w = 0, sum_a = 0, sum_b = 0;
  std::vector<std::pair<float, float>> pairs(offsets.size());
  for (size_t k = 0; k < offsets.size(); ++k) {
    const Offset& o = offsets[k];
    float unused_x, unused_y;
    pairs[k].first = Bilinear(patch, c.x + o.u, c.y + o.v, &unused_x, &unused_y);
    pairs[k].second = Bilinear(patch, c.x - o.u, c.y - o.v, &unused_x, &unused_y);
    sum_w += o.weight;
    sum_a += o.weight * pairs[k].first;
    sum_b += o.weight * pairs[k].second;
  }
  const double mean = (sum_a + sum_b) / (2 * sum_w);
  double aa = 0, bb = 0, ab = 0;
  for (size_t k = 0; k < offsets.size(); ++k) {
    const double a = pairs[k].first - mean, b = pairs[k].second - mean;
    aa += offsets[k].weight * a * a;
    bb += offsets[k].weight * b * b;
    ab += offsets[k].weight * a * b;
  }
  const double contrast = std::sqrt((aa + bb) / (2 * sum_w));
  if (!(contrast >= options.min_contrast)) return std::nullopt;
  const double symmetry = ab / std::sqrt(aa * bb);
  if (!(symmetry >= options.min_symmetry)) return std::nullopt;
  return SaddleFit{c + origin, symmetry};
}

std::vector<bool> RefineSaddlePoints(const cv::Mat& grey, std::vector<cv::Point2f>* corners,
                                     const std::vector<double>& half_windows_px,
                                     const SaddleRefineOptions& options) {
  CV_Assert(half_windows_px.size() == corners->size());
  std::vector<bool> accepted(corners->size(), false);
  for (size_t k = 0; k < corners->size(); ++k) {
    const auto fit =
        RefineSaddlePoint(grey, cv::Point2d((*corners)[k]), half_windows_px[k], options);
    if (!fit) continue;
    (*corners)[k] = cv::Point2f(fit->pixel);
    accepted[k] = true;
  }
  return accepted;
}

}  // namespace iris::calib
