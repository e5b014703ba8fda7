#include "iris/calib/view_selector.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

namespace iris::calib {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

}  // namespace

absl::Status CheckSelectionCriteria(const SelectionCriteria& criteria) {
  if (criteria.grid_cols < 1 || criteria.grid_rows < 1 || !(criteria.max_still_motion_px > 0) ||
      !(criteria.max_edge_blur_px >= 0)) {
    return absl::InvalidArgumentError(
        "the grid needs at least one cell, the stillness bound must be positive and the blur "
        "bound >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<ViewSelector> ViewSelector::Create(const geometry::TargetSpec& target, int width,
                                                  int height, const SelectionCriteria& criteria,
                                                  std::optional<geometry::Camera> guess) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("ViewSelector: image size must be positive, got {}x{}", width, height));
  }
  if (absl::Status valid = CheckSelectionCriteria(criteria); !valid.ok()) {
    return absl::InvalidArgumentError(
        fmt::format("ViewSelector: {}", std::string(valid.message())));
  }
  return ViewSelector(target, width, height, criteria, std::move(guess));
}

ViewSelector::ViewSelector(const geometry::TargetSpec& target, int width, int height,
                           const SelectionCriteria& criteria, std::optional<geometry::Camera> guess)
    : target_(target),
      width_(width),
      height_(height),
      criteria_(criteria),
      guess_(std::move(guess)),
      cell_counts_(size_t(criteria.grid_cols * criteria.grid_rows), 0) {}

ViewShape ViewSelector::ShapeOf(std::span<const CornerObservation> corners) const {
  ViewShape shape;
  std::vector<cv::Point2f> pixels;
  std::vector<cv::Point3f> in_board;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (const CornerObservation& corner : corners) {
    sum += corner.pixel;
    pixels.emplace_back(float(corner.pixel.x()), float(corner.pixel.y()));
    const auto p = target_.CornerInBoard(corner.corner_id);
    in_board.emplace_back(float(p[0]), float(p[1]), float(p[2]));
  }
  shape.centre = corners.empty() ? Eigen::Vector2d::Zero() : Eigen::Vector2d(sum / corners.size());
  if (pixels.size() >= 3) {
    std::vector<cv::Point2f> hull;
    cv::convexHull(pixels, hull);
    shape.size_px = std::sqrt(cv::contourArea(hull));
  }
  if (pixels.size() >= 4) {
    double f = double(width_), cx = (width_ - 1) / 2.0, cy = (height_ - 1) / 2.0;
    double fy = f;
    if (guess_) {
      const auto params = guess_->Params();
      f = params[0], fy = params[1], cx = params[2], cy = params[3];
    }
    const cv::Matx33d k(f, 0, cx, 0, fy, cy, 0, 0, 1);
    cv::Vec3d rvec, tvec;
    if (cv::solvePnP(in_board, pixels, k, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE)) {
      cv::Matx33d rotation;
      cv::Rodrigues(rvec, rotation);
      shape.normal = Eigen::Vector3d(rotation(0, 2), rotation(1, 2), rotation(2, 2));
    }
  }
  shape.tilt_deg = std::acos(std::clamp(std::abs(shape.normal.z()), 0.0, 1.0)) * kRadToDeg;
  return shape;
}

size_t ViewSelector::CellOf(const Eigen::Vector2d& pixel) const {
  const int cols = criteria_.grid_cols, rows = criteria_.grid_rows;
  const int col = std::clamp(int((pixel.x() + 0.5) * cols / width_), 0, cols - 1);
  const int row = std::clamp(int((pixel.y() + 0.5) * rows / height_), 0, rows - 1);
  return size_t(row * cols + col);
}

int ViewSelector::NewCells(std::span<const CornerObservation> corners) const {
  std::vector<bool> hit(cell_counts_.size(), false);
  int fresh = 0;
  for (const CornerObservation& corner : corners) {
    const size_t cell = CellOf(corner.pixel);
    if (cell_counts_[cell] == 0 && !hit[cell]) ++fresh;
    hit[cell] = true;
  }
  return fresh;
}

std::optional<ViewRepeat> ViewSelector::FindRepeat(
    std::span<const CornerObservation> corners) const {
  return FindRepeat(corners, ShapeOf(corners));
}

std::optional<ViewRepeat> ViewSelector::FindRepeat(std::span<const CornerObservation> corners,
                                                   const ViewShape& shape) const {
  if (NewCells(corners) >= criteria_.min_new_cells) return std::nullopt;
  const double side = double(std::max(width_, height_));
  for (size_t i = 0; i < taken_.size(); ++i) {
    const ViewShape& other = taken_[i].shape;
    ViewRepeat repeat;
    repeat.taken = i;
    repeat.moved = (shape.centre - other.centre).norm() / side;
    repeat.turned_deg =
        std::acos(std::clamp(shape.normal.dot(other.normal), -1.0, 1.0)) * kRadToDeg;
    repeat.scale_change = other.size_px > 0 ? std::abs(shape.size_px / other.size_px - 1) : 1.0;
    if (repeat.moved <= criteria_.min_centre_move &&
        repeat.turned_deg <= criteria_.min_tilt_change_deg &&
        repeat.scale_change <= criteria_.min_scale_change) {
      return repeat;
    }
  }
  return std::nullopt;
}

ViewVerdict ViewSelector::JudgeSharpness(double edge_blur_px) const {
  ViewVerdict verdict;
  const double max_blur = criteria_.max_edge_blur_px;
  if (max_blur > 0 && edge_blur_px > max_blur) {
    verdict.check = ViewCheck::kBlurred;
    verdict.message = fmt::format(
        "edges blurred by {:.2f} px (at most {:.2f}); focus, or give more light for a shorter "
        "exposure",
        edge_blur_px, max_blur);
  }
  return verdict;
}

ViewVerdict ViewSelector::JudgeFrame(std::span<const CornerObservation> corners,
                                     double edge_blur_px) {
  std::map<int, Eigen::Vector2d> by_id;
  for (const CornerObservation& corner : corners) by_id[corner.corner_id] = corner.pixel;
  // Still: over the corners both frames saw, most of this frame's.
  double motion = std::numeric_limits<double>::infinity();
  if (!last_corners_.empty()) {
    motion = 0;
    size_t common = 0;
    for (const auto& [id, pixel] : by_id) {
      const auto it = last_corners_.find(id);
      if (it == last_corners_.end()) continue;
      ++common;
      motion = std::max(motion, (pixel - it->second).norm());
    }
    if (2 * common < by_id.size()) motion = std::numeric_limits<double>::infinity();
  }
  last_corners_ = std::move(by_id);

  if (!(motion < criteria_.max_still_motion_px)) {
    ViewVerdict verdict;
    verdict.check = ViewCheck::kMoving;
    verdict.message = std::isfinite(motion)
                          ? fmt::format(
                                "corners moved {:.2f} px since the last frame (at most {:.2f}); "
                                "hold the board still",
                                motion, criteria_.max_still_motion_px)
                          : "the board was not seen in the last frame; hold it still";
    return verdict;
  }
  if (ViewVerdict sharp = JudgeSharpness(edge_blur_px); sharp.check != ViewCheck::kGood) {
    return sharp;
  }
  ViewVerdict verdict;
  verdict.repeat = FindRepeat(corners, ShapeOf(corners));
  if (verdict.repeat) {
    const ViewRepeat& r = *verdict.repeat;
    verdict.check = ViewCheck::kRepeat;
    verdict.message = fmt::format(
        "too like {}: centre moved {:.0f}% of the image (needs {:.0f}%), tilt changed {:.1f} deg "
        "(needs {:.0f}), size changed {:.0f}% (needs {:.0f}%); move, tilt or bring the board "
        "nearer or farther",
        taken_[r.taken].name, 100 * r.moved, 100 * criteria_.min_centre_move, r.turned_deg,
        criteria_.min_tilt_change_deg, 100 * r.scale_change, 100 * criteria_.min_scale_change);
  }
  return verdict;
}

void ViewSelector::LoseSight() { last_corners_.clear(); }

const TakenView& ViewSelector::Take(std::string name, std::span<const CornerObservation> corners) {
  TakenView& view = taken_.emplace_back();
  view.name = std::move(name);
  view.shape = ShapeOf(corners);
  view.new_cells = NewCells(corners);
  for (const CornerObservation& corner : corners) ++cell_counts_[CellOf(corner.pixel)];
  return view;
}

CoverageGrid ViewSelector::Coverage() const {
  CoverageGrid grid;
  grid.cols = criteria_.grid_cols;
  grid.rows = criteria_.grid_rows;
  grid.counts = cell_counts_;
  const auto covered =
      std::count_if(cell_counts_.begin(), cell_counts_.end(), [](int count) { return count > 0; });
  grid.covered_fraction = double(covered) / double(cell_counts_.size());
  return grid;
}

}  // namespace iris::calib
