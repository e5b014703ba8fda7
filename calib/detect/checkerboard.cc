#include "checkerboard.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "saddle_refine.h"
#include "sharpness.h"

namespace iris::calib {
namespace {

// The saddle fit's window: half the local corner spacing keeps it inside
// the four squares around the corner (measured best on the simulator), capped
// for speed; the gain beyond ~16 px is nil.
constexpr double kWindowPerSpacing = 0.5;
constexpr double kMinHalfWindowPx = 2;
constexpr double kMaxHalfWindowPx = 16;
// Edges sampled for the blur measure, spread over the board, each averaged
// along its middle over samples this far apart: at 2 px rather than 1 the
// board's median moves by < 0.02 px on the simulator and on OpenCV's sample
// views, in half the time.
constexpr int kBlurEdges = 16;
constexpr double kBlurAlongStepPx = 2;
// OpenCV 4.6's classic detector can spend seconds grouping quads when the
// board is partly out of view: 3.6 s of CPU on a 1280x960 frame (55 s with
// CALIB_CB_NORMALIZE_IMAGE), 0.1 s on the same frame halved; whole boards it
// finds at either size (in 2-3 ms halved). So it runs on a copy halved while
// the shorter side is at least this, without NORMALIZE_IMAGE.
constexpr int kClassicHalveFromPx = 960;
// A board that looks the same after a half (or quarter) turn is only
// oriented by its roll in the image; the two nearest readings must differ
// by this much.
constexpr double kMinRollMarginDeg = 40;

// Maps a target corner (row, col) to an index into OpenCV's list: one of the
// grid's symmetries (the flips and, for square grids, the transpositions).
struct GridMap {
  bool transpose = false;
  bool flip_rows = false;
  bool flip_cols = false;
};

class Grid {
 public:
  Grid(const std::vector<cv::Point2f>& found, int cols, int rows, GridMap map)
      : found_(found), cols_(cols), rows_(rows), map_(map) {}
  // `found` has the shape of the target (transposed maps need cols == rows).
  cv::Point2d At(int r, int c) const {
    if (map_.flip_rows) r = rows_ - 1 - r;
    if (map_.flip_cols) c = cols_ - 1 - c;
    if (map_.transpose) std::swap(r, c);
    return found_[size_t(r * cols_ + c)];
  }
  std::vector<cv::Point2f> InTargetOrder() const {
    std::vector<cv::Point2f> ordered;
    ordered.reserve(found_.size());
    for (int r = 0; r < rows_; ++r)
      for (int c = 0; c < cols_; ++c) ordered.emplace_back(At(r, c));
    return ordered;
  }

 private:
  const std::vector<cv::Point2f>& found_;
  int cols_, rows_;
  GridMap map_;
};

double Cross(const cv::Point2d& a, const cv::Point2d& b) { return a.x * b.y - a.y * b.x; }

// Mean grey level of a 3x3 block around `p` (0 outside the image).
double MeanAround(const cv::Mat& grey, const cv::Point2d& p) {
  const int x = int(std::lround(p.x)), y = int(std::lround(p.y));
  if (x < 1 || y < 1 || x + 1 >= grey.cols || y + 1 >= grey.rows) return 0;
  double sum = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) sum += grey.at<uint8_t>(y + dy, x + dx);
  return sum / 9;
}

// Mean of the squares that should be white minus the mean of those that
// should be black (square (r, c), between corner rows r, r+1 and columns c,
// c+1, is black when r + c is even: the target's first square is black).
double ColourScore(const cv::Mat& grey, const Grid& grid, int cols, int rows) {
  double white = 0, black = 0;
  int n_white = 0, n_black = 0;
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      const cv::Point2d centre =
          (grid.At(r, c) + grid.At(r, c + 1) + grid.At(r + 1, c) + grid.At(r + 1, c + 1)) * 0.25;
      const double level = MeanAround(grey, centre);
      if ((r + c) % 2 == 0) {
        black += level;
        ++n_black;
      } else {
        white += level;
        ++n_white;
      }
    }
  }
  if (n_white == 0 || n_black == 0) return 0;
  return white / n_white - black / n_black;
}

// A board seen from its printed side keeps its handedness in the image: x
// (along a row) then y (down the columns) turn clockwise, as image x then y.
bool HasBoardHandedness(const Grid& grid, int cols, int rows) {
  const cv::Point2d origin = grid.At(0, 0);
  return Cross(grid.At(0, cols - 1) - origin, grid.At(rows - 1, 0) - origin) > 0;
}

// Every cell a convex quad of the board's handedness, and steps along rows
// and columns changing smoothly: what a mis-ordered grid breaks.
absl::Status CheckGridConsistent(const Grid& grid, int cols, int rows) {
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      const std::array<cv::Point2d, 4> quad = {grid.At(r, c), grid.At(r, c + 1),
                                               grid.At(r + 1, c + 1), grid.At(r + 1, c)};
      for (int k = 0; k < 4; ++k) {
        if (Cross(quad[(k + 1) % 4] - quad[k], quad[(k + 2) % 4] - quad[(k + 1) % 4]) <= 0) {
          return absl::NotFoundError(fmt::format(
              "checkerboard corners are mis-ordered (the cell at row {}, column {} is folded); "
              "view rejected",
              r, c));
        }
      }
    }
  }
  auto smooth = [](const cv::Point2d& a, const cv::Point2d& b) {
    const double la = std::hypot(a.x, a.y), lb = std::hypot(b.x, b.y);
    return la > 0 && lb > 0 && lb < 2 * la && la < 2 * lb &&
           (a.x * b.x + a.y * b.y) > 0.7 * la * lb;
  };
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c + 2 < cols; ++c) {
      if (!smooth(grid.At(r, c + 1) - grid.At(r, c), grid.At(r, c + 2) - grid.At(r, c + 1))) {
        return absl::NotFoundError(fmt::format(
            "checkerboard corners are mis-ordered (row {} bends at column {}); view rejected", r,
            c + 1));
      }
    }
  }
  for (int c = 0; c < cols; ++c) {
    for (int r = 0; r + 2 < rows; ++r) {
      if (!smooth(grid.At(r + 1, c) - grid.At(r, c), grid.At(r + 2, c) - grid.At(r + 1, c))) {
        return absl::NotFoundError(fmt::format(
            "checkerboard corners are mis-ordered (column {} bends at row {}); view rejected", c,
            r + 1));
      }
    }
  }
  return absl::OkStatus();
}

// Puts the detector's corners into target ids. The detectors may return the
// grid in any of its symmetries; the printed side's handedness removes the
// mirror images and the square colours the half turn, unless the board looks
// the same turned (cols + rows even): then the reading with the board's x axis
// nearest the image's +x wins, and a board rolled near the tie is rejected.
absl::StatusOr<std::vector<cv::Point2f>> OrderAsTarget(const cv::Mat& grey,
                                                       const std::vector<cv::Point2f>& found,
                                                       int cols, int rows) {
  struct Reading {
    GridMap map;
    double colour;
    double roll_deg;  // of the board's x axis from the image's +x, absolute
  };
  std::vector<Reading> readings;
  for (int m = 0; m < (cols == rows ? 8 : 4); ++m) {
    const GridMap map{(m & 4) != 0, (m & 1) != 0, (m & 2) != 0};
    const Grid grid(found, cols, rows, map);
    if (!HasBoardHandedness(grid, cols, rows)) continue;
    const cv::Point2d x_axis = grid.At(0, cols - 1) - grid.At(0, 0);
    readings.push_back({map, ColourScore(grey, grid, cols, rows),
                        std::abs(std::atan2(x_axis.y, x_axis.x)) * 180 / std::numbers::pi});
  }
  if (readings.empty()) {
    return absl::NotFoundError(
        "checkerboard corners came out mirrored in every reading (a mis-ordered detection, or "
        "the board seen from its back); view rejected");
  }
  double best_colour = 0;
  for (const Reading& r : readings) best_colour = std::max(best_colour, r.colour);
  constexpr double kMinColourContrast = 10;  // grey levels between white and black squares
  if (best_colour < kMinColourContrast) {
    return absl::NotFoundError(fmt::format(
        "checkerboard squares do not alternate in colour as found (white minus black {:.1f} grey "
        "levels, expected at least {}); view rejected",
        best_colour, kMinColourContrast));
  }
  std::vector<Reading> consistent;
  for (const Reading& r : readings) {
    if (r.colour > 0.5 * best_colour) consistent.push_back(r);
  }
  std::sort(consistent.begin(), consistent.end(),
            [](const Reading& a, const Reading& b) { return a.roll_deg < b.roll_deg; });
  if (consistent.size() > 1 &&
      consistent[1].roll_deg - consistent[0].roll_deg < kMinRollMarginDeg) {
    return absl::NotFoundError(fmt::format(
        "the {}x{} checkerboard looks the same turned by {} and is rolled {:.0f} degrees in the "
        "image: its orientation is ambiguous; view rejected (a board with cols + rows odd has no "
        "such ambiguity)",
        cols, rows, cols == rows ? "a quarter turn" : "half a turn", consistent[0].roll_deg));
  }
  return Grid(found, cols, rows, consistent.front().map).InTargetOrder();
}

// Distance from each corner to its nearest grid neighbour.
std::vector<double> LocalSpacing(const std::vector<cv::Point2f>& corners, int cols, int rows) {
  std::vector<double> spacing(corners.size(), 1e9);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const size_t k = size_t(r * cols + c);
      for (const auto& [dr, dc] : {std::pair{0, 1}, std::pair{1, 0}}) {
        if (r + dr >= rows || c + dc >= cols) continue;
        const size_t j = size_t((r + dr) * cols + c + dc);
        const double d = cv::norm(corners[k] - corners[j]);
        spacing[k] = std::min(spacing[k], d);
        spacing[j] = std::min(spacing[j], d);
      }
    }
  }
  return spacing;
}

// Median edge spread over up to kBlurEdges square edges across the board.
double BoardEdgeBlur(const cv::Mat& grey, const std::vector<cv::Point2f>& corners, int cols,
                     int rows) {
  std::vector<std::pair<int, int>> edges;  // corner index pairs
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c + 1 < cols; ++c) edges.emplace_back(r * cols + c, r * cols + c + 1);
  for (int r = 0; r + 1 < rows; ++r)
    for (int c = 0; c < cols; ++c) edges.emplace_back(r * cols + c, (r + 1) * cols + c);
  const size_t stride = std::max<size_t>(1, edges.size() / kBlurEdges);
  std::vector<double> blur;
  for (size_t k = stride / 2; k < edges.size(); k += stride) {
    const cv::Point2d a = corners[size_t(edges[k].first)], b = corners[size_t(edges[k].second)];
    // Across the edge, the squares on either side are flat for a spacing.
    const auto sigma =
        EdgeBlurSigma(grey, a, b, 0.45 * cv::norm(b - a), /*min_step=*/20, kBlurAlongStepPx);
    if (sigma) blur.push_back(*sigma);
  }
  return Median(blur);
}

}  // namespace

absl::StatusOr<TargetDetection> DetectCheckerboard(const geometry::CheckerboardSpec& board,
                                                   const cv::Mat& grey,
                                                   const DetectOptions& options) {
  if (board.cols < 2 || board.rows < 2) {
    return absl::InvalidArgumentError(fmt::format(
        "checkerboard of {}x{} inner corners: expected at least 2x2", board.cols, board.rows));
  }
  const cv::Size pattern(board.cols, board.rows);
  std::vector<cv::Point2f> found;
  TargetDetection detection;
  cv::Mat small = grey;  // borrowed until the first halving
  int scale = 1;
  while (std::min(small.cols, small.rows) >= kClassicHalveFromPx) {
    cv::Mat half;
    cv::resize(small, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
    small = half;
    scale *= 2;
  }
  if (cv::findChessboardCorners(small, pattern, found, cv::CALIB_CB_ADAPTIVE_THRESH)) {
    // Small pixel i covers full-size pixels scale * i .. scale * i + scale - 1.
    for (cv::Point2f& p : found) p = p * float(scale) + cv::Point2f(0.5f, 0.5f) * float(scale - 1);
    // Cheap, and what a corner keeps when the saddle fit fails.
    cv::cornerSubPix(grey, found, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    detection.method = "classic";
  } else if (options.sector_based_fallback &&
             cv::findChessboardCornersSB(grey, pattern, found,
                                         cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_EXHAUSTIVE)) {
    // CALIB_CB_ACCURACY would quadruple its time; the saddle fit follows.
    detection.method = "sector-based";
  } else {
    return absl::NotFoundError(fmt::format(
        "no checkerboard of {}x{} inner corners found: none in view, or only part of it (every "
        "inner corner must be visible), or too small or blurred to see",
        board.cols, board.rows));
  }
  absl::StatusOr<std::vector<cv::Point2f>> ordered =
      OrderAsTarget(grey, found, board.cols, board.rows);
  if (!ordered.ok()) return ordered.status();
  std::vector<cv::Point2f>& corners = *ordered;
  if (absl::Status consistent =
          CheckGridConsistent(Grid(corners, board.cols, board.rows, {}), board.cols, board.rows);
      !consistent.ok()) {
    return consistent;
  }

  detection.edge_blur_px = BoardEdgeBlur(grey, corners, board.cols, board.rows);
  if (options.max_edge_blur_px > 0 && !(detection.edge_blur_px <= options.max_edge_blur_px)) {
    return absl::NotFoundError(fmt::format(
        "checkerboard found but too blurred to trust: edge spread {:.2f} px (Gaussian sigma), "
        "at most {:.2f} px accepted (DetectOptions::max_edge_blur_px); hold the board still and "
        "in focus",
        detection.edge_blur_px, options.max_edge_blur_px));
  }

  if (options.saddle_refinement) {
    const std::vector<double> spacing = LocalSpacing(corners, board.cols, board.rows);
    std::vector<double> windows(spacing.size());
    for (size_t k = 0; k < spacing.size(); ++k) {
      windows[k] = std::clamp(kWindowPerSpacing * spacing[k], kMinHalfWindowPx, kMaxHalfWindowPx);
    }
    const std::vector<bool> refined = RefineSaddlePoints(grey, &corners, windows);
    const long failed = std::count(refined.begin(), refined.end(), false);
    detection.method += "+saddle";
    if (failed > 0) {
      detection.notes.push_back(fmt::format(
          "{} of {} corners kept the {} estimate: no symmetric X-junction around them", failed,
          corners.size(), detection.method == "classic+saddle" ? "cornerSubPix" : "sector-based"));
    }
  }
  detection.corners.reserve(corners.size());
  for (size_t id = 0; id < corners.size(); ++id) {
    detection.corners.push_back({int(id), Eigen::Vector2d(corners[id].x, corners[id].y)});
  }
  return detection;
}

}  // namespace iris::calib
