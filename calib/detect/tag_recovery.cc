#include "tag_recovery.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <span>

#include "apriltag.h"
#include "edge_fit.h"
#include "saddle_refine.h"

namespace iris::calib {
namespace {

// When the board says tags in view were missed, the library looks again (see
// FindBoardTags). Where crossing squares touch the tags, on images that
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
// A tag with more samples than this on the wrong side of its edges
// (EdgeSideErrors) is a misfit.
constexpr int kMaxEdgeSideErrors = 0;
// A predicted tag counts as in view when its corners are this far inside.
constexpr double kInViewMarginPx = 8;
constexpr double kMinPredictedEdgePx = 12;
// The X-junction fit's disc: this fraction of the corner's pure radius.
constexpr double kWindowPerPure = 0.9;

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

// Each corner of a tag's quad refined as the X-junction that the crossing
// squares make there; nullopt where none refines.
CornerFits JunctionCorners(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                           const TagQuad& quad) {
  CornerFits junctions;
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

cv::Mat BrightenMidTones(const cv::Mat& grey) {
  cv::Mat table(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i) {
    table.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(255 * std::pow(i / 255.0, kBrightenGamma));
  }
  cv::Mat brightened;
  cv::LUT(grey, table, brightened);
  return brightened;
}

// The library as the first pass runs it: Kalibr's squares parted from the
// tags (separate_touching_squares).
AprilTagOptions FirstPassOptions(const geometry::AprilGridSpec& grid,
                                 const DetectOptions& options) {
  AprilTagOptions tag_options;
  tag_options.border_bits = grid.border_bits;
  tag_options.quad_decimate = options.apriltag_decimate;
  tag_options.nthreads = options.apriltag_threads;
  tag_options.refine_edges = true;
  tag_options.separate_touching_squares = true;
  return tag_options;
}

// The first pass's tags into `tags`: the board's by id, the others ignored.
absl::Status SortFirstPass(const std::vector<AprilTagDetection>& found, int num_tags,
                           BoardTags* tags) {
  std::vector<int> duplicated;
  for (const AprilTagDetection& tag : found) {
    if (tag.id >= num_tags) {
      tags->ignored.push_back(tag.id);
    } else if (!tags->on_board.emplace(tag.id, tag).second) {
      duplicated.push_back(tag.id);
    }
  }
  std::sort(tags->ignored.begin(), tags->ignored.end());
  if (!duplicated.empty()) {
    std::sort(duplicated.begin(), duplicated.end());
    duplicated.erase(std::unique(duplicated.begin(), duplicated.end()), duplicated.end());
    return absl::NotFoundError(fmt::format(
        "aprilgrid tag id(s) {} seen more than once: a second board, or a copy of a tag, is in "
        "view; view rejected rather than mixing boards",
        fmt::join(duplicated, ", ")));
  }
  return absl::OkStatus();
}

// The library once more, on the image `recovery` makes; the board's tags
// not yet found join `on_board`.
absl::Status LookAgain(Recovery recovery, const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                       const AprilTagOptions& again, TagsById* on_board) {
  const int num_tags = grid.tag_cols * grid.tag_rows;
  const cv::Mat image = recovery == Recovery::kPlain ? grey
                        : recovery == Recovery::kBrightened
                            ? BrightenMidTones(grey)
                            : PaintCrossingSquaresWhite(grey, grid, *on_board);
  absl::StatusOr<std::vector<AprilTagDetection>> more = DetectAprilTagsInMat(image, again);
  if (!more.ok()) return more.status();
  for (const AprilTagDetection& tag : *more) {
    if (tag.id < num_tags) on_board->emplace(tag.id, tag);
  }
  return absl::OkStatus();
}

// A crossing square that the dilation did not part can merge into a tag's
// quad and pull a corner pixels off, past the junction refinement's reach
// (it finds the square's far corner, or nothing); only such a tag's
// corners then stray from its border. Set aside, the tag counts as missing
// and the recovery passes, which part the squares differently, can find
// it again. Without the squares this check would only cost tags whose
// bits are too small for its samples to clear the blur (~2 px at 60
// degrees of tilt), which the library and the edge fit read right. Tags
// already checked (with junctions) are not checked again.
void SetAsideMisfits(const cv::Mat& grey, const geometry::AprilGridSpec& grid, bool refine,
                     BoardTags* tags) {
  if (!tags->crossing_squares) return;
  for (auto it = tags->on_board.begin(); it != tags->on_board.end();) {
    const auto& [id, tag] = *it;
    if (tags->junctions.count(id) > 0) {
      ++it;
      continue;
    }
    const CornerFits fit = refine ? JunctionCorners(grey, grid, tag.corners) : CornerFits{};
    if (EdgeSideErrors(grey, FittedOrQuad(fit, tag.corners), grid.border_bits) >
        kMaxEdgeSideErrors) {
      tags->misfits.insert(id);
      it = tags->on_board.erase(it);
    } else {
      tags->junctions.emplace(id, fit);
      tags->misfits.erase(id);
      ++it;
    }
  }
}

// The recovery passes while the board's homography says tags in view are
// missing: with crossing squares brightened, then painted (stopping when a
// painting finds nothing new); without them once on the plain image, unless
// that was done already.
absl::Status Recover(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                     const AprilTagOptions& again, bool refine, bool looked_plain,
                     BoardTags* tags) {
  bool painted_for_nothing = false;
  for (const Recovery recovery : tags->crossing_squares
                                     ? std::span<const Recovery>(kSquaresRecovery)
                                     : std::span<const Recovery>(kPlainRecovery)) {
    if (painted_for_nothing || (recovery == Recovery::kPlain && looked_plain) ||
        CountMissingInView(grid, tags->on_board, grey.size()) == 0) {
      break;
    }
    const size_t kept_before = tags->on_board.size();
    if (absl::Status looked = LookAgain(recovery, grey, grid, again, &tags->on_board);
        !looked.ok()) {
      return looked;
    }
    SetAsideMisfits(grey, grid, refine, tags);
    painted_for_nothing = recovery == Recovery::kPainted && tags->on_board.size() == kept_before;
  }
  return absl::OkStatus();
}

}  // namespace

// The first pass's dilation parts most tags from their crossing squares,
// not all: an edge whose white side faces down-right does not move, and
// blur joins regions over more than a pixel. Where the board says a tag
// should be but none was found, look again. On a board without the
// squares the dilation only thinned the tags' borders (it loses small
// 1-bit tags), so look again on the image as it is; with too few tags to
// predict any, do that first. Tags found on brightened or painted images
// have biased or bitten corners: only the X-junction refinement may place
// them.
absl::StatusOr<BoardTags> FindBoardTags(const geometry::AprilGridSpec& grid, const cv::Mat& grey,
                                        const DetectOptions& options) {
  const AprilTagOptions tag_options = FirstPassOptions(grid, options);
  absl::StatusOr<std::vector<AprilTagDetection>> found = DetectAprilTagsInMat(grey, tag_options);
  if (!found.ok()) return found.status();
  BoardTags tags;
  if (absl::Status sorted = SortFirstPass(*found, grid.tag_cols * grid.tag_rows, &tags);
      !sorted.ok()) {
    return sorted;
  }
  AprilTagOptions again = tag_options;
  again.separate_touching_squares = false;
  bool looked_plain = false;
  if (tags.on_board.size() < 2) {
    if (absl::Status looked = LookAgain(Recovery::kPlain, grey, grid, again, &tags.on_board);
        !looked.ok()) {
      return looked;
    }
    looked_plain = true;
  }
  tags.crossing_squares = HasCrossingSquares(grey, grid, tags.on_board);
  const bool refine = options.saddle_refinement;
  SetAsideMisfits(grey, grid, refine, &tags);
  if (absl::Status recovered = Recover(grey, grid, again, refine, looked_plain, &tags);
      !recovered.ok()) {
    return recovered;
  }
  return tags;
}

}  // namespace iris::calib
