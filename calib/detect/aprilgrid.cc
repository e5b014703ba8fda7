#include "aprilgrid.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>

#include "apriltag.h"
#include "saddle_refine.h"
#include "sharpness.h"

namespace iris::calib {
namespace {

constexpr int kDataBits = 6;    // tag36h11's data bits per side
constexpr int kNumCodes = 587;  // tag36h11's ids
constexpr double kWindowPerPure = 0.9;
constexpr double kMinHalfWindowPx = 2;
constexpr double kMaxHalfWindowPx = 16;
constexpr int kBlurEdges = 16;
// When the board says tags in view were missed, the library looks again on
// images that part tags from crossing squares differently (see
// DetectAprilGrid): brightened mid-tones, then the squares of the tags found
// so far painted out (twice).
enum class Recovery { kBrightened, kPainted };
constexpr Recovery kRecoveryPasses[] = {Recovery::kBrightened, Recovery::kPainted,
                                        Recovery::kPainted};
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
// plain tag on white for the library.
cv::Mat PaintCrossingSquaresWhite(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                                  const TagsById& found) {
  cv::Mat painted = grey.clone();
  const float gap = float(grid.tag_spacing);  // in tag edges
  const std::vector<cv::Point2f> unit = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  for (const auto& [id, tag] : found) {
    std::vector<cv::Point2f> quad;
    for (const auto& corner : tag.corners) quad.push_back(ToCv(corner));
    const cv::Mat image_from_tag = cv::getPerspectiveTransform(unit, quad);
    for (const cv::Point2f& origin :
         {cv::Point2f(-gap, -gap), cv::Point2f(1, -gap), cv::Point2f(1, 1), cv::Point2f(-gap, 1)}) {
      const std::vector<cv::Point2f> square = {origin, origin + cv::Point2f(gap, 0),
                                               origin + cv::Point2f(gap, gap),
                                               origin + cv::Point2f(0, gap)};
      std::vector<cv::Point2f> in_image;
      cv::perspectiveTransform(square, in_image, image_from_tag);
      const cv::Point2f centre = (in_image[0] + in_image[1] + in_image[2] + in_image[3]) * 0.25f;
      std::vector<cv::Point> grown;
      for (const cv::Point2f& p : in_image) {
        const cv::Point2f out = p - centre;
        const float length = std::max(1e-3f, std::hypot(out.x, out.y));
        const cv::Point2f q = centre + out * ((length + 1.5f) / length);
        grown.emplace_back(int(std::lround(q.x)), int(std::lround(q.y)));
      }
      cv::fillConvexPoly(painted, grown, cv::Scalar(255));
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
  // should be but none was found, look again. Tags found then have corners
  // biased by the brightening or bitten by the paint: only the refinement may
  // place them.
  std::set<int> exact;
  for (const auto& [id, tag] : on_board) exact.insert(id);
  AprilTagOptions again = tag_options;
  again.separate_touching_squares = false;
  bool painted_for_nothing = false;
  for (const Recovery recovery : kRecoveryPasses) {
    if (painted_for_nothing || CountMissingInView(grid, on_board, grey.size()) == 0) break;
    absl::StatusOr<std::vector<AprilTagDetection>> more = DetectAprilTagsInMat(
        recovery == Recovery::kBrightened ? BrightenMidTones(grey)
                                          : PaintCrossingSquaresWhite(grey, grid, on_board),
        again);
    if (!more.ok()) return more.status();
    int added = 0;
    for (const AprilTagDetection& tag : *more) {
      if (tag.id < num_tags && on_board.emplace(tag.id, tag).second) ++added;
    }
    painted_for_nothing = recovery == Recovery::kPainted && added == 0;
  }
  if (int(on_board.size()) < options.min_tags) {
    std::string seen = on_board.empty() ? "none" : "";
    for (const auto& [id, tag] : on_board)
      seen += fmt::format("{}{}", seen.empty() ? "" : ", ", id);
    return absl::NotFoundError(fmt::format(
        "too few tags of the {}x{} aprilgrid ({}-bit border) found: {} ({}), at least {} needed "
        "(DetectOptions::min_tags){}",
        grid.tag_cols, grid.tag_rows, grid.border_bits, on_board.size(), seen, options.min_tags,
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

  // Each corner an X-junction where a crossing square touches it. On a board
  // printed with the squares (most corners refine) a corner that does not
  // is dropped: the library's quad can be a few pixels off there (a square
  // the dilation did not part). On a board without them a corner keeps the
  // library's estimate if the first pass found it (its dilation undone
  // exactly). Without refinement every corner is the library's.
  struct TagFit {
    int id;
    const AprilTagDetection* tag;
    bool exact;
    std::array<std::optional<Eigen::Vector2d>, 4> fit;
  };
  std::vector<TagFit> fits;
  long junctions = 0;
  for (const auto& [id, tag] : on_board) {
    TagFit& tag_fit = fits.emplace_back(TagFit{id, &tag, exact.count(id) > 0, {}});
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d& corner = tag.corners[size_t(k)];
      const double window =
          std::clamp(kWindowPerPure * pure_bits * BitPx(tag.corners, k, grid.border_bits),
                     kMinHalfWindowPx, kMaxHalfWindowPx);
      if (!options.saddle_refinement) continue;
      if (const auto fit = RefineSaddlePoint(grey, cv::Point2d(corner.x(), corner.y()), window)) {
        tag_fit.fit[size_t(k)] = Eigen::Vector2d(fit->pixel.x, fit->pixel.y);
        ++junctions;
      }
    }
  }
  const long num_corners = 4 * long(fits.size());
  const bool crossing_squares = 2 * junctions > num_corners;
  detection.method += crossing_squares ? "+saddle" : "";
  long kept = 0, dropped = 0;
  std::vector<int> unreadable;
  for (const TagFit& tag_fit : fits) {
    std::array<Eigen::Vector2d, 4> best;
    for (size_t k = 0; k < 4; ++k) best[k] = tag_fit.fit[k].value_or(tag_fit.tag->corners[k]);
    if (EdgeSideErrors(grey, best, grid.border_bits) > kMaxEdgeSideErrors) {
      unreadable.push_back(tag_fit.id);
      continue;
    }
    for (size_t k = 0; k < 4; ++k) {
      const int corner_id = 4 * tag_fit.id + int(k);
      if (tag_fit.fit[k]) {
        detection.corners.push_back({corner_id, *tag_fit.fit[k]});
      } else if (!options.saddle_refinement) {
        detection.corners.push_back({corner_id, tag_fit.tag->corners[k]});
      } else if (!crossing_squares && tag_fit.exact) {
        detection.corners.push_back({corner_id, tag_fit.tag->corners[k]});
        ++kept;
      } else {
        ++dropped;
      }
    }
  }
  if (kept > 0) {
    detection.notes.push_back(
        fmt::format("{} of {} tag corners kept the AprilTag library's estimate: no X-junction "
                    "(black crossing square) around them",
                    kept, num_corners));
  }
  if (dropped > 0) {
    detection.notes.push_back(fmt::format(
        "{} of {} tag corners dropped: no X-junction {}", dropped, num_corners,
        crossing_squares ? "where the board's crossing squares should make one (a misfit quad, "
                           "an occlusion or the image edge)"
                         : "to refine a corner found on a brightened or painted image"));
  }
  if (!unreadable.empty()) {
    detection.notes.push_back(fmt::format(
        "tag(s) {} dropped: their corners do not follow the tag's border (a misfit quad)",
        fmt::join(unreadable, ", ")));
  }
  std::set<int> usable;
  for (const CornerObservation& corner : detection.corners) usable.insert(corner.corner_id / 4);
  if (int(usable.size()) < options.min_tags) {
    return absl::NotFoundError(fmt::format(
        "too few usable tags of the {}x{} aprilgrid: {} of {} found, at least {} needed "
        "(DetectOptions::min_tags): {}",
        grid.tag_cols, grid.tag_rows, usable.size(), on_board.size(), options.min_tags,
        fmt::join(detection.notes, "; ")));
  }
  return detection;  // std::map kept the ids sorted
}

}  // namespace iris::calib
