#include "checkerboard.h"

#include <fmt/format.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "saddle_refine.h"

namespace iris::calib {
namespace {

// Mean grey level inside the quad of four corners (shrunk towards its centre
// so edge blur does not count).
double QuadMean(const cv::Mat& grey, const cv::Point2f (&quad)[4]) {
  const cv::Point2f centre = (quad[0] + quad[1] + quad[2] + quad[3]) * 0.25f;
  std::vector<cv::Point> shrunk;
  for (const auto& p : quad) shrunk.emplace_back(centre + (p - centre) * 0.5f);
  cv::Mat mask = cv::Mat::zeros(grey.size(), CV_8U);
  cv::fillConvexPoly(mask, shrunk, 255);
  return cv::mean(grey, mask)[0];
}

// Puts OpenCV's row-major corners into target ids: OpenCV may start at either
// end of the board. The square inside corners (0,0)-(1,1) is black by the
// target convention; when the board's square counts make both ends look
// alike, the start nearer the image's top-left is kept.
std::vector<cv::Point2f> OrderAsTarget(const cv::Mat& grey, std::vector<cv::Point2f> corners,
                                       int cols, int rows) {
  auto at = [&](const std::vector<cv::Point2f>& c, int r, int col) { return c[r * cols + col]; };
  auto first_square_mean = [&](const std::vector<cv::Point2f>& c) {
    const cv::Point2f quad[4] = {at(c, 0, 0), at(c, 0, 1), at(c, 1, 1), at(c, 1, 0)};
    return QuadMean(grey, quad);
  };
  auto second_square_mean = [&](const std::vector<cv::Point2f>& c) {
    const cv::Point2f quad[4] = {at(c, 0, 1), at(c, 0, 2 < cols ? 2 : 1),
                                 at(c, 1, 2 < cols ? 2 : 1), at(c, 1, 1)};
    return QuadMean(grey, quad);
  };
  std::vector<cv::Point2f> reversed(corners.rbegin(), corners.rend());
  const bool colours_tell = (cols + rows) % 2 == 1 && cols > 2;
  if (colours_tell) {
    // Dark first square (relative to its neighbour) means the order is right.
    const double contrast = second_square_mean(corners) - first_square_mean(corners);
    return contrast > 0 ? corners : reversed;
  }
  return corners.front().x + corners.front().y <= reversed.front().x + reversed.front().y
             ? corners
             : reversed;
}

// A board seen from its printed side keeps its handedness in the image: x
// (along a row) then y (down the columns) turn clockwise, as image x then y.
bool HasBoardHandedness(const std::vector<cv::Point2f>& corners, int cols) {
  const cv::Point2f along_row = corners[1] - corners[0];
  const cv::Point2f down_column = corners[cols] - corners[0];
  return along_row.x * down_column.y - along_row.y * down_column.x > 0;
}

}  // namespace

absl::StatusOr<TargetDetection> DetectCheckerboard(const geometry::CheckerboardSpec& board,
                                                   const cv::Mat& grey,
                                                   const DetectOptions& options) {
  const cv::Size pattern(board.cols, board.rows);
  std::vector<cv::Point2f> corners;
  TargetDetection detection;
  const bool classic = cv::findChessboardCorners(
      grey, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  if (classic) {
    cv::cornerSubPix(grey, corners, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    detection.method = "classic";
  } else if (options.sector_based_fallback &&
             cv::findChessboardCornersSB(grey, pattern, corners,
                                         cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY)) {
    detection.method = "sector-based";
  } else {
    return absl::NotFoundError(fmt::format(
        "no checkerboard of {}x{} inner corners found (none, or only part of it, is in view)",
        board.cols, board.rows));
  }
  corners = OrderAsTarget(grey, std::move(corners), board.cols, board.rows);
  if (!HasBoardHandedness(corners, board.cols)) {
    return absl::NotFoundError(
        "checkerboard corners came out mirrored (a mis-ordered detection); view rejected");
  }
  if (options.saddle_refinement) {
    // Window: well inside a square, so no neighbouring corner enters it.
    double min_spacing = 1e9;
    for (int r = 0; r < board.rows; ++r) {
      for (int c = 0; c + 1 < board.cols; ++c) {
        min_spacing = std::min(min_spacing, double(cv::norm(corners[r * board.cols + c + 1] -
                                                            corners[r * board.cols + c])));
      }
    }
    SaddleRefineOptions refine;
    refine.half_window_px = std::clamp(0.3 * min_spacing, 2.0, 6.0);
    RefineSaddlePoints(grey, &corners, refine);
    detection.method += "+saddle";
  }
  detection.corners.reserve(corners.size());
  for (size_t id = 0; id < corners.size(); ++id) {
    detection.corners.push_back({int(id), Eigen::Vector2d(corners[id].x, corners[id].y)});
  }
  return detection;
}

}  // namespace iris::calib
