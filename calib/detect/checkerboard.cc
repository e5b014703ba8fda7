#include "checkerboard.h"

#include <fmt/format.h>

#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "saddle_refine.h"
#include "sharpness.h"

namespace iris::calib {
namespace {

// The saddle fit's window: half the local corner spacing keeps it inside
// the four squares around the corner (measured best on the simulator), capped
// for speed; the gain beyond ~16 px is nil.
constexpr double kWindowPerSpacing = 0.5;
// cornerSubPix's half window, at most 5 px, likewise (in whole pixels, and
// the window of 2 half + 1 must not reach the next corner).
constexpr double kSubPixWindowPerSpacing = 0.35;
// Rounds of retrying the corners the fit missed from where the others put
// them; each round's refined corners sharpen the next one's prediction.
constexpr int kGridRetryRounds = 3;
// The correction for bent edges is first order in the bend, and at most
// 0.03 px on the simulator's fisheye views and the real sample views: one
// beyond this says the bend was misjudged, and is not made.
constexpr double kMaxBendCorrectionPx = 0.2;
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
// The classic detector's input has its local contrast stretched: the
// darkest and brightest levels over windows of this fraction of the image's
// shorter side (60 px at 640x480: two squares of a board that fills the
// frame), measured on a copy reduced by kStretchReduce, are mapped to 0 and
// 255; a range below kMinStretchRange grey levels (flat paper, noise) is
// stretched as if it were that, so that noise is amplified at most 4x (more
// makes the detector's quad grouping slow).
constexpr double kStretchWindowFraction = 1.0 / 8;
constexpr int kStretchReduce = 4;
constexpr int kMinStretchRange = 64;
// Squares below this side (pixels at the detector's scale) erode away in the
// classic detector's quads, or are found only after seconds of grouping: it
// then runs at a scale that makes them this large (fewer halvings, or the
// image enlarged up to kMaxEnlargement times while its longer side stays
// within kMaxEnlargedSidePx). Squares of kSmoothFromSquarePx or more are
// found on a slightly smoothed copy.
constexpr double kMinClassicSquarePx = 14;
constexpr int kMaxEnlargement = 2;
constexpr int kMaxEnlargedSidePx = 1920;
constexpr double kSmoothFromSquarePx = 20;
// The square width is measured along every kRunRowStep-th row, where the
// local range is at least kMinRunRange grey levels.
constexpr int kRunRowStep = 4;
constexpr int kMinRunRange = 16;
// A corner the saddle fit missed keeps its cornerSubPix estimate only within
// this distance of where the refined corners' grid puts it.
constexpr double kMaxOffGridPx = 1.0;
// A refined corner this far from where the others put it is no junction of
// the board (the grid model follows the lens to ~0.7 px, a few corners of
// strongly foreshortened fisheye views to 3.5 px: see PredictFromGrid).
constexpr double kMaxGridResidualPx = 4.5;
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
// Either colouring is accepted (a white or a black first square).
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
  // Boards are printed both ways round. When cols + rows is odd, the other
  // colouring is the half-turned board and some reading scores positive;
  // when it is even, every reading of the other colouring scores negative,
  // and the colours say nothing of the orientation: the roll decides, as it
  // does for such a board printed the usual way.
  double best_colour = 0, best_inverted = 0;
  for (const Reading& r : readings) {
    best_colour = std::max(best_colour, r.colour);
    best_inverted = std::max(best_inverted, -r.colour);
  }
  // (When cols + rows is odd the two are equal but for rounding: the half
  // turn's score is exactly the negated upright one. Only a clear win
  // counts as the other colouring.)
  if (best_inverted > 2 * best_colour) {
    for (Reading& r : readings) r.colour = -r.colour;
    best_colour = best_inverted;
  }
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

// Where a smooth model of the board in the image puts every corner, fitted
// to the corners marked `known`: image = P(c, r) / (1 + g c + h r), P a
// polynomial of total degree `degree` in the corner's column and row. Degree
// 1 is a homography; 2 and 3 follow a lens's distortion too: on the
// simulator's strongly foreshortened kb4 views degree 3 puts most missed
// corners within 0.7 px (a few within 3.5 px, where degree 2 does better),
// a homography of their 5x5 neighbours within 1-3 px. nullopt when too few
// corners are known to fit it twice over.
std::optional<std::vector<cv::Point2d>> PredictFromGrid(const std::vector<cv::Point2f>& corners,
                                                        const std::vector<bool>& known, int cols,
                                                        int rows, int degree) {
  // Board coordinates in [-1, 1], pixels centred and scaled to ~1, so that
  // the monomials are of one size.
  const auto board = [&](size_t k) {
    return Eigen::Vector2d(2.0 * double(int(k) % cols) / (cols - 1) - 1,
                           2.0 * double(int(k) / cols) / (rows - 1) - 1);
  };
  std::vector<std::pair<int, int>> powers;  // of c and r, no higher than the grid resolves
  for (int d = 0; d <= degree; ++d) {
    for (int j = 0; j <= d; ++j) {
      if (d - j < cols && j < rows) powers.emplace_back(d - j, j);
    }
  }
  const auto monomials = [&](const Eigen::Vector2d& b) {
    Eigen::VectorXd m(powers.size());
    for (size_t i = 0; i < powers.size(); ++i) {
      m[Eigen::Index(i)] = std::pow(b.x(), powers[i].first) * std::pow(b.y(), powers[i].second);
    }
    return m;
  };
  const Eigen::Index n_mono = Eigen::Index(powers.size());
  std::vector<size_t> fitted;
  Eigen::Vector2d mean(0, 0);
  for (size_t k = 0; k < corners.size(); ++k) {
    if (!known[k]) continue;
    fitted.push_back(k);
    mean += Eigen::Vector2d(corners[k].x, corners[k].y);
  }
  if (Eigen::Index(fitted.size()) < 2 * (n_mono + 1)) return std::nullopt;
  mean /= double(fitted.size());
  double scale = 0;
  for (size_t k : fitted) scale += (Eigen::Vector2d(corners[k].x, corners[k].y) - mean).norm();
  scale /= double(fitted.size());
  if (!(scale > 0)) return std::nullopt;

  // Linear in the unknowns once multiplied out by the denominator:
  // P_x(b) - x (g c + h r) = x, and likewise for y.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(Eigen::Index(2 * fitted.size()), 2 * n_mono + 2);
  Eigen::VectorXd rhs(a.rows());
  for (size_t i = 0; i < fitted.size(); ++i) {
    const Eigen::Vector2d b = board(fitted[i]);
    const Eigen::Vector2d p =
        (Eigen::Vector2d(corners[fitted[i]].x, corners[fitted[i]].y) - mean) / scale;
    const Eigen::VectorXd m = monomials(b);
    for (int axis = 0; axis < 2; ++axis) {
      const Eigen::Index row = Eigen::Index(2 * i) + axis;
      a.block(row, axis * n_mono, 1, n_mono) = m.transpose();
      a(row, 2 * n_mono) = -p[axis] * b.x();
      a(row, 2 * n_mono + 1) = -p[axis] * b.y();
      rhs[row] = p[axis];
    }
  }
  const Eigen::VectorXd x = a.colPivHouseholderQr().solve(rhs);
  if (!x.allFinite()) return std::nullopt;
  std::vector<cv::Point2d> predicted(corners.size());
  for (size_t k = 0; k < corners.size(); ++k) {
    const Eigen::Vector2d b = board(k);
    const Eigen::VectorXd m = monomials(b);
    const double denominator = 1 + x[2 * n_mono] * b.x() + x[2 * n_mono + 1] * b.y();
    const Eigen::Vector2d p(x.head(n_mono).dot(m), x.segment(n_mono, n_mono).dot(m));
    const Eigen::Vector2d pixel = p / denominator * scale + mean;
    predicted[k] = cv::Point2d(pixel.x(), pixel.y());
  }
  return predicted;
}

std::vector<double> SaddleWindows(const std::vector<cv::Point2f>& corners, int cols, int rows) {
  std::vector<double> windows = LocalSpacing(corners, cols, rows);
  for (double& w : windows)
    w = std::clamp(kWindowPerSpacing * w, kMinHalfWindowPx, kMaxHalfWindowPx);
  return windows;
}

// How the row and the column of corners through corner k bend (see
// EdgeBend), from its refined neighbours: the second difference of three
// corners in a row, centred on k where it can be, normal to the row and
// divided by the squared step, is the row's curvature. nullopt where too few
// neighbours are refined; a row of two corners counts as straight.
std::optional<EdgeBend> EdgeBendAt(const std::vector<cv::Point2f>& corners,
                                   const std::vector<bool>& refined, int cols, int rows, int k) {
  struct Edge {
    cv::Point2d direction;
    double curvature = 0;
  };
  // Along the row (or column) of k: corner i of n, at index start + i * step.
  const auto edge = [&](int i, int n, int start, int step) -> std::optional<Edge> {
    const auto at = [&](int j) { return cv::Point2d(corners[size_t(start + j * step)]); };
    const auto usable = [&](int j) { return j >= 0 && j < n && refined[size_t(start + j * step)]; };
    for (const int centre : {i, i + 1, i - 1}) {  // three corners, as centred on k as refined
      if (!usable(centre - 1) || !usable(centre) || !usable(centre + 1)) continue;
      const cv::Point2d first = (at(centre + 1) - at(centre - 1)) * 0.5;
      const cv::Point2d second = at(centre + 1) - 2 * at(centre) + at(centre - 1);
      const double length = cv::norm(first);
      if (!(length > 0)) return std::nullopt;
      const cv::Point2d direction = first / length;
      const cv::Point2d normal(-direction.y, direction.x);
      return Edge{direction, normal.dot(second) / (length * length)};
    }
    if (n == 2 && usable(0) && usable(1)) {
      const cv::Point2d first = at(1) - at(0);
      if (!(cv::norm(first) > 0)) return std::nullopt;
      return Edge{first / cv::norm(first), 0};
    }
    return std::nullopt;
  };
  const int r = k / cols, c = k % cols;
  const auto along_row = edge(c, cols, r * cols, 1);
  const auto along_column = edge(r, rows, c, cols);
  if (!along_row || !along_column) return std::nullopt;
  // q solves n_i . q = k_i (d_i . v)^2: q = k_1 (d_1 . v)^2 m_1 + k_2 (d_2 . v)^2 m_2,
  // m_1 and m_2 the columns of the inverse of the matrix of rows n_1, n_2.
  const cv::Point2d d1 = along_row->direction, d2 = along_column->direction;
  const cv::Point2d n1(-d1.y, d1.x), n2(-d2.y, d2.x);
  const double det = n1.x * n2.y - n1.y * n2.x;
  if (!(std::abs(det) > 0.1)) return std::nullopt;  // edges within ~6 degrees of each other
  const cv::Point2d m1 = along_row->curvature * cv::Point2d(n2.y, -n2.x) / det;
  const cv::Point2d m2 = along_column->curvature * cv::Point2d(-n1.y, n1.x) / det;
  return EdgeBend{d1.x * d1.x * m1 + d2.x * d2.x * m2, 2 * (d1.x * d1.y * m1 + d2.x * d2.y * m2),
                  d1.y * d1.y * m1 + d2.y * d2.y * m2};
}

// Refines every corner as an X-junction over a window sized from its own
// neighbours. The fit reaches SaddleRefineOptions::max_shift_px from its
// start: a corner it misses (the sector-based detector's corners are up to
// ~11 px off on strongly foreshortened fisheye views) is tried again from
// where the grid of the corners refined puts it, refitted as more are found.
// Then each is corrected for the bend of the edges through it, as its
// refined neighbours show it. Returns, per corner, whether it was refined;
// the others keep their start.
std::vector<bool> RefineBoardCorners(const cv::Mat& grey, int cols, int rows,
                                     std::vector<cv::Point2f>* corners) {
  SaddleRefineOptions options;
  options.bend_response = true;
  std::vector<std::optional<SaddleFit>> fits =
      RefineSaddlePoints(grey, corners, SaddleWindows(*corners, cols, rows), options);
  std::vector<bool> refined(fits.size());
  for (size_t k = 0; k < fits.size(); ++k) refined[k] = fits[k].has_value();
  for (int round = 0; round < kGridRetryRounds; ++round) {
    if (std::find(refined.begin(), refined.end(), false) == refined.end()) break;
    bool progress = false;
    for (const int degree : {3, 2}) {
      const auto predicted = PredictFromGrid(*corners, refined, cols, rows, degree);
      if (!predicted) continue;
      // The windows from the corners as refined or predicted: an unrefined
      // start several pixels off misjudges its neighbours' distance.
      std::vector<cv::Point2f> guess = *corners;
      for (size_t k = 0; k < guess.size(); ++k) {
        if (!refined[k]) guess[k] = cv::Point2f((*predicted)[k]);
      }
      const std::vector<double> windows = SaddleWindows(guess, cols, rows);
      for (size_t k = 0; k < guess.size(); ++k) {
        if (refined[k]) continue;
        fits[k] = RefineSaddlePoint(grey, (*predicted)[k], windows[k], options);
        if (fits[k]) {
          (*corners)[k] = cv::Point2f(fits[k]->pixel);
          refined[k] = true;
          progress = true;
        }
      }
    }
    if (!progress) break;
  }
  // Every bend from the uncorrected corners, then every correction.
  std::vector<cv::Point2f> corrected = *corners;
  for (size_t k = 0; k < corners->size(); ++k) {
    if (!fits[k]) continue;
    const auto bend = EdgeBendAt(*corners, refined, cols, rows, int(k));
    if (!bend) continue;
    const cv::Point2d pixel = CorrectForBentEdges(*fits[k], *bend);
    if (cv::norm(pixel - fits[k]->pixel) <= kMaxBendCorrectionPx) {
      corrected[k] = cv::Point2f(pixel);
    }
  }
  *corners = std::move(corrected);
  return refined;
}

// Refined corners further than kMaxGridResidualPx from where the others put
// them (a symmetric pattern under a bright patch, not the junction): those
// far off the grid of all the refined corners are set aside, and each is
// dropped if the grid of the rest puts it as far off. Returns how many were
// dropped (marked neither refined nor kept).
int DropOffGridCorners(const std::vector<cv::Point2f>& corners, int cols, int rows,
                       std::vector<bool>* refined, std::vector<bool>* keep) {
  const auto all = PredictFromGrid(corners, *refined, cols, rows, 3);
  if (!all) return 0;
  std::vector<bool> trusted = *refined;
  std::vector<size_t> suspects;
  for (size_t k = 0; k < corners.size(); ++k) {
    if ((*refined)[k] && cv::norm(cv::Point2d(corners[k]) - (*all)[k]) > kMaxGridResidualPx) {
      trusted[k] = false;
      suspects.push_back(k);
    }
  }
  if (suspects.empty()) return 0;
  const auto rest = PredictFromGrid(corners, trusted, cols, rows, 3);
  if (!rest) return 0;
  int dropped = 0;
  for (const size_t k : suspects) {
    if (cv::norm(cv::Point2d(corners[k]) - (*rest)[k]) > kMaxGridResidualPx) {
      (*refined)[k] = false;
      (*keep)[k] = false;
      ++dropped;
    }
  }
  return dropped;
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

// `grey` with each pixel's level stretched between the darkest and brightest
// levels around it, so that a faint print, light falling off across the
// board or a bright patch on it leave squares of full contrast for the
// classic detector, whose thresholds are set for the image as a whole or in
// steps of 5 grey levels.
// Buffers reused from call to call on each thread: fresh ones of a
// megabyte or so cost more in page faults than the work done in them.
struct Scratch {
  cv::Mat reduced, eroded, dilated, reduced_lo, reduced_hi, lo, hi, range, stretched[2];
};
Scratch& ThreadScratch() {
  thread_local Scratch scratch;
  return scratch;
}

// The result lives in the thread's scratch buffer `slot` (0 or 1) until the
// next call with that slot.
// The first half of StretchLocalContrast: the maps of the darkest and
// brightest levels, reduced (Scratch::reduced_lo, reduced_hi).
void LocalRangeMaps(const cv::Mat& grey) {
  Scratch& scratch = ThreadScratch();
  cv::Mat& reduced = scratch.reduced;
  cv::resize(
      grey, reduced,
      cv::Size(std::max(1, grey.cols / kStretchReduce), std::max(1, grey.rows / kStretchReduce)), 0,
      0, cv::INTER_AREA);
  const int window = std::max(3, int(std::lround(kStretchWindowFraction *
                                                 std::min(grey.cols, grey.rows) / kStretchReduce)) |
                                     1);
  const cv::Mat box = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(window, window));
  cv::erode(reduced, scratch.eroded, box);
  cv::dilate(reduced, scratch.dilated, box);
  // Smooth maps: a step in them would print a false edge.
  cv::blur(scratch.eroded, scratch.reduced_lo, cv::Size(window, window));
  cv::blur(scratch.dilated, scratch.reduced_hi, cv::Size(window, window));
}

// The second half, from the maps LocalRangeMaps made of `grey`.
cv::Mat StretchWithMaps(const cv::Mat& grey, int slot) {
  Scratch& scratch = ThreadScratch();
  cv::Mat& lo = scratch.lo;
  cv::Mat& hi = scratch.hi;
  cv::resize(scratch.reduced_lo, lo, grey.size(), 0, 0, cv::INTER_LINEAR);
  cv::resize(scratch.reduced_hi, hi, grey.size(), 0, 0, cv::INTER_LINEAR);
  cv::Mat& range = scratch.range;
  cv::Mat& stretched = scratch.stretched[slot];
  cv::subtract(hi, lo, range);
  cv::max(range, cv::Scalar(kMinStretchRange), range);
  cv::subtract(grey, lo, stretched);
  cv::divide(stretched, range, stretched, 255);
  return stretched;
}

cv::Mat StretchLocalContrast(const cv::Mat& grey, int slot) {
  LocalRangeMaps(grey);
  return StretchWithMaps(grey, slot);
}

// The typical width of the pattern's squares in `grey` (pixels): the median
// length of the runs along every kRunRowStep-th row between crossings of the
// local mid level, where the local range (`lo`, `hi`: the stretch's maps,
// reduced by kStretchReduce) is at least kMinRunRange. A crossing needs the
// level a quarter of the range past the mid level (hysteresis), so that
// noise does not cut runs. nullopt with fewer than `min_runs` runs.
std::optional<double> TypicalRunLength(const cv::Mat& grey, const cv::Mat& lo, const cv::Mat& hi,
                                       int min_runs) {
  std::vector<double> runs;
  for (int y = kRunRowStep / 2; y < grey.rows; y += kRunRowStep) {
    const uint8_t* row = grey.ptr<uint8_t>(y);
    const int ry = std::min(y / kStretchReduce, lo.rows - 1);
    const uint8_t* lo_row = lo.ptr<uint8_t>(ry);
    const uint8_t* hi_row = hi.ptr<uint8_t>(ry);
    int state = 0;       // 1 above the mid level, -1 below, 0 not yet known
    int run_start = -1;  // where the current run began, if inside textured ground
    for (int x = 0; x < grey.cols; ++x) {
      const int rx = std::min(x / kStretchReduce, lo.cols - 1);
      const int l = lo_row[rx], h = hi_row[rx];
      if (h - l < kMinRunRange) {
        state = 0;
        run_start = -1;
        continue;
      }
      const int twice = 2 * int(row[x]) - (l + h);  // twice the level above mid
      const int next = twice > (h - l) / 2 ? 1 : twice < -(h - l) / 2 ? -1 : state;
      if (next != state) {
        if (state != 0 && run_start >= 0) runs.push_back(double(x - run_start));
        run_start = state != 0 ? x : -1;
        state = next;
      }
    }
  }
  if (int(runs.size()) < min_runs) return std::nullopt;
  return Median(runs);
}

// OpenCV's classic detector on `grey` at the scale its squares need: halved
// while the shorter side is at least kClassicHalveFromPx, unless that makes
// the squares smaller than kMinClassicSquarePx, on the image with its local
// contrast stretched. The corners in `grey`'s pixels; false if not found.
bool FindClassic(const cv::Mat& grey, const geometry::CheckerboardSpec& board,
                 std::vector<cv::Point2f>* found) {
  std::vector<cv::Mat> levels = {grey};  // levels[k]: halved k times
  while (std::min(levels.back().cols, levels.back().rows) >= kClassicHalveFromPx) {
    cv::Mat half;
    cv::resize(levels.back(), half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
    levels.push_back(half);
  }
  int level = int(levels.size()) - 1;
  double scale = std::pow(2.0, level);  // pixels of `grey` per pixel of `work`
  // Work pixel i covers pixels scale * i .. scale * (i + 1) - 1 of `grey`.
  const auto to_grey = [&] {
    const float offset = 0.5f * float(scale - 1);
    for (cv::Point2f& p : *found) p = p * float(scale) + cv::Point2f(offset, offset);
  };
  const cv::Size pattern(board.cols, board.rows);
  LocalRangeMaps(levels[size_t(level)]);
  const Scratch& scratch = ThreadScratch();
  std::optional<double> side = TypicalRunLength(levels[size_t(level)], scratch.reduced_lo,
                                                scratch.reduced_hi, board.cols * board.rows);
  const bool small = side && *side < kMinClassicSquarePx;
  // Most views need nothing more than the image as it is, and are found
  // soonest so.
  if (!small && cv::findChessboardCorners(levels[size_t(level)], pattern, *found,
                                          cv::CALIB_CB_ADAPTIVE_THRESH)) {
    to_grey();
    return true;
  }
  cv::Mat work = StretchWithMaps(levels[size_t(level)], 0);
  if (side && *side < kMinClassicSquarePx && level > 0) {
    while (level > 0 && *side < kMinClassicSquarePx) {
      --level;
      *side *= 2;
      scale /= 2;
    }
    work = StretchLocalContrast(levels[size_t(level)], 1);
  } else if (side && *side < kMinClassicSquarePx) {
    const int factor = int(std::ceil(kMinClassicSquarePx / *side));
    // Smaller still, the classic detector spends seconds on the enlarged
    // image: the sector-based one is quicker.
    if (factor > kMaxEnlargement) return false;
    if (factor * std::max(grey.cols, grey.rows) <= kMaxEnlargedSidePx) {
      cv::Mat enlarged;
      cv::resize(work, enlarged, cv::Size(), factor, factor, cv::INTER_LINEAR);
      work = enlarged;
      scale = 1.0 / factor;
      *side *= factor;
    }
  }
  if (!side || *side >= kSmoothFromSquarePx) {
    // Large squares lose nothing to a slight blur, and the detector's
    // thresholds, fewer specks of noise: it then groups its quads sooner.
    cv::Mat smoothed;
    cv::GaussianBlur(work, smoothed, cv::Size(5, 5), 1.0);
    work = smoothed;
  }
  if (!cv::findChessboardCorners(work, pattern, *found, cv::CALIB_CB_ADAPTIVE_THRESH)) {
    return false;
  }
  to_grey();
  return true;
}

// The board's corners in OpenCV's order, and the detector that found them
// ("classic" or "sector-based"); NotFound when neither does.
absl::Status FindBoard(const cv::Mat& grey, const geometry::CheckerboardSpec& board,
                       const DetectOptions& options, std::vector<cv::Point2f>* found,
                       std::string* method) {
  const cv::Size pattern(board.cols, board.rows);
  if (FindClassic(grey, board, found)) {
    // Cheap, and what a corner keeps when the saddle fit fails; its window
    // stays within the squares around the corner.
    const std::vector<double> spacing = LocalSpacing(*found, board.cols, board.rows);
    const int half = std::clamp(int(kSubPixWindowPerSpacing * Median(spacing)), 1, 5);
    cv::cornerSubPix(grey, *found, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    *method = "classic";
  } else if (options.sector_based_fallback &&
             (cv::findChessboardCornersSB(grey, pattern, *found, 0) ||
              cv::findChessboardCornersSB(
                  grey, pattern, *found, cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_EXHAUSTIVE))) {
    // CALIB_CB_ACCURACY would quadruple its time; the saddle fit follows.
    *method = "sector-based";
  } else {
    return absl::NotFoundError(fmt::format(
        "no checkerboard of {}x{} inner corners found: none in view, or only part of it (every "
        "inner corner must be visible), or too small or blurred to see",
        board.cols, board.rows));
  }
  return absl::OkStatus();
}

// Classic corners the saddle fit missed keep their cornerSubPix estimate
// only where the refined corners' grid puts them: a cornerSubPix estimate
// off that grid is no corner (a bright patch over the junction, say). The
// others are dropped from `keep`; returns how many.
int DropOffGridEstimates(const std::vector<cv::Point2f>& corners, const std::vector<bool>& refined,
                         int cols, int rows, std::vector<bool>* keep) {
  std::optional<std::vector<cv::Point2d>> predicted;
  for (const int degree : {3, 2, 1}) {
    if (!predicted) predicted = PredictFromGrid(corners, refined, cols, rows, degree);
  }
  int off_grid = 0;
  for (size_t k = 0; k < corners.size(); ++k) {
    if (refined[k] || !(*keep)[k]) continue;
    if (!predicted || cv::norm(cv::Point2d(corners[k]) - (*predicted)[k]) > kMaxOffGridPx) {
      (*keep)[k] = false;
      ++off_grid;
    }
  }
  return off_grid;
}

// Each corner refined by the saddle fit; which of them go on (all unless
// the fit missed one and its start is too coarse to hand on), with notes.
std::vector<bool> RefineCorners(const cv::Mat& grey, const geometry::CheckerboardSpec& board,
                                std::vector<cv::Point2f>* corners, TargetDetection* detection) {
  std::vector<bool> keep(corners->size(), true);
  std::vector<bool> refined = RefineBoardCorners(grey, board.cols, board.rows, corners);
  const int faked = DropOffGridCorners(*corners, board.cols, board.rows, &refined, &keep);
  if (faked > 0) {
    detection->notes.push_back(fmt::format(
        "{} of {} corners dropped: a junction more than {} px from where the other corners put "
        "it (a bright patch or a reflection, not a corner)",
        faked, corners->size(), kMaxGridResidualPx));
  }
  const long failed = std::count(refined.begin(), refined.end(), false);
  const bool classic = detection->method == "classic";
  detection->method += "+saddle";
  if (failed > 0 && classic) {
    const int off_grid = DropOffGridEstimates(*corners, refined, board.cols, board.rows, &keep);
    if (failed - faked - off_grid > 0) {
      detection->notes.push_back(fmt::format(
          "{} of {} corners kept the cornerSubPix estimate: no symmetric X-junction around them",
          failed - faked - off_grid, corners->size()));
    }
    if (off_grid > 0) {
      detection->notes.push_back(fmt::format(
          "{} of {} corners dropped: no symmetric X-junction, and the cornerSubPix estimate more "
          "than {} px from where the other corners put them",
          off_grid, corners->size(), kMaxOffGridPx));
    }
  } else if (failed > 0) {
    // Without CALIB_CB_ACCURACY the sector-based corners are good to a few
    // pixels only: a wrong corner is worse than a missing one.
    for (size_t k = 0; k < keep.size(); ++k) keep[k] = keep[k] && refined[k];
    if (failed - faked > 0) {
      detection->notes.push_back(fmt::format(
          "{} of {} corners dropped: no symmetric X-junction near the sector-based estimate or "
          "where the other corners put them",
          failed - faked, corners->size()));
    }
  }
  return keep;
}

}  // namespace

absl::StatusOr<TargetDetection> DetectCheckerboard(const geometry::CheckerboardSpec& board,
                                                   const cv::Mat& grey,
                                                   const DetectOptions& options) {
  if (board.cols < 2 || board.rows < 2) {
    return absl::InvalidArgumentError(fmt::format(
        "checkerboard of {}x{} inner corners: expected at least 2x2", board.cols, board.rows));
  }
  std::vector<cv::Point2f> found;
  TargetDetection detection;
  if (absl::Status status = FindBoard(grey, board, options, &found, &detection.method);
      !status.ok()) {
    return status;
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
  if (absl::Status sharp =
          CheckEdgeBlur("checkerboard", detection.edge_blur_px, options.max_edge_blur_px);
      !sharp.ok()) {
    return sharp;
  }

  const std::vector<bool> keep = options.saddle_refinement
                                     ? RefineCorners(grey, board, &corners, &detection)
                                     : std::vector<bool>(corners.size(), true);
  detection.corners.reserve(corners.size());
  for (size_t id = 0; id < corners.size(); ++id) {
    if (!keep[id]) continue;
    detection.corners.push_back({int(id), Eigen::Vector2d(corners[id].x, corners[id].y)});
  }
  return detection;
}

}  // namespace iris::calib
