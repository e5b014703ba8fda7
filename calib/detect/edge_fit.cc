#include "edge_fit.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <vector>

namespace iris::calib {
namespace {

// Samples beside a tag's edges, at these fractions along each, half a bit
// inside (the black border) and outside (the white gap); a tag with any on
// the wrong side is dropped. On the simulator's boards (blur up to 2.5 px,
// tilts to 75 degrees) every correct tag had none and 12 of 13 misfit ones
// (a corner 4-9 px off) one to four.
constexpr double kEdgeSamples[] = {0.2, 0.35, 0.5, 0.65, 0.8};
// Tag corners without a crossing square are fitted to the tag's edges
// (CornersFromEdges). Each edge's band reaches this far to either side, in
// bits of the black border (clear of the data bits, which blur would mix
// in), but no less than kMinEdgeBandPx and no more than kMaxEdgeBandPx; it
// stops kEdgeMarginBlurs blur sigmas short of a corner, where the other
// edge's blur begins. On the simulator's boards without squares (blur 0.7 px,
// noise 2, radtan5) this gives 0.04 px RMS against the library's 0.095
// (refine_edges), and stays below it up to a blur of 2.5 px.
constexpr double kEdgeBandBits = 0.5;
constexpr double kMinEdgeBandPx = 2;
constexpr double kMaxEdgeBandPx = 8;
constexpr double kEdgeMarginBlurs = 2;
constexpr double kMaxEdgeFitMovePx = 3;  // further from the library's corner: a misfit
constexpr double kRefitMovePx = 0.25;    // bands re-centred on corners that moved more
constexpr int kMaxEdgeFitRounds = 3;

using Vector5 = Eigen::Matrix<double, 5, 1>;
using Matrix5 = Eigen::Matrix<double, 5, 5>;

// The pixels of FitEdgeStep's band: u along the edge in [-1, 1], s across.
struct Sample {
  double u, s, grey;
};

struct Band {
  std::vector<Sample> samples;
  int inside = 0, outside = 0;  // samples in the band's inner and outer halves
};

Band CollectBand(const cv::Mat& grey, const Eigen::Vector2d& origin, const Eigen::Vector2d& along,
                 const Eigen::Vector2d& outward, double t0, double t1, double half_width) {
  double x_min = INFINITY, x_max = -INFINITY, y_min = INFINITY, y_max = -INFINITY;
  for (const double t : {t0, t1}) {
    for (const double s : {-half_width, half_width}) {
      const Eigen::Vector2d p = origin + t * along + s * outward;
      x_min = std::min(x_min, p.x()), x_max = std::max(x_max, p.x());
      y_min = std::min(y_min, p.y()), y_max = std::max(y_max, p.y());
    }
  }
  // Near the image's edge, what of the band is in view.
  x_min = std::max(x_min, 0.0), y_min = std::max(y_min, 0.0);
  x_max = std::min(x_max, grey.cols - 1.0), y_max = std::min(y_max, grey.rows - 1.0);
  const double t_mid = (t0 + t1) / 2, t_half = (t1 - t0) / 2;
  Band band;
  for (int y = int(std::ceil(y_min)); y <= int(std::floor(y_max)); ++y) {
    const uint8_t* row = grey.ptr<uint8_t>(y);
    for (int x = int(std::ceil(x_min)); x <= int(std::floor(x_max)); ++x) {
      const Eigen::Vector2d p = Eigen::Vector2d(x, y) - origin;
      const double t = p.dot(along), s = p.dot(outward);
      if (t >= t0 && t <= t1 && std::abs(s) <= half_width) {
        band.samples.push_back({(t - t_mid) / t_half, s, double(row[x])});
        band.inside += s < -half_width / 2;
        band.outside += s > half_width / 2;
      }
    }
  }
  return band;
}

// Sum of squared residuals of the step `fit` (offset, tilt (px), lo, hi
// (grey levels), sigma (px)) over the band, with the normal equations there.
double EvaluateStep(const std::vector<Sample>& band, const Vector5& fit, Matrix5* normal,
                    Vector5* gradient) {
  normal->setZero();
  gradient->setZero();
  const double lo = fit[2], step = fit[3] - fit[2], sigma = fit[4];
  double cost = 0;
  for (const Sample& sample : band) {
    const double z = (sample.s - fit[0] - fit[1] * sample.u) / sigma;
    const double cdf = 0.5 * std::erfc(-z * M_SQRT1_2);
    const double pdf = std::exp(-0.5 * z * z) / std::sqrt(2 * M_PI);
    const double d_offset = -step * pdf / sigma;
    Vector5 jacobian;
    jacobian << d_offset, d_offset * sample.u, 1 - cdf, cdf, d_offset * z;
    const double residual = sample.grey - (lo + step * cdf);
    normal->selfadjointView<Eigen::Lower>().rankUpdate(jacobian);
    *gradient += jacobian * residual;
    cost += residual * residual;
  }
  *normal = normal->selfadjointView<Eigen::Lower>();
  return cost;
}

// Levenberg-Marquardt from `fit`: a small band seen from a corner half a
// pixel off can send plain Gauss-Newton astray. false when a step cannot be
// solved.
bool RefineStep(const std::vector<Sample>& band, Vector5* fit) {
  constexpr int kMaxIterations = 20;
  constexpr double kMinSigma = 0.3;
  constexpr double kConvergedPx = 1e-4;
  Matrix5 normal;
  Vector5 gradient;
  double cost = EvaluateStep(band, *fit, &normal, &gradient);
  double damping = 1e-3;
  for (int iteration = 0; iteration < kMaxIterations && damping < 1e4; ++iteration) {
    Matrix5 damped = normal;
    damped.diagonal() *= 1 + damping;
    const Eigen::LDLT<Matrix5> solver(damped);
    if (solver.info() != Eigen::Success) return false;
    const Vector5 update = solver.solve(gradient);
    if (!update.allFinite()) return false;
    Vector5 candidate = *fit + update;
    candidate[4] = std::max(candidate[4], kMinSigma);
    Matrix5 candidate_normal;
    Vector5 candidate_gradient;
    const double candidate_cost =
        EvaluateStep(band, candidate, &candidate_normal, &candidate_gradient);
    if (!(candidate_cost < cost)) {
      damping *= 10;
      continue;
    }
    *fit = candidate;
    cost = candidate_cost;
    normal = candidate_normal;
    gradient = candidate_gradient;
    damping = std::max(damping / 10, 1e-7);
    if (std::abs(update[0]) + std::abs(update[1]) < kConvergedPx) break;
  }
  return true;
}

std::optional<Eigen::Vector2d> Intersect(const Line& a, const Line& b) {
  const double det = a.direction.x() * b.direction.y() - a.direction.y() * b.direction.x();
  if (std::abs(det) < 1e-3) return std::nullopt;
  const Eigen::Vector2d between = b.point - a.point;
  const double along_a = (between.x() * b.direction.y() - between.y() * b.direction.x()) / det;
  return a.point + along_a * a.direction;
}

// The lines fitted to the halves of a tag's edges around `corners`: edge k
// runs from corner k to corner k + 1; its first half ends at corner k, its
// second at corner k + 1. false when an edge is too short for its margins.
bool FitHalfEdges(const cv::Mat& grey, const TagQuad& corners, int border_bits, double blur_px,
                  std::array<std::optional<Line>, 4>* first_half,
                  std::array<std::optional<Line>, 4>* second_half) {
  const double tag_bits = kDataBits + 2 * border_bits;
  const double margin = kEdgeMarginBlurs * blur_px;
  const Eigen::Vector2d centre = (corners[0] + corners[1] + corners[2] + corners[3]) / 4;
  for (size_t k = 0; k < 4; ++k) {
    const Eigen::Vector2d& from = corners[k];
    const Eigen::Vector2d& to = corners[(k + 1) % 4];
    const double length = (to - from).norm();
    if (!(length > 4 * margin)) return false;
    const Eigen::Vector2d along = (to - from) / length;
    Eigen::Vector2d outward(along.y(), -along.x());
    if (outward.dot(from - centre) < 0) outward = -outward;
    // The border's depth at a corner: its other edge across this one.
    auto band = [&](const Eigen::Vector2d& other_edge) {
      const double bit =
          std::abs(along.x() * other_edge.y() - along.y() * other_edge.x()) / tag_bits;
      return std::clamp(kEdgeBandBits * border_bits * bit, kMinEdgeBandPx, kMaxEdgeBandPx);
    };
    (*first_half)[k] = FitEdgeStep(grey, from, along, outward, margin, length / 2,
                                   band(corners[(k + 3) % 4] - from), blur_px);
    (*second_half)[k] = FitEdgeStep(grey, from, along, outward, length / 2, length - margin,
                                    band(corners[(k + 2) % 4] - to), blur_px);
  }
  return true;
}

}  // namespace

std::optional<Line> FitEdgeStep(const cv::Mat& grey, const Eigen::Vector2d& origin,
                                const Eigen::Vector2d& along, const Eigen::Vector2d& outward,
                                double t0, double t1, double half_width, double sigma_guess) {
  const Band band = CollectBand(grey, origin, along, outward, t0, t1, half_width);
  // Both levels need seeing along at least half the band.
  const double min_level_samples = 0.5 * (half_width / 2) * (t1 - t0);
  constexpr size_t kMinSamples = 20;
  if (band.samples.size() < kMinSamples || band.inside < min_level_samples ||
      band.outside < min_level_samples) {
    return std::nullopt;
  }
  Vector5 fit;
  {
    std::vector<double> levels;
    for (const Sample& sample : band.samples) levels.push_back(sample.grey);
    std::sort(levels.begin(), levels.end());
    fit << 0, 0, levels[levels.size() / 10], levels[levels.size() * 9 / 10], sigma_guess;
  }
  if (!RefineStep(band.samples, &fit)) return std::nullopt;
  if (!(fit[3] - fit[2] >= kMinEdgeStep) || !(std::abs(fit[0]) <= half_width)) {
    return std::nullopt;
  }
  const double t_mid = (t0 + t1) / 2, t_half = (t1 - t0) / 2;
  return Line{origin + t_mid * along + fit[0] * outward,
              (along + fit[1] / t_half * outward).normalized()};
}

CornerFits CornersFromEdges(const cv::Mat& grey, const TagQuad& quad, int border_bits,
                            double blur_px) {
  CornerFits fitted;
  TagQuad corners = quad;  // the bands' guide: the latest fit, or the quad
  for (int round = 0; round < kMaxEdgeFitRounds; ++round) {
    std::array<std::optional<Line>, 4> first_half, second_half;
    if (!FitHalfEdges(grey, corners, border_bits, blur_px, &first_half, &second_half)) return {};
    double moved = 0;
    for (size_t k = 0; k < 4; ++k) {
      const std::optional<Line>& before = second_half[(k + 3) % 4];
      const std::optional<Line>& after = first_half[k];
      std::optional<Eigen::Vector2d> corner;
      if (before && after) corner = Intersect(*before, *after);
      if (corner && !((*corner - quad[k]).norm() <= kMaxEdgeFitMovePx)) corner.reset();
      fitted[k] = corner;
      if (corner) {
        moved = std::max(moved, (*corner - corners[k]).norm());
        corners[k] = *corner;
      }
    }
    if (moved <= kRefitMovePx) break;
  }
  return fitted;
}

int EdgeSideErrors(const cv::Mat& grey, const TagQuad& quad, int border_bits) {
  auto at = [&](const Eigen::Vector2d& p) {
    const int x0 = int(std::floor(p.x())), y0 = int(std::floor(p.y()));
    if (x0 < 0 || y0 < 0 || x0 + 1 >= grey.cols || y0 + 1 >= grey.rows) return -1.0;
    const double fx = p.x() - x0, fy = p.y() - y0;
    const uint8_t* top = grey.ptr<uint8_t>(y0) + x0;
    const uint8_t* bottom = grey.ptr<uint8_t>(y0 + 1) + x0;
    return (1 - fy) * ((1 - fx) * top[0] + fx * top[1]) +
           fy * ((1 - fx) * bottom[0] + fx * bottom[1]);
  };
  const Eigen::Vector2d centre = (quad[0] + quad[1] + quad[2] + quad[3]) / 4;
  std::vector<double> inside, outside;
  for (size_t e = 0; e < 4; ++e) {
    const Eigen::Vector2d& a = quad[e];
    const Eigen::Vector2d& b = quad[(e + 1) % 4];
    const double length = (b - a).norm();
    if (!(length > 0)) return -1;
    const double half_bit = 0.5 * length / (kDataBits + 2 * border_bits);
    Eigen::Vector2d normal((b - a).y() / length, -(b - a).x() / length);
    if (normal.dot(a - centre) < 0) normal = -normal;
    for (const double s : kEdgeSamples) {
      const Eigen::Vector2d on_edge = a + s * (b - a);
      inside.push_back(at(on_edge - half_bit * normal));
      outside.push_back(at(on_edge + half_bit * normal));
      if (inside.back() < 0 || outside.back() < 0) return -1;
    }
  }
  double level = 0;
  for (size_t i = 0; i < inside.size(); ++i) level += inside[i] + outside[i];
  level /= 2 * double(inside.size());
  int errors = 0;
  for (size_t i = 0; i < inside.size(); ++i) errors += (inside[i] > level) + (outside[i] < level);
  return errors;
}

}  // namespace iris::calib
