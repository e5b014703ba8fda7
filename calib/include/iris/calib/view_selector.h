// Which views of a target are worth keeping for a calibration: the rules a
// live calibration applies to each camera frame before taking it, and that a
// folder of images can be checked against for near-duplicates.
//
// A view is
//   - sharp: the detector's edge blur (TargetDetection::edge_blur_px, a
//     Gaussian sigma in px) is at most max_edge_blur_px (0: any blur);
//   - still: every corner moved less than max_still_motion_px since the
//     previous frame judged, over the corners both saw (so the first frame of
//     a pose is never still);
//   - new: it puts corners in at least min_new_cells coverage cells that no
//     taken view fills, or, against every taken view, its board centre moved
//     more than min_centre_move of the image's larger side, or its normal
//     turned more than min_tilt_change_deg, or its apparent size changed by
//     more than min_scale_change.
//
// Poses for the "new" test come from a guessed pinhole camera (`guess`'s fx
// fy cx cy when given, its distortion ignored; else f = image width and the
// principal point at the centre), good enough to compare views with each
// other. Pixels as in calibrate.h; coverage cell (row r, col c) as in
// quality.h's CoverageGrid.
//
// The selector only judges and remembers: what to do with a view (keep it,
// how many to keep, when to stop) is its owner's. Not thread-safe.
//
// Example (a live camera):
//   absl::StatusOr<ViewSelector> selector = ViewSelector::Create(target, 1280, 960);
//   for (const Frame& frame : frames) {
//     absl::StatusOr<TargetDetection> found = DetectTarget(target, GreyOf(frame));
//     if (!found.ok()) {
//       selector->LoseSight();
//       continue;
//     }
//     const ViewVerdict verdict = selector->JudgeFrame(found->corners, found->edge_blur_px);
//     if (verdict.check == ViewCheck::kGood) {
//       selector->Take(fmt::format("frame {}", frame.sequence), found->corners);
//     } else {
//       fmt::print("{}\n", verdict.message);
//     }
//   }
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/quality.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"

namespace iris::calib {

struct SelectionCriteria {
  double max_edge_blur_px = 1.5;     // sharp: detector's edge blur sigma, px (0: any)
  double max_still_motion_px = 0.5;  // still: largest corner motion since the last frame
  double min_centre_move = 0.10;     // new: fraction of max(width, height)
  double min_tilt_change_deg = 10;   // new: angle between board normals
  double min_scale_change = 0.25;    // new: |size ratio - 1| of the board's outline
  int min_new_cells = 2;             // new: previously empty coverage cells it fills
  int grid_cols = 8;                 // the coverage grid (as QualityOptions)
  int grid_rows = 6;
};

// InvalidArgument, saying what is out of range, when the grid has no cell,
// the stillness bound is not positive or the blur bound is negative.
absl::Status CheckSelectionCriteria(const SelectionCriteria& criteria);

// Where a view puts the board, as the "new" test compares views.
struct ViewShape {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();   // mean corner, px
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // board z axis in the guessed camera frame
  double size_px = 0;   // sqrt of the area of the corners' convex hull (0 below 3 corners)
  double tilt_deg = 0;  // board normal vs optical axis
};

// A view taken: its name, shape, and the coverage cells it was the first to fill.
struct TakenView {
  std::string name;
  ViewShape shape;
  int new_cells = 0;
};

// How a view differs from the taken view it repeats (all within the
// criteria's bounds).
struct ViewRepeat {
  size_t taken = 0;         // index into ViewSelector::taken()
  double moved = 0;         // centre move, fraction of max(width, height)
  double turned_deg = 0;    // angle between the board normals
  double scale_change = 0;  // |size ratio - 1|; 1 when the taken view has no size
};

enum class ViewCheck { kGood, kMoving, kBlurred, kRepeat };

struct ViewVerdict {
  ViewCheck check = ViewCheck::kGood;  // the first test failed, in the order still, sharp, new
  std::string message;                 // for a person: what was seen and what to do; "" when good
  std::optional<ViewRepeat> repeat;    // with kRepeat
};

class ViewSelector {
 public:
  // For images of `width` x `height` pixels of `target`. InvalidArgument for
  // a non-positive size or criteria out of range (CheckSelectionCriteria).
  static absl::StatusOr<ViewSelector> Create(const geometry::TargetSpec& target, int width,
                                             int height, const SelectionCriteria& criteria = {},
                                             std::optional<geometry::Camera> guess = std::nullopt);

  // A camera frame in which the target was found: still (against the last
  // frame judged), then sharp, then new (against the taken views). Whatever
  // the verdict, `corners` become the reference for the next frame's
  // stillness test.
  ViewVerdict JudgeFrame(std::span<const CornerObservation> corners, double edge_blur_px);
  // The target was not seen (or not judged) in a frame: the next frame
  // cannot be still.
  void LoseSight();

  // Sharp only, for views taken on request. kGood or kBlurred.
  ViewVerdict JudgeSharpness(double edge_blur_px) const;
  // New only: the first taken view this one repeats; nullopt when it is new.
  std::optional<ViewRepeat> FindRepeat(std::span<const CornerObservation> corners) const;

  // Adds a view to the taken ones: its corners count into the coverage and
  // its shape into later "new" tests.
  const TakenView& Take(std::string name, std::span<const CornerObservation> corners);

  ViewShape ShapeOf(std::span<const CornerObservation> corners) const;
  // The taken views' corners per cell (covered_fraction over all cells).
  CoverageGrid Coverage() const;
  const std::vector<TakenView>& taken() const { return taken_; }
  const SelectionCriteria& criteria() const { return criteria_; }

 private:
  ViewSelector(const geometry::TargetSpec& target, int width, int height,
               const SelectionCriteria& criteria, std::optional<geometry::Camera> guess);
  size_t CellOf(const Eigen::Vector2d& pixel) const;
  int NewCells(std::span<const CornerObservation> corners) const;
  std::optional<ViewRepeat> FindRepeat(std::span<const CornerObservation> corners,
                                       const ViewShape& shape) const;

  geometry::TargetSpec target_;
  int width_ = 0;
  int height_ = 0;
  SelectionCriteria criteria_;
  std::optional<geometry::Camera> guess_;
  std::vector<TakenView> taken_;
  std::vector<int> cell_counts_;                 // grid_rows * grid_cols, row-major
  std::map<int, Eigen::Vector2d> last_corners_;  // the last frame judged, by corner id
};

}  // namespace iris::calib
