// AprilTag grids in Kalibr's layout, in three stages.
//
// 1. The tags (tag_recovery.h): the AprilTag library's tag36h11 detector,
//    with the family widened to the board's black border (Kalibr prints 2
//    bits), on an image in which Kalibr's black squares at the gap crossings
//    no longer touch the tags (DetectAprilTags, separate_touching_squares).
//    The tags found tell whether the board has those squares (the grey
//    level in the middle of each). Where the board's homography says a tag
//    in view was still missed: with the squares (blur joins them over more
//    than a pixel), again on the image with its mid-tones brightened, then
//    with the crossing squares of the tags found painted white; without them
//    (the parting thins small tags' borders), on the image as it is, as the
//    library alone sees it. With the squares, a tag whose corners do not
//    follow its border (the library's quad was off by more than the
//    refinement reaches) is set aside, and may be found again by a later
//    pass.
// 2. The blur, across the tags' outer edges: black border inside, white gap
//    outside.
// 3. The corners: tag t's become ids 4t..4t+3. With the squares each is
//    refined as the X-junction they make; a corner without a junction is
//    dropped. Without them each is where the lines fitted to the tag's two
//    border edges beside it meet (edge_fit.h); where those do not fit (mostly
//    at the image's edge), the library's corner stays if its quad follows the
//    border, else the corner is dropped. `notes` says what was kept or
//    dropped.
#include "aprilgrid.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "edge_fit.h"
#include "sharpness.h"
#include "tag_layout.h"
#include "tag_recovery.h"

namespace iris::calib {
namespace {

constexpr int kNumCodes = 587;  // tag36h11's ids
constexpr int kBlurEdges = 16;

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

absl::Status TooFewTagsError(const geometry::AprilGridSpec& grid, const DetectOptions& options,
                             const std::set<int>& found_ids, const std::vector<int>& ignored) {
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

// Median edge spread over up to kBlurEdges of the tags' outer edges.
double TagEdgeBlur(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                   const TagsById& on_board) {
  const double pure_bits = PureRadiusBits(grid);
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
  return Median(blur);
}

// Corners that stage 3 kept from the library or dropped, per reason.
struct CornerCounts {
  long kept = 0, no_junction = 0, no_edges = 0;
};

// Stage 3 for one tag: its corners into `detection`. With crossing squares,
// each corner is the X-junction that stage 1 refined, and one that did not
// refine is dropped: the library's quad can be a few pixels off there (a
// square the dilation did not part). Without them, each corner is fitted to
// the tag's edges; where they do not fit, the library's corner stays if its
// quad follows the tag's border (near the image's edge, where the white
// around a tag is cut, it can be pixels off). Without refinement every
// corner is the library's.
void PlaceTagCorners(const cv::Mat& grey, const geometry::AprilGridSpec& grid,
                     const BoardTags& tags, bool refine, int id, const TagQuad& quad,
                     TargetDetection* detection, CornerCounts* counts) {
  CornerFits fit;
  bool library_corners_follow_border = !refine;
  if (tags.crossing_squares) {
    fit = tags.junctions.at(id);
  } else if (refine) {
    const double blur = std::isfinite(detection->edge_blur_px) ? detection->edge_blur_px : 1.0;
    fit = CornersFromEdges(grey, quad, grid.border_bits, blur);
    if (!(fit[0] && fit[1] && fit[2] && fit[3])) {
      library_corners_follow_border = EdgeSideErrors(grey, quad, grid.border_bits) == 0;
    }
  }
  const TagQuad best = FittedOrQuad(fit, quad);
  for (size_t k = 0; k < 4; ++k) {
    const int corner_id = 4 * id + int(k);
    if (fit[k] || library_corners_follow_border) {
      detection->corners.push_back({corner_id, best[k]});
      counts->kept += refine && !fit[k];
    } else {
      ++(tags.crossing_squares ? counts->no_junction : counts->no_edges);
    }
  }
}

void AddCornerNotes(const CornerCounts& counts, long num_corners, const std::set<int>& misfits,
                    TargetDetection* detection) {
  if (counts.kept > 0) {
    detection->notes.push_back(
        fmt::format("{} of {} tag corners kept the AprilTag library's estimate: their tag's edges "
                    "did not fit there",
                    counts.kept, num_corners));
  }
  if (counts.no_junction > 0) {
    detection->notes.push_back(
        fmt::format("{} of {} tag corners dropped: no X-junction where the board's crossing "
                    "squares should make one (a misfit quad, an occlusion or the image edge)",
                    counts.no_junction, num_corners));
  }
  if (counts.no_edges > 0) {
    detection->notes.push_back(fmt::format(
        "{} of {} tag corners dropped: their tag's edges did not fit there, and the library's "
        "quad does not follow the tag's border (at the image edge, or a misfit quad)",
        counts.no_edges, num_corners));
  }
  if (!misfits.empty()) {
    detection->notes.push_back(fmt::format(
        "tag(s) {} dropped: their corners do not follow the tag's border (a misfit quad)",
        fmt::join(misfits, ", ")));
  }
}

}  // namespace

absl::StatusOr<TargetDetection> DetectAprilGrid(const geometry::AprilGridSpec& grid,
                                                const cv::Mat& grey, const DetectOptions& options) {
  if (absl::Status valid = CheckSpec(grid, options); !valid.ok()) return valid;
  absl::StatusOr<BoardTags> tags = FindBoardTags(grid, grey, options);
  if (!tags.ok()) return tags.status();
  std::set<int> found_ids = tags->misfits;
  for (const auto& [id, tag] : tags->on_board) found_ids.insert(id);
  if (int(found_ids.size()) < options.min_tags) {
    return TooFewTagsError(grid, options, found_ids, tags->ignored);
  }

  TargetDetection detection;
  detection.method = "apriltag";
  if (!tags->ignored.empty()) {
    detection.notes.push_back(
        fmt::format("ignored tags not on the {}x{} grid (ids >= {}): {}", grid.tag_cols,
                    grid.tag_rows, grid.tag_cols * grid.tag_rows, fmt::join(tags->ignored, ", ")));
  }
  detection.edge_blur_px = TagEdgeBlur(grey, grid, tags->on_board);
  if (absl::Status sharp =
          CheckEdgeBlur("aprilgrid", detection.edge_blur_px, options.max_edge_blur_px);
      !sharp.ok()) {
    return sharp;
  }

  const bool refine = options.saddle_refinement;
  if (refine) detection.method += tags->crossing_squares ? "+saddle" : "+edges";
  CornerCounts counts;
  for (const auto& [id, tag] : tags->on_board) {
    PlaceTagCorners(grey, grid, *tags, refine, id, tag.corners, &detection, &counts);
  }
  AddCornerNotes(counts, 4 * long(found_ids.size()), tags->misfits, &detection);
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
