#include "charuco.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <vector>

#include "saddle_refine.h"
#include "sharpness.h"

namespace iris::calib {
namespace {

// The saddle fit's disc stays this fraction of the way from the corner to
// the nearest marker (the two white squares' markers bound the junction's
// pure region), within k{Min,Max}HalfWindowPx (saddle_refine.h).
constexpr double kWindowPerPure = 0.9;
// Room kept between the window and the image edge: the fit presmooths its
// patch (sigma 1 px, three sigmas of taps).
constexpr double kImageRoomPx = 4;
// Two found markers beside one corner must put it within this many local
// square sizes of each other, and a marker must put a found neighbour's
// corners within this many of where that neighbour was found: a marker read
// with another board's id, or on another board, lands whole squares away,
// while blur and tilt move true markers' corners by a few pixels (0.15
// squares dropped corners OpenCV reports on the simulator's blurred views).
constexpr double kMaxCornerDisagreementSquares = 0.5;
constexpr double kMaxNeighbourMisfitSquares = 0.5;
// Edges sampled for the blur measure, as for checkerboards.
constexpr int kBlurEdges = 16;
constexpr double kBlurAlongStepPx = 2;
// As cv::aruco::interpolateCornersCharuco: corners this close to the image
// edge are not reported.
constexpr double kMinDistToBorderPx = 2;

struct FoundMarker {
  int id = 0;
  std::array<cv::Point2f, 4>
      corners;                   // OpenCV's order: top-left, top-right, bottom-right, bottom-left
  cv::Matx33d image_from_board;  // from the marker's own four corners
};

cv::Point2d Apply(const cv::Matx33d& h, double x, double y) {
  const cv::Vec3d p = h * cv::Vec3d(x, y, 1);
  return {p[0] / p[2], p[1] / p[2]};
}

std::vector<cv::Point2f> BoardCorners(const geometry::CharucoSpec& board, int marker_id) {
  std::vector<cv::Point2f> points;
  for (const auto& corner : board.MarkerCornersInBoard(marker_id)) {
    points.emplace_back(float(corner[0]), float(corner[1]));
  }
  return points;
}

double DistanceToSegment(const cv::Point2d& p, const cv::Point2d& a, const cv::Point2d& b) {
  const cv::Point2d ab = b - a;
  const double length2 = ab.dot(ab);
  const double t = length2 > 0 ? std::clamp((p - a).dot(ab) / length2, 0.0, 1.0) : 0.0;
  return cv::norm(p - (a + t * ab));
}

// The image size of one board square near marker `m`, in pixels.
double SquarePx(const geometry::CharucoSpec& board, const FoundMarker& m) {
  double edges = 0;
  for (size_t k = 0; k < 4; ++k) edges += cv::norm(m.corners[(k + 1) % 4] - m.corners[k]);
  return edges / 4 * board.square_size_m / board.marker_size_m;
}

// The markers that their found diagonal neighbours on the board (the
// markers sharing a chessboard corner with them) contradict: a marker's
// homography must put a neighbour's centre where it was found. A marker is
// contradicted when more neighbours disagree than agree (an isolated one has
// no evidence against it).
std::vector<int> ContradictedMarkers(const geometry::CharucoSpec& board,
                                     const std::map<int, FoundMarker>& markers) {
  std::vector<int> contradicted;
  for (const auto& [id, m] : markers) {
    const auto [col, row] = board.MarkerSquare(id);
    const double tolerance = kMaxNeighbourMisfitSquares * SquarePx(board, m);
    int agree = 0, disagree = 0;
    for (const auto& [dc, dr] :
         {std::pair{-1, -1}, std::pair{1, -1}, std::pair{-1, 1}, std::pair{1, 1}}) {
      const auto other = markers.find(board.MarkerIdAt(col + dc, row + dr));
      if (other == markers.end()) continue;
      cv::Point2d found(0, 0), predicted(0, 0);
      for (const cv::Point2f& corner : BoardCorners(board, other->first)) {
        predicted += 0.25 * Apply(m.image_from_board, corner.x, corner.y);
      }
      for (const cv::Point2f& corner : other->second.corners) found += 0.25 * cv::Point2d(corner);
      ++(cv::norm(predicted - found) <= tolerance ? agree : disagree);
    }
    if (disagree > agree) contradicted.push_back(id);
  }
  return contradicted;
}

// Where the found markers say the board has the other layout of an even row
// count (geometry::CharucoSpec::legacy_pattern): read with the wrong one,
// the markers at the ends of the rows land squares away from their
// neighbours (the rest only shift by a square, which no single marker can
// tell), while every marker fits the right one.
std::optional<bool> OtherLayoutFits(const geometry::CharucoSpec& board,
                                    const std::vector<FoundMarker>& found, int contradicted) {
  if (board.squares_y % 2 != 0 || contradicted < 2) return std::nullopt;
  geometry::CharucoSpec other = board;
  other.legacy_pattern = !board.legacy_pattern;
  std::map<int, FoundMarker> markers;
  for (FoundMarker m : found) {
    if (m.id >= other.NumMarkers()) return std::nullopt;
    m.image_from_board = cv::Matx33d(cv::getPerspectiveTransform(
        BoardCorners(other, m.id), std::vector<cv::Point2f>(m.corners.begin(), m.corners.end()),
        cv::DECOMP_LU));
    markers.emplace(m.id, m);
  }
  if (!ContradictedMarkers(other, markers).empty()) return std::nullopt;
  return other.legacy_pattern;
}

// Median edge spread over up to kBlurEdges chessboard square edges between
// found corners (black square on one side, the white margin around a marker
// on the other), or, with no two neighbouring corners, over the markers'
// outer edges (their one-bit black border inside, the white margin outside).
double BoardEdgeBlur(const cv::Mat& grey, const geometry::CharucoSpec& board,
                     const std::map<int, cv::Point2f>& corners,
                     const std::map<int, FoundMarker>& markers, int marker_bits) {
  const int cols = board.squares_x - 1;
  const double margin_fraction =
      (board.square_size_m - board.marker_size_m) / 2 / board.square_size_m;
  std::vector<std::pair<cv::Point2d, cv::Point2d>> edges;
  std::vector<double> reaches;
  for (const auto& [id, a] : corners) {
    for (const int next : {id % cols + 1 < cols ? id + 1 : -1, id + cols}) {
      const auto b = corners.find(next);
      if (next < 0 || b == corners.end()) continue;
      edges.emplace_back(a, b->second);
      reaches.push_back(0.9 * margin_fraction * cv::norm(b->second - a));
    }
  }
  if (edges.empty()) {
    for (const auto& [id, m] : markers) {
      for (size_t k = 0; k < 4; ++k) {
        const cv::Point2d a = m.corners[k], b = m.corners[(k + 1) % 4];
        const double length = cv::norm(b - a);
        const double bit = length / (marker_bits + 2);
        const double margin =
            length * (board.square_size_m - board.marker_size_m) / 2 / board.marker_size_m;
        edges.emplace_back(a, b);
        reaches.push_back(0.9 * std::min(bit, margin));
      }
    }
  }
  const size_t stride = std::max<size_t>(1, edges.size() / kBlurEdges);
  std::vector<double> blur;
  for (size_t k = stride / 2; k < edges.size(); k += stride) {
    const auto sigma = EdgeBlurSigma(grey, edges[k].first, edges[k].second, reaches[k],
                                     /*min_step=*/20, kBlurAlongStepPx);
    if (sigma) blur.push_back(*sigma);
  }
  return Median(blur);
}

struct FoundMarkers {
  std::map<int, FoundMarker> by_id;  // the board's
  std::vector<int> ignored;          // ids beyond the board's, sorted
};

// OpenCV's default parameters, as its ChArUco tutorial detects markers: the
// corners Iris reports are then never fewer than OpenCV's. NotFound when a
// board marker id is seen twice.
absl::StatusOr<FoundMarkers> FindMarkers(const geometry::CharucoSpec& board, const cv::Mat& grey,
                                         const geometry::ArucoDictionary& dictionary) {
  const cv::Ptr<cv::aruco::Dictionary> markers_dictionary = cv::aruco::getPredefinedDictionary(
      cv::aruco::PREDEFINED_DICTIONARY_NAME(dictionary.opencv_id));
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(grey, markers_dictionary, marker_corners, marker_ids,
                           cv::aruco::DetectorParameters::create());
  const int num_markers = board.NumMarkers();
  FoundMarkers found;
  std::vector<int> duplicated;
  for (size_t i = 0; i < marker_ids.size(); ++i) {
    const int id = marker_ids[i];
    if (id < 0 || id >= num_markers) {
      found.ignored.push_back(id);
      continue;
    }
    FoundMarker m;
    m.id = id;
    std::copy(marker_corners[i].begin(), marker_corners[i].end(), m.corners.begin());
    m.image_from_board = cv::Matx33d(
        cv::getPerspectiveTransform(BoardCorners(board, id), marker_corners[i], cv::DECOMP_LU));
    if (!found.by_id.emplace(id, m).second) duplicated.push_back(id);
  }
  std::sort(found.ignored.begin(), found.ignored.end());
  if (!duplicated.empty()) {
    std::sort(duplicated.begin(), duplicated.end());
    duplicated.erase(std::unique(duplicated.begin(), duplicated.end()), duplicated.end());
    return absl::NotFoundError(fmt::format(
        "charuco marker id(s) {} seen more than once: a second board, or a copy of a marker, is "
        "in view; view rejected rather than mixing boards",
        fmt::join(duplicated, ", ")));
  }
  return found;
}

// The markers that their neighbours contradict, dropped from `markers`;
// NotFound when they say the board has the other layout.
absl::StatusOr<std::vector<int>> DropContradictedMarkers(const geometry::CharucoSpec& board,
                                                         std::map<int, FoundMarker>* markers) {
  const std::vector<int> contradicted = ContradictedMarkers(board, *markers);
  if (contradicted.empty()) return contradicted;
  std::vector<FoundMarker> found;
  for (const auto& [id, m] : *markers) found.push_back(m);
  if (const std::optional<bool> legacy = OtherLayoutFits(board, found, int(contradicted.size()))) {
    return absl::NotFoundError(fmt::format(
        "the {}x{} charuco board's markers fit the other layout of boards with an even row "
        "count: set legacyPattern: {} in target.yaml ({} markers contradict their neighbours "
        "as read now)",
        board.squares_x, board.squares_y, *legacy ? "true" : "false", contradicted.size()));
  }
  for (const int id : contradicted) markers->erase(id);
  return contradicted;
}

// Where the markers found beside a corner put it (`in_board`): the
// homography of the first one, or of both when two were found; nullopt when
// two put it more than kMaxCornerDisagreementSquares apart.
std::optional<cv::Matx33d> CornerHomography(const geometry::CharucoSpec& board,
                                            const std::vector<const FoundMarker*>& found,
                                            const std::array<double, 3>& in_board) {
  cv::Matx33d image_from_board = found.front()->image_from_board;
  if (found.size() < 2) return image_from_board;
  const double square_px = SquarePx(board, *found.front());
  const cv::Point2d a = Apply(found[0]->image_from_board, in_board[0], in_board[1]);
  const cv::Point2d b = Apply(found[1]->image_from_board, in_board[0], in_board[1]);
  if (cv::norm(a - b) > kMaxCornerDisagreementSquares * square_px) return std::nullopt;
  std::vector<cv::Point2f> from, to;
  for (const FoundMarker* m : found) {
    const std::vector<cv::Point2f> marker_in_board = BoardCorners(board, m->id);
    from.insert(from.end(), marker_in_board.begin(), marker_in_board.end());
    to.insert(to.end(), m->corners.begin(), m->corners.end());
  }
  const cv::Mat both = cv::findHomography(from, to, 0);
  if (!both.empty()) image_from_board = cv::Matx33d(both);
  return image_from_board;
}

// The distance from `start` to the nearest outline of the markers `beside`
// it, as `image_from_board` puts them: the junction's pure radius.
double PureRadiusPx(const geometry::CharucoSpec& board, const std::vector<int>& beside,
                    const cv::Matx33d& image_from_board, const cv::Point2d& start) {
  double pure = INFINITY;
  for (const int marker_id : beside) {
    const std::vector<cv::Point2f> outline = BoardCorners(board, marker_id);
    for (size_t k = 0; k < 4; ++k) {
      pure = std::min(pure,
                      DistanceToSegment(
                          start, Apply(image_from_board, outline[k].x, outline[k].y),
                          Apply(image_from_board, outline[(k + 1) % 4].x, outline[(k + 1) % 4].y)));
    }
  }
  return pure;
}

// Corners dropped because their markers disagree, and kept at cornerSubPix's
// estimate.
struct CornerCounts {
  long disagreeing = 0, kept_subpix = 0;
};

// Inner corner (c, r) from the markers beside it: the homography of their
// corners puts it (and both markers' outlines, which bound the window),
// then the X-junction fit places it; into `corners` unless it is dropped.
void PlaceCorner(const cv::Mat& grey, const geometry::CharucoSpec& board,
                 const geometry::TargetSpec& target, const std::map<int, FoundMarker>& markers,
                 const DetectOptions& options, int c, int r, std::map<int, cv::Point2f>* corners,
                 CornerCounts* counts) {
  std::vector<int> beside;  // the two markers in the white squares touching the corner
  for (const auto& [sc, sr] :
       {std::pair{c, r}, std::pair{c + 1, r}, std::pair{c, r + 1}, std::pair{c + 1, r + 1}}) {
    if (const int id = board.MarkerIdAt(sc, sr); id >= 0) beside.push_back(id);
  }
  std::vector<const FoundMarker*> found;
  for (const int id : beside) {
    if (const auto it = markers.find(id); it != markers.end()) found.push_back(&it->second);
  }
  if (found.empty()) return;
  const int id = r * (board.squares_x - 1) + c;
  const auto in_board = target.CornerInBoard(id);
  const std::optional<cv::Matx33d> image_from_board = CornerHomography(board, found, in_board);
  if (!image_from_board) {
    ++counts->disagreeing;
    return;
  }
  const cv::Point2d start = Apply(*image_from_board, in_board[0], in_board[1]);
  const double room =
      std::min({start.x, start.y, grey.cols - 1 - start.x, grey.rows - 1 - start.y});
  if (!(room >= kMinDistToBorderPx)) return;
  const double pure = PureRadiusPx(board, beside, *image_from_board, start);
  const double window = std::min({kWindowPerPure * pure, kMaxHalfWindowPx, room - kImageRoomPx});
  // What OpenCV would report, and where the fit starts when the homography's
  // prediction is too far off for it.
  std::vector<cv::Point2f> subpix = {cv::Point2f(start)};
  const int subpix_half = std::max(1, int(std::floor(kWindowPerPure * pure)));
  cv::cornerSubPix(grey, subpix, cv::Size(subpix_half, subpix_half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::MAX_ITER | cv::TermCriteria::EPS, 30, 0.1));
  std::optional<SaddleFit> fit;
  if (options.saddle_refinement && window >= kMinHalfWindowPx) {
    fit = RefineSaddlePoint(grey, start, window);
    if (!fit) fit = RefineSaddlePoint(grey, cv::Point2d(subpix[0]), window);
  }
  if (fit) {
    (*corners)[id] = cv::Point2f(fit->pixel);
  } else if (found.size() == 2) {
    // Both markers found: OpenCV would report it, refined by cornerSubPix alone.
    (*corners)[id] = subpix[0];
    counts->kept_subpix += options.saddle_refinement;
  }
}

}  // namespace

absl::StatusOr<TargetDetection> DetectCharuco(const geometry::CharucoSpec& board,
                                              const cv::Mat& grey, const DetectOptions& options) {
  if (absl::Status valid = geometry::CheckCharucoSpec(board); !valid.ok()) return valid;
  if (options.min_charuco_corners < 1) {
    return absl::InvalidArgumentError(fmt::format(
        "DetectOptions::min_charuco_corners {}: expected at least 1", options.min_charuco_corners));
  }
  const geometry::ArucoDictionary* dictionary = geometry::FindArucoDictionary(board.dictionary);
  absl::StatusOr<FoundMarkers> found = FindMarkers(board, grey, *dictionary);
  if (!found.ok()) return found.status();
  std::map<int, FoundMarker>& markers = found->by_id;
  const std::vector<int>& ignored = found->ignored;
  const absl::StatusOr<std::vector<int>> contradicted = DropContradictedMarkers(board, &markers);
  if (!contradicted.ok()) return contradicted.status();

  const int num_markers = board.NumMarkers();
  TargetDetection detection;
  detection.method = options.saddle_refinement ? "aruco+saddle" : "aruco+cornerSubPix";
  if (!ignored.empty()) {
    detection.notes.push_back(fmt::format("ignored markers not on the {}x{} board (ids >= {}): {}",
                                          board.squares_x, board.squares_y, num_markers,
                                          fmt::join(ignored, ", ")));
  }
  if (!contradicted->empty()) {
    detection.notes.push_back(
        fmt::format("marker(s) {} dropped: the board's other markers put them elsewhere",
                    fmt::join(*contradicted, ", ")));
  }

  const geometry::TargetSpec target{board};
  std::map<int, cv::Point2f> corners;
  CornerCounts counts;
  for (int r = 0; r < board.squares_y - 1; ++r) {
    for (int c = 0; c < board.squares_x - 1; ++c) {
      PlaceCorner(grey, board, target, markers, options, c, r, &corners, &counts);
    }
  }
  if (counts.disagreeing > 0) {
    detection.notes.push_back(fmt::format(
        "{} corner(s) dropped: the two markers beside each put it more than {} squares apart",
        counts.disagreeing, kMaxCornerDisagreementSquares));
  }
  if (counts.kept_subpix > 0) {
    detection.notes.push_back(fmt::format(
        "{} of {} corners kept the cornerSubPix estimate: no symmetric X-junction around them",
        counts.kept_subpix, corners.size()));
  }

  if (int(corners.size()) < options.min_charuco_corners) {
    return absl::NotFoundError(fmt::format(
        "too few corners of the {}x{} charuco board ({}) found: {} from {} of its {} markers, at "
        "least {} needed (DetectOptions::min_charuco_corners){}",
        board.squares_x, board.squares_y, board.dictionary, corners.size(), markers.size(),
        num_markers, options.min_charuco_corners,
        ignored.empty()
            ? ""
            : fmt::format("; markers not on the board were seen: {}", fmt::join(ignored, ", "))));
  }

  detection.edge_blur_px = BoardEdgeBlur(grey, board, corners, markers, dictionary->marker_bits);
  if (absl::Status sharp =
          CheckEdgeBlur("charuco board", detection.edge_blur_px, options.max_edge_blur_px);
      !sharp.ok()) {
    return sharp;
  }
  detection.corners.reserve(corners.size());
  for (const auto& [id, pixel] : corners) {
    detection.corners.push_back({id, Eigen::Vector2d(pixel.x, pixel.y)});
  }
  return detection;
}

}  // namespace iris::calib
