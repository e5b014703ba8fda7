#include "aprilgrid.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <span>

#include "apriltag.h"
#include "saddle_refine.h"
#include "sharpness.h"

namespace iris::calib {
namespace {

constexpr int kDataBits = 6;    // tag36h11's data bits per side
constexpr int kNumCodes = 587;  // tag36h11's ids
constexpr double kWindowPerPure = 0.9;
constexpr int kBlurEdges = 16;
// When the board says tags in view were missed, the library looks again (see
// DetectAprilGrid). Where crossing squares touch the tags, on images that
// part them differently: brightened mid-tones, then the squares of the tags
// found so far painted out (twice). Where there are none, nothing needs
// parting: on the image as it is, the library's own view.
enum class Recovery { kPlain, kBrightened, kPainted };
constexpr Recovery kSquaresRecovery[] = {Recovery::kBrightened, Recovery::kPainted,
                                         Recovery::kPainted};
constexpr Recovery kPlainRecovery[] = {Recovery::kPlain};
// grey' = 255 (grey / 255)^gamma: the library's local threshold (midway
// between the local extremes) moves toward black by a fraction of the blur.
constexpr double kBrightenGamma = 0.4;
// Samples beside a tag's edges, at these fractions along each, half a bit
// inside (the black border) and outside (the white gap); a tag with any on
// the wrong side is dropped. On the simulator's boards (blur up to 2.5 px,
// tilts to 75 degrees) every correct tag had none and 12 of 13 misfit ones
// (a corner 4-9 px off) one to four.
constexpr double kEdgeSamples[] = {0.2, 0.35, 0.5, 0.65, 0.8};
constexpr int kMaxEdgeSideErrors = 0;
// A predicted tag counts as in view when its corners are this far inside.
constexpr double kInViewMarginPx = 8;
constexpr double kMinPredictedEdgePx = 12;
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
constexpr double kMinEdgeStep = 20;      // grey levels between the black border and the white gap
constexpr double kMaxEdgeFitMovePx = 3;  // further from the library's corner: a misfit
constexpr double kRefitMovePx = 0.25;    // bands re-centred on corners that moved more
constexpr int kMaxEdgeFitRounds = 3;

// Around a tag corner of Kalibr's layout the pattern is a pure X-junction
// (the tag's black border, the crossing square, the two white gaps) out to
// the nearer of the border's width and the gap's. In tag bits.
double PureRadiusBits(const geometry::AprilGridSpec& grid) {
  const double bits = kDataBits + 2 * grid.border_bits;
  return std::min(double(grid.border_bits), grid.tag_spacing * bits);
}

// Pixels per tag bit near corner k of a tag, from its two edges.
double BitPx(const std::array<Eigen::Vector2d, 4>& quad, int k, int border_bits) {
  const double edges = (quad[size_t(k)] - quad[size_t((k + 3) % 4)]).norm() +
                       (quad[size_t((k + 1) % 4)] - quad[size_t(k)]).norm();
  return edges / 2 / (kDataBits + 2 * border_bits);
}

using TagsById = std::map<int, AprilTagDetection>;

cv::Point2f ToCv(const Eigen::Vector2d& p) { return cv::Point2f(float(p.x()), float(p.y())); }

// Board tags that the homography of the found ones puts wholly in view (by
// kInViewMarginPx, and large enough to decode) but that were not found.
int CountMissingInView(const geometry::AprilGridSpec& grid, const TagsById& found,
                       const cv::Size& image) {
  if (found.size() < 2) return 0;
  const geometry::TargetSpec target{grid};
  std::vector<cv::Point2f> board, pixels;
  for (const auto& [id, tag] : found) {
    for (int k = 0; k < 4; ++k) {
      const auto corner = target.CornerInBoard(4 * id + k);
      board.emplace_back(float(corner[0]), float(corner[1]));
      pixels.push_back(ToCv(tag.corners[size_t(k)]));
    }
  }
  const cv::Mat image_from_board = cv::findHomography(board, pixels, 0);
  if (image_from_board.empty()) return 0;
  int missing = 0;
  for (int id = 0; id < grid.tag_cols * grid.tag_rows; ++id) {
    if (found.count(id) > 0) continue;
    std::vector<cv::Point2f> corners, predicted;
    for (int k = 0; k < 4; ++k) {
      const auto corner = target.CornerInBoard(4 * id + k);
      corners.emplace_back(float(corner[0]), float(corner[1]));
    }
    cv::perspectiveTransform(corners, predicted, image_from_board);
    bool in_view = true;
    for (int k = 0; k < 4 && in_view; ++k) {
      const cv::Point2f& p = predicted[size_t(k)];
      in_view = p.x >= kInViewMarginPx && p.y >= kInViewMarginPx &&
                p.x <= image.width - 1 - kInViewMarginPx &&
                p.y <= image.height - 1 - kInViewMarginPx &&
                cv::norm(predicted[size_t((k + 1) % 4)] - p) >= kMinPredictedEdgePx;
    }
    missing += in_view;
  }
  return missing;
}

// A copy of `grey` with the black squares at the corners of every found tag
// painted white (each from its own tag's homography, grown by 1.5 px so that
// no sliver stays touching a neighbour): a neighbour they hid becomes a
// plain tag on white for the library. A square that touches no found tag
// (at a board's corner only one tag touches it) is painted from the found
// tags one further along the grid.
cv::Mat PaintCrossingSquaresWhite(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                                  const TagsById& found) {
  cv::Mat painted = grey.clone();
  const float gap = float(grid.tag_spacing);  // in tag edges
  const std::vector<cv::Point2f> unit = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  std::map<int, cv::Mat> image_from_tag;
  for (const auto& [id, tag] : found) {
    std::vector<cv::Point2f> quad;
    for (const auto& corner : tag.corners) quad.push_back(ToCv(corner));
    image_from_tag.emplace(id, cv::getPerspectiveTransform(unit, quad));
  }
  // Paints the square at gap crossing (crossing_col, crossing_row), the one
  // before tag (crossing_col, crossing_row) in the board's x and y, from the
  // homography of tag (tag_col, tag_row); false when that tag was not found.
  auto paint = [&](int crossing_col, int crossing_row, int tag_col, int tag_row) {
    const auto it = image_from_tag.find(tag_row * grid.tag_cols + tag_col);
    if (tag_col < 0 || tag_row < 0 || tag_col >= grid.tag_cols || tag_row >= grid.tag_rows ||
        it == image_from_tag.end()) {
      return false;
    }
    const cv::Point2f origin =
        cv::Point2f(float(crossing_col - tag_col), float(crossing_row - tag_row)) * (1 + gap) -
        cv::Point2f(gap, gap);
    const std::vector<cv::Point2f> square = {origin, origin + cv::Point2f(gap, 0),
                                             origin + cv::Point2f(gap, gap),
                                             origin + cv::Point2f(0, gap)};
    std::vector<cv::Point2f> in_image;
    cv::perspectiveTransform(square, in_image, it->second);
    const cv::Point2f centre = (in_image[0] + in_image[1] + in_image[2] + in_image[3]) * 0.25f;
    std::vector<cv::Point> grown;
    for (const cv::Point2f& p : in_image) {
      const cv::Point2f out = p - centre;
      const float length = std::max(1e-3f, std::hypot(out.x, out.y));
      const cv::Point2f q = centre + out * ((length + 1.5f) / length);
      grown.emplace_back(int(std::lround(q.x)), int(std::lround(q.y)));
    }
    cv::fillConvexPoly(painted, grown, cv::Scalar(255));
    return true;
  };
  for (int crossing_row = 0; crossing_row <= grid.tag_rows; ++crossing_row) {
    for (int crossing_col = 0; crossing_col <= grid.tag_cols; ++crossing_col) {
      bool touched = false;
      for (int tag_row = crossing_row - 1; tag_row <= crossing_row; ++tag_row) {
        for (int tag_col = crossing_col - 1; tag_col <= crossing_col; ++tag_col) {
          touched = paint(crossing_col, crossing_row, tag_col, tag_row) || touched;
        }
      }
      if (touched) continue;
      for (int tag_row = crossing_row - 2; tag_row <= crossing_row + 1; ++tag_row) {
        for (int tag_col = crossing_col - 2; tag_col <= crossing_col + 1; ++tag_col) {
          paint(crossing_col, crossing_row, tag_col, tag_row);  // the touching tags were not found
        }
      }
    }
  }
  return painted;
}

// Of the samples beside the quad's edges, how many fall on the wrong side of
// the level midway between the inside and outside means. A corner on the
// wrong junction (a data bit's, a square's far corner: the library's quad
// was off by more than the refinement's reach) tilts its two edges off the
// tag's border. -1 when a sample leaves the image.
int EdgeSideErrors(const cv::Mat& grey, const std::array<Eigen::Vector2d, 4>& quad,
                   int border_bits) {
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

// Whether the board is printed with Kalibr's black squares at the gap
// crossings: the majority vote of the found tags' corners, each comparing
// the middle of its crossing square with the tag's black border and the
// white gap beside it (from the tag's homography; the squares are ~2 bits
// across, so blur and distortion do not reach their middle).
bool HasCrossingSquares(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                        const TagsById& found) {
  const double gap = grid.tag_spacing;  // in tag edges
  const double half_border = 0.5 * grid.border_bits / (kDataBits + 2 * grid.border_bits);
  const std::vector<cv::Point2f> unit = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  auto at = [&](const cv::Point2f& p) {
    const int x = int(std::lround(p.x)), y = int(std::lround(p.y));
    return x >= 0 && y >= 0 && x < grey.cols && y < grey.rows ? int(grey.at<uint8_t>(y, x)) : -1;
  };
  int black = 0, white = 0;
  for (const auto& [id, tag] : found) {
    std::vector<cv::Point2f> quad;
    for (const auto& corner : tag.corners) quad.push_back(ToCv(corner));
    const cv::Mat image_from_tag = cv::getPerspectiveTransform(unit, quad);
    std::vector<cv::Point2f> samples;
    for (const cv::Point2f& corner : unit) {
      // Away from the tag (x, y) at this corner; square, gap and border a
      // quarter of the edge along from it.
      const float x = corner.x > 0 ? 1.f : -1.f, y = corner.y > 0 ? 1.f : -1.f;
      samples.push_back(corner + cv::Point2f(x, y) * float(gap / 2));
      samples.push_back(corner + cv::Point2f(x * float(gap / 2), -y * 0.25f));
      samples.push_back(corner + cv::Point2f(-x * float(half_border), -y * 0.25f));
    }
    cv::perspectiveTransform(samples, samples, image_from_tag);
    for (size_t i = 0; i < samples.size(); i += 3) {
      const int square = at(samples[i]), gap_grey = at(samples[i + 1]), border = at(samples[i + 2]);
      if (square < 0 || gap_grey < 0 || border < 0 || gap_grey - border < kMinEdgeStep) continue;
      (2 * square < gap_grey + border ? black : white) += 1;
    }
  }
  return black >= white;
}

struct Line {
  Eigen::Vector2d point;
  Eigen::Vector2d direction;  // unit
};

// The straight edge that best explains the pixels of a band as a blurred
// step, dark inside to bright outside: the model
//   lo + (hi - lo) Phi((s - offset - tilt u) / sigma),
// s the distance along `outward` from the line through `origin` along
// `along` (unit vectors), u the position t along it scaled to [-1, 1] over
// [t0, t1], fitted by least squares from sigma = sigma_guess. A pixel's area
// adds to the Gaussian blur in quadrature, so the model holds on the pixels
// themselves, and no interpolation between them biases the edge (the
// mid-level crossings of interpolated profiles across the same bands gave
// 0.07 px RMS where this gives 0.04). The band is the pixels with
// t0 <= t <= t1 and |s| <= half_width in the image. nullopt when too little
// of either side of it is in the image, the step is under kMinEdgeStep or
// the edge leaves the band.
std::optional<Line> FitEdgeStep(const cv::Mat& grey, const Eigen::Vector2d& origin,
                                const Eigen::Vector2d& along, const Eigen::Vector2d& outward,
                                double t0, double t1, double half_width, double sigma_guess) {
  struct Sample {
    double u, s, grey;
  };
  std::vector<Sample> band;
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
  int inside = 0, outside = 0;  // samples in the band's inner and outer halves
  for (int y = int(std::ceil(y_min)); y <= int(std::floor(y_max)); ++y) {
    const uint8_t* row = grey.ptr<uint8_t>(y);
    for (int x = int(std::ceil(x_min)); x <= int(std::floor(x_max)); ++x) {
      const Eigen::Vector2d p = Eigen::Vector2d(x, y) - origin;
      const double t = p.dot(along), s = p.dot(outward);
      if (t >= t0 && t <= t1 && std::abs(s) <= half_width) {
        band.push_back({(t - t_mid) / t_half, s, double(row[x])});
        inside += s < -half_width / 2;
        outside += s > half_width / 2;
      }
    }
  }
  // Both levels need seeing along at least half the band.
  const double min_level_samples = 0.5 * (half_width / 2) * (t1 - t0);
  constexpr size_t kMinSamples = 20;
  if (band.size() < kMinSamples || inside < min_level_samples || outside < min_level_samples) {
    return std::nullopt;
  }
  using Vector5 = Eigen::Matrix<double, 5, 1>;
  using Matrix5 = Eigen::Matrix<double, 5, 5>;
  // Sum of squared residuals at `fit`, with the normal equations there.
  auto evaluate = [&band](const Vector5& fit, Matrix5* normal, Vector5* gradient) {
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
  };
  Vector5 fit;  // offset, tilt (px), lo, hi (grey levels), sigma (px)
  {
    std::vector<double> levels;
    for (const Sample& sample : band) levels.push_back(sample.grey);
    std::sort(levels.begin(), levels.end());
    fit << 0, 0, levels[levels.size() / 10], levels[levels.size() * 9 / 10], sigma_guess;
  }
  // Levenberg-Marquardt: a small band seen from a corner half a pixel off
  // can send plain Gauss-Newton astray.
  constexpr int kMaxIterations = 20;
  constexpr double kMinSigma = 0.3;
  constexpr double kConvergedPx = 1e-4;
  Matrix5 normal;
  Vector5 gradient;
  double cost = evaluate(fit, &normal, &gradient);
  double damping = 1e-3;
  for (int iteration = 0; iteration < kMaxIterations && damping < 1e4; ++iteration) {
    Matrix5 damped = normal;
    damped.diagonal() *= 1 + damping;
    const Eigen::LDLT<Matrix5> solver(damped);
    if (solver.info() != Eigen::Success) return std::nullopt;
    const Vector5 update = solver.solve(gradient);
    if (!update.allFinite()) return std::nullopt;
    Vector5 candidate = fit + update;
    candidate[4] = std::max(candidate[4], kMinSigma);
    Matrix5 candidate_normal;
    Vector5 candidate_gradient;
    const double candidate_cost = evaluate(candidate, &candidate_normal, &candidate_gradient);
    if (!(candidate_cost < cost)) {
      damping *= 10;
      continue;
    }
    fit = candidate;
    cost = candidate_cost;
    normal = candidate_normal;
    gradient = candidate_gradient;
    damping = std::max(damping / 10, 1e-7);
    if (std::abs(update[0]) + std::abs(update[1]) < kConvergedPx) break;
  }
  if (!(fit[3] - fit[2] >= kMinEdgeStep) || !(std::abs(fit[0]) <= half_width)) {
    return std::nullopt;
  }
  return Line{origin + t_mid * along + fit[0] * outward,
              (along + fit[1] / t_half * outward).normalized()};
}

std::optional<Eigen::Vector2d> Intersect(const Line& a, const Line& b) {
  const double det = a.direction.x() * b.direction.y() - a.direction.y() * b.direction.x();
  if (std::abs(det) < 1e-3) return std::nullopt;
  const Eigen::Vector2d between = b.point - a.point;
  const double along_a = (between.x() * b.direction.y() - between.y() * b.direction.x()) / det;
  return a.point + along_a * a.direction;
}

// A tag's corners where there is no crossing square to make X-junctions:
// each where the lines fitted to the halves of its two edges next to it
// meet (lens distortion bends a whole edge by tenths of a pixel, a half
// much less). `quad` is the library's, `blur_px` the image's edge blur
// (sigma). A corner is nullopt where one of its half edges does not fit
// (mostly at the image's edge) or it would move more than
// kMaxEdgeFitMovePx.
std::array<std::optional<Eigen::Vector2d>, 4> CornersFromEdges(
    const cv::Mat& grey, const std::array<Eigen::Vector2d, 4>& quad, int border_bits,
    double blur_px) {
  const double tag_bits = kDataBits + 2 * border_bits;
  const double margin = kEdgeMarginBlurs * blur_px;
  std::array<std::optional<Eigen::Vector2d>, 4> fitted;
  std::array<Eigen::Vector2d, 4> corners = quad;  // the bands' guide: the latest fit, or the quad
  for (int round = 0; round < kMaxEdgeFitRounds; ++round) {
    const Eigen::Vector2d centre = (corners[0] + corners[1] + corners[2] + corners[3]) / 4;
    // Edge k runs from corner k to corner k + 1; its first half ends at
    // corner k, its second at corner k + 1.
    std::array<std::optional<Line>, 4> first_half, second_half;
    for (size_t k = 0; k < 4; ++k) {
      const Eigen::Vector2d& from = corners[k];
      const Eigen::Vector2d& to = corners[(k + 1) % 4];
      const double length = (to - from).norm();
      if (!(length > 4 * margin)) return {};
      const Eigen::Vector2d along = (to - from) / length;
      Eigen::Vector2d outward(along.y(), -along.x());
      if (outward.dot(from - centre) < 0) outward = -outward;
      // The border's depth at a corner: its other edge across this one.
      auto band = [&](const Eigen::Vector2d& other_edge) {
        const double bit =
            std::abs(along.x() * other_edge.y() - along.y() * other_edge.x()) / tag_bits;
        return std::clamp(kEdgeBandBits * border_bits * bit, kMinEdgeBandPx, kMaxEdgeBandPx);
      };
      first_half[k] = FitEdgeStep(grey, from, along, outward, margin, length / 2,
                                  band(corners[(k + 3) % 4] - from), blur_px);
      second_half[k] = FitEdgeStep(grey, from, along, outward, length / 2, length - margin,
                                   band(corners[(k + 2) % 4] - to), blur_px);
    }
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

// Each corner of a tag's quad refined as the X-junction that the crossing
// squares make there; nullopt where none refines.
std::array<std::optional<Eigen::Vector2d>, 4> JunctionCorners(
    const cv::Mat& grey, const geometry::AprilGridSpec& grid,
    const std::array<Eigen::Vector2d, 4>& quad) {
  std::array<std::optional<Eigen::Vector2d>, 4> junctions;
  for (size_t k = 0; k < 4; ++k) {
    const double window =
        std::clamp(kWindowPerPure * PureRadiusBits(grid) * BitPx(quad, int(k), grid.border_bits),
                   kMinHalfWindowPx, kMaxHalfWindowPx);
    if (const auto junction =
            RefineSaddlePoint(grey, cv::Point2d(quad[k].x(), quad[k].y()), window)) {
      junctions[k] = Eigen::Vector2d(junction->pixel.x, junction->pixel.y);
    }
  }
  return junctions;
}

std::array<Eigen::Vector2d, 4> FittedOrQuad(
    const std::array<std::optional<Eigen::Vector2d>, 4>& fit,
    const std::array<Eigen::Vector2d, 4>& quad) {
  std::array<Eigen::Vector2d, 4> best;
  for (size_t k = 0; k < 4; ++k) best[k] = fit[k].value_or(quad[k]);
  return best;
}

cv::Mat BrightenMidTones(const cv::Mat& grey) {
  cv::Mat table(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i) {
    table.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(255 * std::pow(i / 255.0, kBrightenGamma));
  }
  cv::Mat brightened;
  cv::LUT(grey, table, brightened);
  return brightened;
}

absl::Status CheckSpec(const geometry::AprilGridSpec& grid, const DetectOptions& options) {
  if (grid.tag_cols < 1 || grid.tag_rows < 1 || grid.tag_cols * grid.tag_rows > kNumCodes) {
    return absl::InvalidArgumentError(
        fmt::format("aprilgrid of {}x{} tags: expected at least 1x1 and at most {} tags "
                    "(tag36h11's ids)",
                    grid.tag_cols, grid.tag_rows, kNumCodes));
  }
  if (!(grid.tag_spacing > 0)) {
    return absl::InvalidArgumentError(fmt::format(
        "aprilgrid tagSpacing {}: expected a positive fraction of the tag size", grid.tag_spacing));
  }
  if (options.min_tags < 1) {
    return absl::InvalidArgumentError(
        fmt::format("DetectOptions::min_tags {}: expected at least 1", options.min_tags));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<TargetDetection> DetectAprilGrid(const geometry::AprilGridSpec& grid,
                                                const cv::Mat& grey, const DetectOptions& options) {
  if (absl::Status valid = CheckSpec(grid, options); !valid.ok()) return valid;
  AprilTagOptions tag_options;
  tag_options.border_bits = grid.border_bits;
  tag_options.quad_decimate = options.apriltag_decimate;
  tag_options.nthreads = options.apriltag_threads;
  tag_options.refine_edges = true;
  tag_options.separate_touching_squares = true;
  absl::StatusOr<std::vector<AprilTagDetection>> found = DetectAprilTagsInMat(grey, tag_options);
  if (!found.ok()) return found.status();

  const int num_tags = grid.tag_cols * grid.tag_rows;
  TagsById on_board;
  std::vector<int> ignored, duplicated;
  for (const AprilTagDetection& tag : *found) {
    if (tag.id >= num_tags) {
      ignored.push_back(tag.id);
    } else if (!on_board.emplace(tag.id, tag).second) {
      duplicated.push_back(tag.id);
    }
  }
  std::sort(ignored.begin(), ignored.end());
  if (!duplicated.empty()) {
    std::sort(duplicated.begin(), duplicated.end());
    duplicated.erase(std::unique(duplicated.begin(), duplicated.end()), duplicated.end());
    return absl::NotFoundError(fmt::format(
        "aprilgrid tag id(s) {} seen more than once: a second board, or a copy of a tag, is in "
        "view; view rejected rather than mixing boards",
        fmt::join(duplicated, ", ")));
  }
  // The first pass's dilation parts most tags from their crossing squares,
  // not all: an edge whose white side faces down-right does not move, and
  // blur joins regions over more than a pixel. Where the board says a tag
  // should be but none was found, look again. On a board without the
  // squares the dilation only thinned the tags' borders (it loses small
  // 1-bit tags), so look again on the image as it is; with too few tags to
  // predict any, do that first. Tags found on brightened or painted images
  // have biased or bitten corners: only the X-junction refinement may place
  // them.
  AprilTagOptions again = tag_options;
  again.separate_touching_squares = false;
  auto look_again = [&](Recovery recovery) -> absl::Status {
    const cv::Mat image = recovery == Recovery::kPlain ? grey
                          : recovery == Recovery::kBrightened
                              ? BrightenMidTones(grey)
                              : PaintCrossingSquaresWhite(grey, grid, on_board);
    absl::StatusOr<std::vector<AprilTagDetection>> more = DetectAprilTagsInMat(image, again);
    if (!more.ok()) return more.status();
    for (const AprilTagDetection& tag : *more) {
      if (tag.id < num_tags) on_board.emplace(tag.id, tag);
    }
    return absl::OkStatus();
  };
  bool looked_plain = false;
  if (on_board.size() < 2) {
    if (absl::Status looked = look_again(Recovery::kPlain); !looked.ok()) return looked;
    looked_plain = true;
  }
  const bool crossing_squares = HasCrossingSquares(grey, grid, on_board);
  // A crossing square that the dilation did not part can merge into a tag's
  // quad and pull a corner pixels off, past the junction refinement's reach
  // (it finds the square's far corner, or nothing); only such a tag's
  // corners then stray from its border. Set aside, the tag counts as missing
  // and the recovery passes, which part the squares differently, can find
  // it again. Without the squares this check would only cost tags whose
  // bits are too small for its samples to clear the blur (~2 px at 60
  // degrees of tilt), which the library and the edge fit read right.
  const bool refine = options.saddle_refinement;
  std::map<int, std::array<std::optional<Eigen::Vector2d>, 4>> junctions;  // of tags kept
  std::set<int> misfits;  // found, but only with quads that stray from the tag's border
  auto set_aside_misfits = [&] {
    if (!crossing_squares) return;
    for (auto it = on_board.begin(); it != on_board.end();) {
      const auto& [id, tag] = *it;
      if (junctions.count(id) > 0) {
        ++it;
        continue;
      }
      const auto fit = refine ? JunctionCorners(grey, grid, tag.corners)
                              : std::array<std::optional<Eigen::Vector2d>, 4>{};
      if (EdgeSideErrors(grey, FittedOrQuad(fit, tag.corners), grid.border_bits) >
          kMaxEdgeSideErrors) {
        misfits.insert(id);
        it = on_board.erase(it);
      } else {
        junctions.emplace(id, fit);
        misfits.erase(id);
        ++it;
      }
    }
  };
  set_aside_misfits();
  bool painted_for_nothing = false;
  for (const Recovery recovery : crossing_squares ? std::span<const Recovery>(kSquaresRecovery)
                                                  : std::span<const Recovery>(kPlainRecovery)) {
    if (painted_for_nothing || (recovery == Recovery::kPlain && looked_plain) ||
        CountMissingInView(grid, on_board, grey.size()) == 0) {
      break;
    }
    const size_t kept_before = on_board.size();
    if (absl::Status looked = look_again(recovery); !looked.ok()) return looked;
    set_aside_misfits();
    painted_for_nothing = recovery == Recovery::kPainted && on_board.size() == kept_before;
  }
  std::set<int> found_ids = misfits;
  for (const auto& [id, tag] : on_board) found_ids.insert(id);
  if (int(found_ids.size()) < options.min_tags) {
    const std::string seen =
        found_ids.empty() ? "none" : fmt::format("{}", fmt::join(found_ids, ", "));
    return absl::NotFoundError(fmt::format(
        "too few tags of the {}x{} aprilgrid ({}-bit border) found: {} ({}), at least {} needed "
        "(DetectOptions::min_tags){}",
        grid.tag_cols, grid.tag_rows, grid.border_bits, found_ids.size(), seen, options.min_tags,
        ignored.empty()
            ? ""
            : fmt::format("; tags not on the board were seen: {}", fmt::join(ignored, ", "))));
  }

  TargetDetection detection;
  detection.method = "apriltag";
  if (!ignored.empty()) {
    detection.notes.push_back(fmt::format("ignored tags not on the {}x{} grid (ids >= {}): {}",
                                          grid.tag_cols, grid.tag_rows, num_tags,
                                          fmt::join(ignored, ", ")));
  }

  // Blur, across the tags' outer edges: black border inside, white gap outside.
  const double pure_bits = PureRadiusBits(grid);
  {
    std::vector<double> blur;
    const size_t stride = std::max<size_t>(1, 4 * on_board.size() / kBlurEdges);
    size_t edge = 0;
    for (const auto& [id, tag] : on_board) {
      for (int k = 0; k < 4; ++k, ++edge) {
        if (edge % stride != 0) continue;
        const double reach = 0.9 * pure_bits * BitPx(tag.corners, k, grid.border_bits);
        const auto sigma = EdgeBlurSigma(
            grey, cv::Point2d(tag.corners[size_t(k)].x(), tag.corners[size_t(k)].y()),
            cv::Point2d(tag.corners[size_t((k + 1) % 4)].x(), tag.corners[size_t((k + 1) % 4)].y()),
            reach);
        if (sigma) blur.push_back(*sigma);
      }
    }
    detection.edge_blur_px = Median(blur);
    if (options.max_edge_blur_px > 0 && !(detection.edge_blur_px <= options.max_edge_blur_px)) {
      return absl::NotFoundError(fmt::format(
          "aprilgrid found but too blurred to trust: edge spread {:.2f} px (Gaussian sigma), at "
          "most {:.2f} px accepted (DetectOptions::max_edge_blur_px); hold the board still and "
          "in focus",
          detection.edge_blur_px, options.max_edge_blur_px));
    }
  }

  // With crossing squares, each corner is refined as the X-junction they
  // make (above), and one that does not refine is dropped: the library's
  // quad can be a few pixels off there (a square the dilation did not part).
  // Without them, each corner is fitted to the tag's edges; where they do
  // not fit, the library's corner stays if its quad follows the tag's border
  // (near the image's edge, where the white around a tag is cut, it can be
  // pixels off). Without refinement every corner is the library's.
  if (refine) detection.method += crossing_squares ? "+saddle" : "+edges";
  const long num_corners = 4 * long(found_ids.size());
  long kept = 0, no_junction = 0, no_edges = 0;
  for (const auto& [id, tag] : on_board) {
    std::array<std::optional<Eigen::Vector2d>, 4> fit;
    bool library_corners_follow_border = !refine;
    if (crossing_squares) {
      fit = junctions.at(id);
    } else if (refine) {
      const double blur = std::isfinite(detection.edge_blur_px) ? detection.edge_blur_px : 1.0;
      fit = CornersFromEdges(grey, tag.corners, grid.border_bits, blur);
      if (!(fit[0] && fit[1] && fit[2] && fit[3])) {
        library_corners_follow_border = EdgeSideErrors(grey, tag.corners, grid.border_bits) == 0;
      }
    }
    const std::array<Eigen::Vector2d, 4> best = FittedOrQuad(fit, tag.corners);
    for (size_t k = 0; k < 4; ++k) {
      const int corner_id = 4 * id + int(k);
      if (fit[k] || library_corners_follow_border) {
        detection.corners.push_back({corner_id, best[k]});
        kept += refine && !fit[k];
      } else {
        ++(crossing_squares ? no_junction : no_edges);
      }
    }
  }
  if (kept > 0) {
    detection.notes.push_back(
        fmt::format("{} of {} tag corners kept the AprilTag library's estimate: their tag's edges "
                    "did not fit there",
                    kept, num_corners));
  }
  if (no_junction > 0) {
    detection.notes.push_back(
        fmt::format("{} of {} tag corners dropped: no X-junction where the board's crossing "
                    "squares should make one (a misfit quad, an occlusion or the image edge)",
                    no_junction, num_corners));
  }
  if (no_edges > 0) {
    detection.notes.push_back(fmt::format(
        "{} of {} tag corners dropped: their tag's edges did not fit there, and the library's "
        "quad does not follow the tag's border (at the image edge, or a misfit quad)",
        no_edges, num_corners));
  }
  if (!misfits.empty()) {
    detection.notes.push_back(fmt::format(
        "tag(s) {} dropped: their corners do not follow the tag's border (a misfit quad)",
        fmt::join(misfits, ", ")));
  }
  std::set<int> usable;
  for (const CornerObservation& corner : detection.corners) usable.insert(corner.corner_id / 4);
  if (int(usable.size()) < options.min_tags) {
    return absl::NotFoundError(fmt::format(
        "too few usable tags of the {}x{} aprilgrid: {} of {} found, at least {} needed "
        "(DetectOptions::min_tags): {}",
        grid.tag_cols, grid.tag_rows, usable.size(), found_ids.size(), options.min_tags,
        fmt::join(detection.notes, "; ")));
  }
  return detection;  // std::map kept the ids sorted
}

}  // namespace iris::calib
