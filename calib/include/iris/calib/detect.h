// Finding the target's corners in an image.
//
// Corners come out in the target's ids (geometry/target.h) and the pixel
// convention of docs/CONVENTIONS.md, whatever the board's orientation in the
// image, so views can be combined directly.
//
// Checkerboards: OpenCV's classic detector (+ cornerSubPix), then the
// sector-based one where it fails; the grid is put into target ids by the
// printed side's handedness and the square colours, checked for a consistent
// layout, measured for blur, and each corner refined by the point symmetry of
// its X-junction (calib/detect/saddle_refine.h). The classic detector sees
// the image as it is, then where that fails with its local contrast
// stretched (so that a faint print, light falling off across the board or a
// bright patch leave full-contrast squares), at the scale the squares'
// measured width needs: boards whose squares are under 14 px are searched
// stretched at twice the size, and those under 7 px by the sector-based
// detector alone. Corners that are no junction of the board (more than
// 4.5 px off the grid of the others, as under a glare patch) are dropped,
// with a note (bench/robustness_bench.cc, README: Robustness).
//
// AprilTag grids: the AprilTag library's tag36h11 detector, with the family
// widened to the board's black border (Kalibr prints 2 bits), and passes
// that look again where the board says tags in view were missed
// (calib/detect/aprilgrid.cc tells how). Tag t's corners become ids
// 4t..4t+3, refined (saddle_refinement) as the X-junctions of Kalibr's
// crossing squares or, on boards without them, where the tag's border edges
// meet. Corners and tags that cannot be placed reliably are dropped; `notes`
// says what was kept or dropped.
//
// ChArUco boards: OpenCV 4.6's ArUco marker detector (cv::aruco::detectMarkers
// with its default parameters, as OpenCV's ChArUco tutorial runs it) finds
// the markers; a marker that its found neighbours on the board contradict
// is dropped. Each inner corner with at least one of its two markers found
// is put by the homography of their corners, and refined as the X-junction
// the four squares make, over a disc that stays clear of both markers
// (calib/detect/saddle_refine.h); if the fit fails from there, it is tried
// again from cv::cornerSubPix's estimate. A corner the fit never places is
// dropped, unless both its markers were found (OpenCV's own criterion,
// interpolateCornersCharuco's minMarkers = 2): then cornerSubPix's estimate
// stays, and `notes` says so. So partial and occluded boards give every
// corner whose markers are in view. Unlike OpenCV 4.6's
// interpolateCornersCharuco, corners carry no +0.5 px shift
// (opencv/opencv#25539). Both layouts of boards with an even row count are
// read (geometry::CharucoSpec::legacy_pattern says which was printed).
//
// Example:
//   geometry::TargetSpec target = *geometry::LoadTargetYaml("target.yaml");
//   GreyImage image{frame.width, frame.height, frame.stride, frame.data.get()};
//   absl::StatusOr<TargetDetection> found = DetectTarget(target, image);
//   if (!found.ok()) {
//     fmt::print("skipped: {}\n", std::string(found.status().message()));
//   } else {
//     views.push_back({name, found->corners});
//   }
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/geometry/target.h"

namespace iris::calib {

// 8-bit grey pixels, borrowed for the call.
struct GreyImage {
  int width = 0;
  int height = 0;
  int stride = 0;  // bytes per row
  const uint8_t* pixels = nullptr;
};

struct DetectOptions {
  // Checkerboards: OpenCV's classic detector (on a copy halved until its
  // shorter side is under 960 px, or less for small squares; whole boards
  // only), then the sector-based one (findChessboardCornersSB: more robust,
  // far slower, as iris_detect_bench shows; first with its default flags,
  // then normalised and exhaustive) where it fails, as on every view with
  // part of the board out of sight. Turn it off for live previews.
  bool sector_based_fallback = true;
  // Refine each corner by the point symmetry of its X-junction (checkerboard
  // corners; aprilgrid tag corners that touch a black crossing square), and
  // aprilgrid tag corners without a crossing square by their tag's edges.
  bool saddle_refinement = true;
  // Reject a view whose edges spread wider than this: the Gaussian sigma, in
  // pixels, that would give the median 10-90% edge width, the pixel's own
  // footprint included (a sharp image reads ~0.6-0.9; OpenCV's sample views
  // 0.86-1.12). Blur means motion or defocus; the saddle fit itself stays
  // within 0.022 px RMS up to a sigma of 2.5 on the simulator, cornerSubPix
  // alone does not (0.18 px). 0 disables.
  double max_edge_blur_px = 2.5;

  // AprilTag grids.
  float apriltag_decimate = 2;  // quads found at 1/2 resolution, then refined at full
  // The AprilTag library's clustering shares a union-find between its
  // worker threads without locks (AprilRobotics/apriltag#387, open); a test
  // calling it with 2 threads crashed once in CI. One thread until it is fixed.
  int apriltag_threads = 1;
  int min_tags = 4;  // fewer board tags than this: the view is rejected (Kalibr's default)

  // ChArUco boards: fewer corners than this and the view is rejected (four
  // are needed for a board pose).
  int min_charuco_corners = 4;
};

struct TargetDetection {
  std::vector<CornerObservation> corners;  // sorted by corner id
  // "classic+saddle", "sector-based+saddle", "apriltag+saddle", "apriltag+edges",
  // "aruco+saddle", ...
  std::string method;
  double edge_blur_px = 0;  // as DetectOptions::max_edge_blur_px, median over the board
  // What a person should know about an accepted view: tags not on the board
  // that were ignored, corners the refinement left alone or dropped.
  std::vector<std::string> notes;
};

// Errors (the message says what was wrong, with the values):
// - NotFound: the view gives no trustworthy target: no board; a checkerboard
//   not wholly in view; a detection that is mis-ordered, mirrored or
//   ambiguous in orientation (a board with cols + rows even rolled near 90
//   degrees); edges blurred beyond max_edge_blur_px; an aprilgrid with fewer
//   than min_tags tags of the board; or an aprilgrid tag id seen twice: a
//   second board (or a copy of a tag) is in view, and rather than guess which
//   tags belong together the view is rejected; likewise a charuco marker id
//   seen twice; a charuco board with fewer than min_charuco_corners corners.
// - InvalidArgument: a bad image or target (sizes, border bits), or options
//   out of range.
// Aprilgrid tags whose id is beyond the grid (>= tag_cols * tag_rows), and
// charuco markers beyond the board's, are ignored and listed in `notes`.
absl::StatusOr<TargetDetection> DetectTarget(const geometry::TargetSpec& target,
                                             const GreyImage& image,
                                             const DetectOptions& options = {});

// Loose tag36h11 tags, through the AprilTag library. The defaults are the
// library's own (apriltag_detector_create), so that its published results
// can be reproduced.
struct AprilTagOptions {
  // Width of the tags' black border in bits: 1 for the stock family, 2 as
  // Kalibr prints its grids. The library decodes one width per family; a
  // family is built for this one.
  int border_bits = 1;
  float quad_decimate = 2;   // quads searched on an image decimated by this
  float quad_sigma = 0;      // Gaussian blur of the quad-search image, px
  bool refine_edges = true;  // snap the quads' edges to the full-resolution gradient
  double decode_sharpening = 0.25;
  int nthreads = 1;
  // Kalibr's grids put black squares at the gap crossings, touching each
  // tag's corners; the library's segmentation then merges tags and squares
  // into one region and finds few tags. With this set, the image the library
  // sees is dilated (a 2x2 grey-level maximum), which parts regions that
  // touch at a corner, and the quads' edges are moved back out by the
  // dilation's known shift. It costs one more pass over the image; black
  // features shrink by a pixel, so tags need bits of ~3 px or more.
  bool separate_touching_squares = false;
};

struct AprilTagDetection {
  int id = 0;
  int hamming = 0;            // bits corrected
  float decision_margin = 0;  // the library's decoding quality measure
  // The library's order (counter-clockwise in the image: the printed tag's
  // bottom-left, bottom-right, top-right, top-left), in Iris's pixel
  // convention: the library's own coordinates minus 0.5 (its pixel centres
  // are at +0.5, docs/CONVENTIONS.md).
  std::array<Eigen::Vector2d, 4> corners;
};

// All tags found, in the library's order (no two the same unless the image
// shows a tag twice). InvalidArgument for a bad image (or one of 32768 pixels
// or more a side, the library's limit) or options out of range (border_bits
// 1..4, quad_decimate >= 1, nthreads 1..64).
//
// Thread-safe: library detectors (each ~0.1 s to build and tens of MB of
// decoding tables) are pooled per border width and reused across calls.
absl::StatusOr<std::vector<AprilTagDetection>> DetectAprilTags(const GreyImage& image,
                                                               const AprilTagOptions& options = {});

}  // namespace iris::calib
