#include "iris/calib/calibrate.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>

#include "absl/status/status.h"
#include "iris/calib/homography.h"
#include "iris/calib/zhang.h"
#include "pose_block.h"
#include "rational_prior.h"
#include "reprojection_cost.h"
#include "solver_options.h"

namespace iris::calib {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInfinity = std::numeric_limits<double>::infinity();
// Median absolute deviation to sigma for a Gaussian.
constexpr double kMadToSigma = 1.4826;
// As the quality report's principal_point_off_centre: beyond this fraction
// of the image size from the centre, the solve is tried again from a
// centred start.
constexpr double kOffCentreFraction = 0.1;

// x + E * delta: free intrinsics move, fixed ones stay, and with a fixed
// aspect ratio fy moves with fx. ceres::SubsetManifold holds terms fixed but
// cannot tie fy to fx; one linear map does both, and the covariance Ceres
// reports in the ambient space then has fy's variance follow fx's.
class IntrinsicsManifold : public ceres::Manifold {
 public:
  explicit IntrinsicsManifold(Eigen::MatrixXd basis)
      : basis_(std::move(basis)),
        pseudo_inverse_((basis_.transpose() * basis_).ldlt().solve(basis_.transpose())) {}

  int AmbientSize() const override { return int(basis_.rows()); }
  int TangentSize() const override { return int(basis_.cols()); }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    const Eigen::VectorXd moved = Eigen::Map<const Eigen::VectorXd>(x, basis_.rows()) +
                                  basis_ * Eigen::Map<const Eigen::VectorXd>(delta, basis_.cols());
    Eigen::Map<Eigen::VectorXd>(x_plus_delta, basis_.rows()) = moved;
    return true;
  }
  bool PlusJacobian(const double* /*x*/, double* jacobian) const override {
    Eigen::Map<RowMajor>(jacobian, basis_.rows(), basis_.cols()) = basis_;
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    const Eigen::VectorXd difference = Eigen::Map<const Eigen::VectorXd>(y, basis_.rows()) -
                                       Eigen::Map<const Eigen::VectorXd>(x, basis_.rows());
    Eigen::Map<Eigen::VectorXd>(y_minus_x, basis_.cols()) = pseudo_inverse_ * difference;
    return true;
  }
  bool MinusJacobian(const double* /*x*/, double* jacobian) const override {
    Eigen::Map<RowMajor>(jacobian, basis_.cols(), basis_.rows()) = pseudo_inverse_;
    return true;
  }

 private:
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::MatrixXd basis_;           // ambient x tangent
  Eigen::MatrixXd pseudo_inverse_;  // tangent x ambient
};

struct Corner {
  int id;
  Eigen::Vector3d in_board;
  Eigen::Vector2d pixel;
};

struct View {
  std::vector<Corner> corners;
  std::array<double, kPoseSize> cam_from_board{};
  bool active = false;       // in the problem
  std::vector<bool> inlier;  // per corner
  std::vector<Eigen::Vector2d> residuals;
};

ceres::CostFunction* MakeCost(geometry::ModelId model, const Corner& corner) {
  return geometry::VisitModel(model, [&](auto m) -> ceres::CostFunction* {
    return new CornerReprojectionCost<decltype(m)>(corner.in_board, corner.pixel);
  });
}

// Projected - observed, NaN when the corner is behind the camera.
Eigen::Vector2d Residual(geometry::ModelId model, const double* intrinsics, const View& view,
                         const Corner& corner) {
  return geometry::VisitModel(model, [&](auto m) {
    const CornerReprojectionCost<decltype(m)> cost(corner.in_board, corner.pixel);
    const double* parameters[2] = {intrinsics, view.cam_from_board.data()};
    Eigen::Vector2d residual;
    if (!cost.Evaluate(parameters, residual.data(), nullptr)) return Eigen::Vector2d(kNaN, kNaN);
    return residual;
  });
}

// The directions the intrinsics may move in (columns of E, see
// IntrinsicsManifold).
Eigen::MatrixXd FreeDirections(int num_params, const CalibrationOptions& options,
                               double aspect_ratio) {
  std::vector<bool> fixed(size_t(num_params), false);
  if (options.fix_principal_point) fixed[2] = fixed[3] = true;
  for (int index : options.fixed_distortion) fixed[size_t(4 + index)] = true;
  std::vector<Eigen::VectorXd> columns;
  for (int i = 0; i < num_params; ++i) {
    if (fixed[size_t(i)] || (i == 1 && options.fix_aspect_ratio)) continue;
    Eigen::VectorXd column = Eigen::VectorXd::Unit(num_params, i);
    if (i == 0 && options.fix_aspect_ratio) column(1) = aspect_ratio;
    columns.push_back(column);
  }
  Eigen::MatrixXd basis(num_params, Eigen::Index(columns.size()));
  for (size_t c = 0; c < columns.size(); ++c) basis.col(Eigen::Index(c)) = columns[c];
  return basis;
}

absl::Status CheckOptions(const CalibrationOptions& options, int width, int height) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("Calibrate: image size must be positive, got {}x{}", width, height));
  }
  const int num_distortion = geometry::NumParams(options.model) - 4;
  for (int index : options.fixed_distortion) {
    if (num_distortion == 0) {
      return absl::InvalidArgumentError(fmt::format(
          "Calibrate: fixed_distortion index {} given, but model {} has no distortion terms", index,
          geometry::ModelName(options.model)));
    }
    if (index < 0 || index >= num_distortion) {
      return absl::InvalidArgumentError(fmt::format(
          "Calibrate: fixed_distortion index {} is out of range; model {} has {} distortion "
          "terms (indices 0..{})",
          index, geometry::ModelName(options.model), num_distortion, num_distortion - 1));
    }
  }
  if (!(options.huber_px >= 0)) {
    return absl::InvalidArgumentError(fmt::format(
        "Calibrate: huber_px must be >= 0 (0 = no robust loss), got {}", options.huber_px));
  }
  if (options.outlier_rounds < 0 || !(options.outlier_sigma > 0) ||
      !(options.outlier_min_px >= 0)) {
    return absl::InvalidArgumentError(fmt::format(
        "Calibrate: outlier options out of range: outlier_rounds={} (>= 0), outlier_sigma={} "
        "(> 0), outlier_min_px={} (>= 0)",
        options.outlier_rounds, options.outlier_sigma, options.outlier_min_px));
  }
  if (options.max_iterations <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("Calibrate: max_iterations must be positive, got {}", options.max_iterations));
  }
  if (const auto& initial = options.initial_camera) {
    if (initial->model != options.model || initial->width != width || initial->height != height) {
      return absl::InvalidArgumentError(fmt::format(
          "Calibrate: initial_camera is a {} {}x{} camera but the calibration is {} {}x{}",
          geometry::ModelName(initial->model), initial->width, initial->height,
          geometry::ModelName(options.model), width, height));
    }
    if (!(initial->params[0] > 0) || !(initial->params[1] > 0)) {
      return absl::InvalidArgumentError(
          fmt::format("Calibrate: initial_camera focal lengths must be positive, got {} {}",
                      initial->params[0], initial->params[1]));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<View>> CollectCorners(const geometry::TargetSpec& target,
                                                 std::span<const ViewObservations> views) {
  const int num_corners = target.NumCorners();
  std::vector<View> result(views.size());
  for (size_t v = 0; v < views.size(); ++v) {
    std::vector<bool> seen(size_t(num_corners), false);
    for (const CornerObservation& observation : views[v].corners) {
      if (observation.corner_id < 0 || observation.corner_id >= num_corners) {
        return absl::InvalidArgumentError(fmt::format(
            "Calibrate: view {} ('{}') has corner id {}, outside the target's ids 0..{}", v,
            views[v].name, observation.corner_id, num_corners - 1));
      }
      if (seen[size_t(observation.corner_id)]) {
        return absl::InvalidArgumentError(
            fmt::format("Calibrate: view {} ('{}') has corner id {} more than once", v,
                        views[v].name, observation.corner_id));
      }
      seen[size_t(observation.corner_id)] = true;
      if (!observation.pixel.allFinite()) {
        return absl::InvalidArgumentError(
            fmt::format("Calibrate: view {} ('{}') has a non-finite pixel for corner {}", v,
                        views[v].name, observation.corner_id));
      }
      const std::array<double, 3> in_board = target.CornerInBoard(observation.corner_id);
      result[v].corners.push_back({observation.corner_id,
                                   Eigen::Vector3d(in_board[0], in_board[1], in_board[2]),
                                   observation.pixel});
    }
  }
  return result;
}

// One least-squares problem over the inlier corners of the active views.
std::unique_ptr<ceres::Problem> BuildProblem(geometry::ModelId model, double* intrinsics,
                                             const Eigen::MatrixXd& free_directions,
                                             std::vector<View>* views, double huber_px,
                                             ceres::ParameterBlockOrdering* ordering) {
  auto problem = std::make_unique<ceres::Problem>();
  // One loss object for every residual; the problem frees it once.
  ceres::LossFunction* loss = huber_px > 0 ? new ceres::HuberLoss(huber_px) : nullptr;
  const int num_params = geometry::NumParams(model);
  problem->AddParameterBlock(intrinsics, num_params);
  if (free_directions.cols() < num_params) {
    problem->SetManifold(intrinsics, new IntrinsicsManifold(free_directions));
  }
  ordering->AddElementToGroup(intrinsics, 1);
  bool loss_used = false;
  for (View& view : *views) {
    if (!view.active) continue;
    for (size_t c = 0; c < view.corners.size(); ++c) {
      if (!view.inlier[c]) continue;
      problem->AddResidualBlock(MakeCost(model, view.corners[c]), loss, intrinsics,
                                view.cam_from_board.data());
      loss_used = true;
    }
    ordering->AddElementToGroup(view.cam_from_board.data(), 0);
  }
  if (!loss_used) delete loss;
  // Plain least squares: a prior, not an observation that could be an outlier.
  if (ceres::CostFunction* prior = MakeUniquenessPrior(model)) {
    problem->AddResidualBlock(prior, nullptr, intrinsics);
  }
  return problem;
}

void ComputeResiduals(geometry::ModelId model, const double* intrinsics, std::vector<View>* views) {
  for (View& view : *views) {
    if (view.inlier.empty()) continue;  // never usable
    view.residuals.resize(view.corners.size());
    for (size_t c = 0; c < view.corners.size(); ++c) {
      view.residuals[c] = Residual(model, intrinsics, view, view.corners[c]);
    }
  }
}

// Flags corners beyond the threshold as outliers (and views left with fewer
// than 4 corners as inactive); true when anything changed.
bool ClassifyOutliers(const CalibrationOptions& options, std::vector<View>* views) {
  std::vector<double> deviations;
  for (const View& view : *views) {
    if (!view.active) continue;
    for (const Eigen::Vector2d& r : view.residuals) {
      if (r.allFinite()) {
        deviations.push_back(std::abs(r.x()));
        deviations.push_back(std::abs(r.y()));
      }
    }
  }
  if (deviations.empty()) return false;
  const auto middle = deviations.begin() + std::ptrdiff_t(deviations.size() / 2);
  std::nth_element(deviations.begin(), middle, deviations.end());
  const double robust_sigma = kMadToSigma * *middle;
  const double threshold = std::max(options.outlier_sigma * robust_sigma, options.outlier_min_px);
  bool changed = false;
  for (View& view : *views) {
    if (!view.active) continue;
    int inliers = 0;
    for (size_t c = 0; c < view.corners.size(); ++c) {
      const bool inlier = view.residuals[c].norm() <= threshold;  // false for NaN
      changed |= inlier != view.inlier[c];
      view.inlier[c] = inlier;
      inliers += inlier;
    }
    if (inliers < 4) {
      view.active = false;
      std::fill(view.inlier.begin(), view.inlier.end(), false);
      changed = true;
    }
  }
  return changed;
}

// RMS of the inlier residuals of the active views.
double InlierRms(const std::vector<View>& views) {
  double squared = 0;
  int count = 0;
  for (const View& view : views) {
    if (!view.active) continue;
    for (size_t c = 0; c < view.corners.size(); ++c) {
      if (!view.inlier[c]) continue;
      squared += view.residuals[c].squaredNorm();
      ++count;
    }
  }
  return count == 0 ? kInfinity : std::sqrt(squared / count);
}

// Step 1: the homographies of the views with at least 4 corners that fit one.
struct Homographies {
  std::vector<Eigen::Matrix3d> board_to_pixel;
  std::vector<size_t> view;  // index of each one's view
};

absl::StatusOr<Homographies> FitHomographies(const std::vector<View>& views,
                                             std::span<const ViewObservations> observations,
                                             size_t min_views, const CalibrationOptions& options) {
  Homographies homographies;
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].corners.size() < 4) continue;
    std::vector<Eigen::Vector2d> in_board, pixels;
    for (const Corner& corner : views[v].corners) {
      in_board.push_back(corner.in_board.head<2>());
      pixels.push_back(corner.pixel);
    }
    if (std::optional<Eigen::Matrix3d> h = FitHomography(in_board, pixels)) {
      homographies.board_to_pixel.push_back(*h);
      homographies.view.push_back(v);
    }
  }
  if (homographies.board_to_pixel.size() >= min_views) return homographies;
  std::string listing;
  for (size_t v = 0; v < views.size() && v < 8; ++v) {
    listing += fmt::format("{}'{}': {} corners", v == 0 ? "" : ", ", observations[v].name,
                           views[v].corners.size());
  }
  if (views.size() > 8) listing += ", ...";
  return absl::FailedPreconditionError(fmt::format(
      "Calibrate: need at least {} views with >= 4 non-collinear corners{}, got {} of {} "
      "views{}{}",
      min_views, options.fix_principal_point ? "" : " (1 with fix_principal_point)",
      homographies.board_to_pixel.size(), views.size(), listing.empty() ? "" : ": ", listing));
}

// Step 2: K by Zhang's closed form, or with the principal point held at the
// image centre (`centred`); no distortion.
absl::StatusOr<std::array<double, 16>> ClosedFormIntrinsics(const Homographies& homographies,
                                                            int width, int height,
                                                            const CalibrationOptions& options,
                                                            bool centred) {
  std::array<double, 16> start{};
  absl::StatusOr<Eigen::Matrix3d> k =
      IntrinsicsFromHomographies(homographies.board_to_pixel, width, height, centred);
  if (!k.ok()) {
    return absl::Status(k.status().code(), fmt::format("Calibrate: initial intrinsics: {}",
                                                       std::string(k.status().message())));
  }
  start[0] = (*k)(0, 0);
  start[1] = (*k)(1, 1);
  start[2] = (*k)(0, 2);
  start[3] = (*k)(1, 2);
  if (options.fix_principal_point) {
    start[2] = (width - 1) / 2.0;
    start[3] = (height - 1) / 2.0;
  }
  if (options.fix_aspect_ratio) start[0] = start[1] = std::sqrt(start[0] * start[1]);
  return start;
}

// What every solve of one calibration shares.
struct Refinement {
  geometry::ModelId model;
  const CalibrationOptions& options;
  const Homographies& homographies;
  Eigen::MatrixXd free_directions;
  ceres::Solver::Options solver_options;
  size_t min_views;
};

// One refined solution. The problem points into `intrinsics` and `views`:
// the object stays where it was built.
struct Solution {
  std::array<double, 16> intrinsics{};
  std::vector<View> views;
  std::unique_ptr<ceres::Problem> problem;
};

// Steps 3-4: from `start`, poses from the homographies, then solves with
// outlier rounds. `solution->views` are the collected views, without poses.
absl::Status Refine(const Refinement& refinement, const std::array<double, 16>& start,
                    Solution* solution, int* iterations) {
  const CalibrationOptions& options = refinement.options;
  solution->intrinsics = start;
  Eigen::Matrix3d k_initial;
  k_initial << start[0], 0, start[2], 0, start[1], start[3], 0, 0, 1;
  const Homographies& homographies = refinement.homographies;
  for (size_t i = 0; i < homographies.board_to_pixel.size(); ++i) {
    View& view = solution->views[homographies.view[i]];
    view.cam_from_board =
        PoseFromRigid(CamFromBoardFromHomography(k_initial, homographies.board_to_pixel[i]));
    view.active = true;
    view.inlier.assign(view.corners.size(), true);
  }
  for (int round = 0;; ++round) {
    ceres::Solver::Options solver_options = refinement.solver_options;
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    solution->problem =
        BuildProblem(refinement.model, solution->intrinsics.data(), refinement.free_directions,
                     &solution->views, options.huber_px, ordering.get());
    solver_options.linear_solver_ordering = ordering;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, solution->problem.get(), &summary);
    *iterations += int(summary.iterations.size()) - 1;
    if (!summary.IsSolutionUsable()) {
      return absl::InternalError(
          fmt::format("Calibrate: the refinement failed: {}", summary.message));
    }
    ComputeResiduals(refinement.model, solution->intrinsics.data(), &solution->views);
    if (round >= options.outlier_rounds || !ClassifyOutliers(options, &solution->views)) break;
    int active_views = 0;
    for (const View& view : solution->views) active_views += view.active;
    if (size_t(active_views) < refinement.min_views) {
      return absl::FailedPreconditionError(fmt::format(
          "Calibrate: outlier rejection left {} usable views (need {}); the corners disagree "
          "with the {} model by more than {} robust sigmas",
          active_views, refinement.min_views, geometry::ModelName(refinement.model),
          options.outlier_sigma));
    }
  }
  return absl::OkStatus();
}

// A principal point far off the centre from Zhang's start (views that
// barely differ in tilt make it ill-conditioned) can be a local minimum:
// four of OpenCV's ChArUco tutorial photos gave fx 615, cy 125 at 0.155 px
// where OpenCV's start (the principal point at the centre, as
// initIntrinsicParams2D) reaches fx 472, cy 267 at 0.149 px. Then solve
// again from that start too and keep the better fit in `best`.
void RetryFromCentre(const Refinement& refinement, const std::vector<View>& collected_views,
                     int width, int height, Solution* best, int* iterations) {
  const CalibrationOptions& options = refinement.options;
  const std::array<double, 16>& intrinsics = best->intrinsics;
  const Eigen::Vector2d centre((width - 1) / 2.0, (height - 1) / 2.0);
  const bool off_centre = std::abs(intrinsics[2] - centre.x()) > kOffCentreFraction * width ||
                          std::abs(intrinsics[3] - centre.y()) > kOffCentreFraction * height;
  if (!off_centre || options.initial_camera || options.fix_principal_point) return;
  absl::StatusOr<std::array<double, 16>> start =
      ClosedFormIntrinsics(refinement.homographies, width, height, options, /*centred=*/true);
  Solution other;
  other.views = collected_views;
  if (start.ok() && Refine(refinement, *start, &other, iterations).ok() &&
      InlierRms(other.views) < InlierRms(best->views)) {
    best->intrinsics = other.intrinsics;
    best->views = std::move(other.views);
    // The problem held the other copies: rebuild it on these for the covariance.
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    best->problem =
        BuildProblem(refinement.model, best->intrinsics.data(), refinement.free_directions,
                     &best->views, options.huber_px, ordering.get());
  }
}

// Sums over the used corners of every view, for the RMS and the covariance.
struct Totals {
  double squared = 0;
  int used = 0;
  int outliers = 0;
  int active_views = 0;
};

// Step 5, without the covariance: the camera, and per view its pose,
// residuals and RMS.
absl::StatusOr<CalibrationResult> Summarize(geometry::ModelId model, int width, int height,
                                            const Solution& solution,
                                            std::span<const ViewObservations> observations,
                                            Totals* totals) {
  const std::array<double, 16>& intrinsics = solution.intrinsics;
  const int num_params = geometry::NumParams(model);
  CalibrationResult result;
  absl::StatusOr<geometry::Camera> camera = geometry::Camera::Create(
      model, width, height, intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3],
      std::span<const double>(intrinsics.data() + 4, size_t(num_params - 4)));
  if (!camera.ok()) {
    return absl::InternalError(fmt::format("Calibrate: the refinement gave an invalid camera: {}",
                                           std::string(camera.status().message())));
  }
  result.camera = *camera;
  for (size_t v = 0; v < solution.views.size(); ++v) {
    const View& view = solution.views[v];
    ViewResult& out = result.views.emplace_back();
    out.name = observations[v].name;
    out.corners_used = 0;
    out.outliers = 0;
    out.rms_px = kNaN;
    if (view.inlier.empty()) continue;  // never usable: identity pose, no residuals
    out.cam_from_board = RigidFromPose(view.cam_from_board);
    double view_squared = 0;
    for (size_t c = 0; c < view.corners.size(); ++c) {
      const bool outlier = !view.inlier[c];
      out.residuals.push_back(
          {view.corners[c].id, view.corners[c].pixel, view.residuals[c], outlier});
      if (outlier) {
        ++out.outliers;
      } else {
        ++out.corners_used;
        view_squared += view.residuals[c].squaredNorm();
      }
    }
    if (out.corners_used > 0) out.rms_px = std::sqrt(view_squared / out.corners_used);
    totals->squared += view_squared;
    totals->used += out.corners_used;
    totals->outliers += out.outliers;
    totals->active_views += view.active;
  }
  result.rms_px = std::sqrt(totals->squared / std::max(totals->used, 1));
  result.corners_used = totals->used;
  result.outliers = totals->outliers;
  return result;
}

// Step 5's covariance of the intrinsics, into result->param_std and
// param_covariance.
void ComputeCovariance(const Refinement& refinement, const Totals& totals, Solution* solution,
                       CalibrationResult* result) {
  const int num_params = geometry::NumParams(refinement.model);
  const Eigen::MatrixXd& free_directions = refinement.free_directions;
  double* intrinsics = solution->intrinsics.data();
  result->param_std.assign(size_t(num_params), 0.0);
  const int free_params = int(free_directions.cols()) + kPoseSize * totals.active_views;
  const int dof = 2 * totals.used - free_params;
  ceres::Covariance::Options covariance_options;
  // The information matrix of the least-squares fit, not Huber-reweighted.
  covariance_options.apply_loss_function = false;
  ceres::Covariance covariance(covariance_options);
  const std::vector<std::pair<const double*, const double*>> blocks = {{intrinsics, intrinsics}};
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> unscaled(num_params,
                                                                                  num_params);
  if (dof > 0 && covariance.Compute(blocks, solution->problem.get()) &&
      covariance.GetCovarianceBlock(intrinsics, intrinsics, unscaled.data())) {
    const double sigma2 = totals.squared / dof;
    result->param_covariance = sigma2 * unscaled;
    for (int i = 0; i < num_params; ++i) {
      result->param_std[size_t(i)] = std::sqrt(std::max(0.0, result->param_covariance(i, i)));
    }
  } else {
    // Rank-deficient: some free combination of intrinsics is unobserved.
    for (int i = 0; i < num_params; ++i) {
      if (free_directions.row(i).squaredNorm() > 0) result->param_std[size_t(i)] = kInfinity;
    }
  }
}

}  // namespace

absl::StatusOr<CalibrationResult> Calibrate(const geometry::TargetSpec& target,
                                            std::span<const ViewObservations> observations,
                                            int width, int height,
                                            const CalibrationOptions& options) {
  const auto start_time = std::chrono::steady_clock::now();
  if (absl::Status status = CheckOptions(options, width, height); !status.ok()) return status;
  absl::StatusOr<std::vector<View>> collected = CollectCorners(target, observations);
  if (!collected.ok()) return collected.status();
  const geometry::ModelId model = options.model;
  const size_t min_views = options.fix_principal_point ? 1 : 2;

  // 1. Homographies of the views with enough corners.
  absl::StatusOr<Homographies> homographies =
      FitHomographies(*collected, observations, min_views, options);
  if (!homographies.ok()) return homographies.status();

  // 2. Initial intrinsics (poses follow from them in Refine).
  std::array<double, 16> start{};
  if (options.initial_camera) {
    start = options.initial_camera->params;
  } else {
    absl::StatusOr<std::array<double, 16>> closed_form =
        ClosedFormIntrinsics(*homographies, width, height, options, /*centred=*/false);
    if (!closed_form.ok()) return closed_form.status();
    start = *closed_form;
  }
  const double aspect_ratio = start[1] / start[0];

  // 3-4. Refinement with outlier rounds, again from a centred start when the
  // principal point ends far off the centre.
  const Refinement refinement{
      model,
      options,
      *homographies,
      FreeDirections(geometry::NumParams(model), options, aspect_ratio),
      SchurSolverOptions(options.max_iterations),
      min_views,
  };
  int iterations = 0;
  Solution solution;
  solution.views = *collected;
  if (absl::Status refined = Refine(refinement, start, &solution, &iterations); !refined.ok()) {
    return refined;
  }
  RetryFromCentre(refinement, *collected, width, height, &solution, &iterations);

  // 5. Results.
  Totals totals;
  absl::StatusOr<CalibrationResult> result =
      Summarize(model, width, height, solution, observations, &totals);
  if (!result.ok()) return result.status();
  result->iterations = iterations;
  if (options.compute_covariance) ComputeCovariance(refinement, totals, &solution, &*result);
  result->solve_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return result;
}

}  // namespace iris::calib
