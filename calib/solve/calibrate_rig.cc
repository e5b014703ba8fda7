#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <set>
#include <utility>

#include "absl/status/status.h"
#include "iris/calib/rig.h"
#include "pose_block.h"
#include "rational_prior.h"
#include "reprojection_cost.h"
#include "solver_options.h"

namespace iris::calib {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr double kMadToSigma = 1.4826;  // median absolute deviation to a Gaussian's sigma
constexpr double kDegreesPerRadian = 180 / std::numbers::pi;
// Weighs a rotation against a translation when comparing relative poses: a
// radian of it moves a point a metre away by about a metre.
constexpr double kRotationMetresPerRadian = 1.0;
// A camera whose RMS in the rig exceeds its RMS alone this many times (and by
// 2 px) does not belong to one rig with the others: an error, not a warning.
constexpr double kMisfitRatio = 10;

struct Corner {
  int id;
  Eigen::Vector3d in_board;
  Eigen::Vector2d pixel;
  bool inlier = true;
  Eigen::Vector2d residual{kNaN, kNaN};
};

// One camera's observation of one rig view.
struct Sighting {
  std::vector<Corner> corners;
  bool active = false;   // in the problem
  bool dropped = false;  // taken out by the outlier rounds (fewer than 4 inliers left)
};

struct RigCamera {
  geometry::ModelId model;
  std::array<double, 16> intrinsics{};
  std::array<double, kPoseSize> cam_from_rig{};
  std::vector<Sighting> sightings;  // one per rig view
  CalibrationResult alone;
};

absl::Status CheckInputs(std::span<const RigCameraViews> cameras,
                         const RigCalibrationOptions& options) {
  if (options.min_shared_views < 1 || !(options.disagreement_ratio >= 1) ||
      (options.nominal_baseline_m &&
       !(*options.nominal_baseline_m > 0 && std::isfinite(*options.nominal_baseline_m)))) {
    return absl::InvalidArgumentError(fmt::format(
        "CalibrateRig: options out of range: min_shared_views={} (>= 1), disagreement_ratio={} "
        "(>= 1), nominal_baseline_m={} (> 0, finite)",
        options.min_shared_views, options.disagreement_ratio,
        options.nominal_baseline_m ? fmt::format("{}", *options.nominal_baseline_m) : "none"));
  }
  if (cameras.size() < 2) {
    return absl::InvalidArgumentError(
        fmt::format("CalibrateRig: a rig needs at least 2 cameras, got {}", cameras.size()));
  }
  std::set<std::string> names;
  for (const RigCameraViews& camera : cameras) {
    if (camera.name.empty()) {
      return absl::InvalidArgumentError("CalibrateRig: every camera needs a name");
    }
    if (!names.insert(camera.name).second) {
      return absl::InvalidArgumentError(
          fmt::format("CalibrateRig: camera name '{}' is given twice", camera.name));
    }
    if (camera.views.size() != cameras[0].views.size()) {
      return absl::InvalidArgumentError(fmt::format(
          "CalibrateRig: camera '{}' has {} views but camera '{}' has {}; every camera needs one "
          "entry per rig view (empty where it did not see the target)",
          camera.name, camera.views.size(), cameras[0].name, cameras[0].views.size()));
    }
  }
  return absl::OkStatus();
}

// Step 1, and the sightings for the joint problem.
absl::StatusOr<RigCamera> CalibrateAlone(const geometry::TargetSpec& target,
                                         const RigCameraViews& views,
                                         const RigCalibrationOptions& options) {
  const size_t seen = size_t(std::count_if(views.views.begin(), views.views.end(),
                                           [](const auto& view) { return !view.corners.empty(); }));
  if (seen == 0) {
    return absl::FailedPreconditionError(
        fmt::format("CalibrateRig: camera '{}' found the target in none of its {} views",
                    views.name, views.views.size()));
  }
  CalibrationOptions alone_options = options.solve;
  alone_options.model = views.model;
  alone_options.initial_camera.reset();
  alone_options.fix_aspect_ratio = alone_options.fix_principal_point = false;
  alone_options.compute_covariance = false;
  absl::StatusOr<CalibrationResult> alone =
      Calibrate(target, views.views, views.width, views.height, alone_options);
  if (!alone.ok()) {
    return absl::Status(
        alone.status().code(),
        fmt::format("CalibrateRig: camera '{}' (target found in {} of {} views): {}", views.name,
                    seen, views.views.size(), std::string(alone.status().message())));
  }
  RigCamera camera;
  camera.model = views.model;
  camera.intrinsics = alone->camera.params;
  camera.sightings.resize(views.views.size());
  for (size_t v = 0; v < views.views.size(); ++v) {
    Sighting& sighting = camera.sightings[v];
    sighting.active = alone->views[v].corners_used > 0;
    for (const CornerObservation& observation : views.views[v].corners) {
      const std::array<double, 3> in_board = target.CornerInBoard(observation.corner_id);
      sighting.corners.push_back({observation.corner_id,
                                  Eigen::Vector3d(in_board[0], in_board[1], in_board[2]),
                                  observation.pixel});
    }
  }
  camera.alone = *std::move(alone);
  return camera;
}

double PoseDistance(const geometry::Rigid3& a, const geometry::Rigid3& b) {
  const geometry::Rigid3 difference = a.Inverse() * b;
  const std::array<double, 3> angle_axis = difference.AngleAxis();
  const Eigen::Vector3d ta(a.translation.data()), tb(b.translation.data());
  return (ta - tb).norm() + kRotationMetresPerRadian * Eigen::Vector3d(angle_axis.data()).norm();
}

// Steps 2-3: the maximum spanning tree of the observation graph from camera
// 0 (Prim's), and each camera's cam_from_rig along it.
absl::Status InitialiseExtrinsics(std::span<const RigCameraViews> inputs,
                                  const std::vector<std::vector<int>>& shared,
                                  std::vector<RigCamera>* cameras, std::vector<int>* parent) {
  const size_t n = cameras->size();
  parent->assign(n, -1);
  std::vector<bool> in_tree(n, false);
  in_tree[0] = true;
  (*cameras)[0].cam_from_rig = {};
  for (size_t added = 1; added < n; ++added) {
    int best_weight = 0;
    size_t best_from = 0, best_to = 0;
    for (size_t from = 0; from < n; ++from) {
      if (!in_tree[from]) continue;
      for (size_t to = 0; to < n; ++to) {
        if (in_tree[to] || shared[from][to] <= best_weight) continue;
        best_weight = shared[from][to];
        best_from = from;
        best_to = to;
      }
    }
    if (best_weight == 0) {
      std::vector<std::string> reached, cut_off;
      for (size_t c = 0; c < n; ++c) (in_tree[c] ? reached : cut_off).push_back(inputs[c].name);
      return absl::FailedPreconditionError(fmt::format(
          "CalibrateRig: camera{} {} share{} no view with camera{} {}, directly or through other "
          "cameras: hold the target where both groups see it",
          cut_off.size() > 1 ? "s" : "", fmt::join(cut_off, ", "), cut_off.size() > 1 ? "" : "s",
          reached.size() > 1 ? "s" : "", fmt::join(reached, ", ")));
    }
    // The per-view estimates of child_from_parent, and their medoid.
    const RigCamera& from = (*cameras)[best_from];
    RigCamera& to = (*cameras)[best_to];
    std::vector<geometry::Rigid3> estimates;
    for (size_t v = 0; v < from.sightings.size(); ++v) {
      if (!from.sightings[v].active || !to.sightings[v].active) continue;
      estimates.push_back(to.alone.views[v].cam_from_board *
                          from.alone.views[v].cam_from_board.Inverse());
    }
    size_t medoid = 0;
    double best_sum = kInfinity;
    for (size_t i = 0; i < estimates.size(); ++i) {
      double sum = 0;
      for (const geometry::Rigid3& other : estimates) sum += PoseDistance(estimates[i], other);
      if (sum < best_sum) {
        best_sum = sum;
        medoid = i;
      }
    }
    to.cam_from_rig = PoseFromRigid(estimates[medoid] * RigidFromPose(from.cam_from_rig));
    in_tree[best_to] = true;
    (*parent)[best_to] = int(best_from);
  }
  return absl::OkStatus();
}

// Step 4: each view's board in the rig frame, from the camera that used most
// of its corners; nullopt where none did.
std::vector<std::optional<std::array<double, kPoseSize>>> InitialiseBoards(
    const std::vector<RigCamera>& cameras) {
  std::vector<std::optional<std::array<double, kPoseSize>>> boards(cameras[0].sightings.size());
  for (size_t v = 0; v < boards.size(); ++v) {
    int most = 0;
    for (const RigCamera& camera : cameras) {
      const int used = camera.alone.views[v].corners_used;
      if (!camera.sightings[v].active || used <= most) continue;
      most = used;
      boards[v] = PoseFromRigid(RigidFromPose(camera.cam_from_rig).Inverse() *
                                camera.alone.views[v].cam_from_board);
    }
  }
  return boards;
}

ceres::CostFunction* MakeCost(geometry::ModelId model, bool is_reference, const Corner& corner) {
  return geometry::VisitModel(model, [&](auto m) -> ceres::CostFunction* {
    using Model = decltype(m);
    if (is_reference) return new CornerReprojectionCost<Model>(corner.in_board, corner.pixel);
    return new RigCornerReprojectionCost<Model>(corner.in_board, corner.pixel);
  });
}

// The joint problem: every camera's intrinsics and cam_from_rig (camera 0's
// held at the identity by leaving it out) and every used board.
struct RigProblem {
  std::vector<RigCamera>* cameras;
  std::vector<std::optional<std::array<double, kPoseSize>>>* boards;
  std::unique_ptr<ceres::Problem> problem;
  std::shared_ptr<ceres::ParameterBlockOrdering> ordering;
};

RigProblem BuildProblem(std::vector<RigCamera>* cameras,
                        std::vector<std::optional<std::array<double, kPoseSize>>>* boards,
                        const CalibrationOptions& options) {
  const double huber_px = options.huber_px;
  RigProblem rig{cameras, boards, std::make_unique<ceres::Problem>(),
                 std::make_shared<ceres::ParameterBlockOrdering>()};
  ceres::LossFunction* loss = huber_px > 0 ? new ceres::HuberLoss(huber_px) : nullptr;
  bool loss_used = false;
  for (size_t c = 0; c < cameras->size(); ++c) {
    RigCamera& camera = (*cameras)[c];
    double* intrinsics = camera.intrinsics.data();
    rig.problem->AddParameterBlock(intrinsics, geometry::NumParams(camera.model));
    if (!options.fixed_distortion.empty()) {
      std::vector<int> fixed;
      for (int index : options.fixed_distortion) fixed.push_back(4 + index);
      rig.problem->SetManifold(intrinsics,
                               new ceres::SubsetManifold(geometry::NumParams(camera.model), fixed));
    }
    rig.ordering->AddElementToGroup(intrinsics, 1);
    if (c > 0) {
      rig.problem->AddParameterBlock(camera.cam_from_rig.data(), kPoseSize);
      rig.ordering->AddElementToGroup(camera.cam_from_rig.data(), 1);
    }
    for (size_t v = 0; v < camera.sightings.size(); ++v) {
      const Sighting& sighting = camera.sightings[v];
      if (!sighting.active || !(*boards)[v]) continue;
      double* board = (*boards)[v]->data();
      for (const Corner& corner : sighting.corners) {
        if (!corner.inlier) continue;
        ceres::CostFunction* cost = MakeCost(camera.model, c == 0, corner);
        if (c == 0) {
          rig.problem->AddResidualBlock(cost, loss, intrinsics, board);
        } else {
          rig.problem->AddResidualBlock(cost, loss, intrinsics, camera.cam_from_rig.data(), board);
        }
        loss_used = true;
      }
      if (!rig.ordering->IsMember(board)) rig.ordering->AddElementToGroup(board, 0);
    }
    // Plain least squares: a prior, not an observation that could be an outlier.
    if (ceres::CostFunction* prior = MakeUniquenessPrior(camera.model)) {
      rig.problem->AddResidualBlock(prior, nullptr, intrinsics);
    }
  }
  if (!loss_used) delete loss;
  return rig;
}

void ComputeResiduals(std::vector<RigCamera>* cameras,
                      const std::vector<std::optional<std::array<double, kPoseSize>>>& boards) {
  for (size_t c = 0; c < cameras->size(); ++c) {
    RigCamera& camera = (*cameras)[c];
    for (size_t v = 0; v < camera.sightings.size(); ++v) {
      for (Corner& corner : camera.sightings[v].corners) {
        corner.residual = Eigen::Vector2d(kNaN, kNaN);
        if (!boards[v]) continue;
        std::unique_ptr<ceres::CostFunction> cost(MakeCost(camera.model, c == 0, corner));
        const double* reference[2] = {camera.intrinsics.data(), boards[v]->data()};
        const double* other[3] = {camera.intrinsics.data(), camera.cam_from_rig.data(),
                                  boards[v]->data()};
        Eigen::Vector2d residual;
        if (cost->Evaluate(c == 0 ? reference : other, residual.data(), nullptr)) {
          corner.residual = residual;
        }
      }
    }
  }
}

// As Calibrate's outlier rounds, over every camera's corners; sightings left
// with fewer than 4 inliers leave the problem. True when anything changed.
bool ClassifyOutliers(const CalibrationOptions& options, std::vector<RigCamera>* cameras) {
  std::vector<double> deviations;
  for (const RigCamera& camera : *cameras) {
    for (const Sighting& sighting : camera.sightings) {
      if (!sighting.active) continue;
      for (const Corner& corner : sighting.corners) {
        if (!corner.residual.allFinite()) continue;
        deviations.push_back(std::abs(corner.residual.x()));
        deviations.push_back(std::abs(corner.residual.y()));
      }
    }
  }
  if (deviations.empty()) return false;
  const auto middle = deviations.begin() + std::ptrdiff_t(deviations.size() / 2);
  std::nth_element(deviations.begin(), middle, deviations.end());
  const double threshold =
      std::max(options.outlier_sigma * kMadToSigma * *middle, options.outlier_min_px);
  bool changed = false;
  for (RigCamera& camera : *cameras) {
    for (Sighting& sighting : camera.sightings) {
      if (!sighting.active) continue;
      int inliers = 0;
      for (Corner& corner : sighting.corners) {
        const bool inlier = corner.residual.norm() <= threshold;  // false for NaN
        changed |= inlier != corner.inlier;
        corner.inlier = inlier;
        inliers += inlier;
      }
      if (inliers < 4) {
        sighting.active = false;
        sighting.dropped = true;
        for (Corner& corner : sighting.corners) corner.inlier = false;
        changed = true;
      }
    }
  }
  return changed;
}

// Step 5's outcome per camera, and the totals.
struct Totals {
  double squared = 0;
  int used = 0;
  int outliers = 0;
};

RigCameraResult SummarizeCamera(
    const RigCameraViews& input, const RigCamera& camera,
    const std::vector<std::optional<std::array<double, kPoseSize>>>& boards, Totals* totals) {
  RigCameraResult result;
  result.name = input.name;
  const int num_params = geometry::NumParams(camera.model);
  result.camera = camera.alone.camera;
  std::copy_n(camera.intrinsics.begin(), num_params, result.camera.params.begin());
  result.cam_from_rig = RigidFromPose(camera.cam_from_rig);
  result.baseline_m = Eigen::Vector3d(result.cam_from_rig.translation.data()).norm();
  result.rms_alone_px = camera.alone.rms_px;
  double squared = 0;
  for (size_t v = 0; v < camera.sightings.size(); ++v) {
    const Sighting& sighting = camera.sightings[v];
    ViewResult& view = result.views.emplace_back();
    view.name = input.views[v].name;
    view.rms_px = kNaN;
    view.corners_used = view.outliers = 0;
    if (!sighting.corners.empty()) ++result.views_seen;
    // A dropped sighting keeps its residuals, all outliers (as Calibrate's views).
    if (!boards[v] || !(sighting.active || sighting.dropped)) continue;
    view.cam_from_board = result.cam_from_rig * RigidFromPose(*boards[v]);
    double view_squared = 0;
    for (const Corner& corner : sighting.corners) {
      view.residuals.push_back({corner.id, corner.pixel, corner.residual, !corner.inlier});
      if (!corner.inlier) {
        ++view.outliers;
        continue;
      }
      ++view.corners_used;
      view_squared += corner.residual.squaredNorm();
    }
    if (view.corners_used > 0) view.rms_px = std::sqrt(view_squared / view.corners_used);
    squared += view_squared;
    result.corners_used += view.corners_used;
    result.outliers += view.outliers;
  }
  result.rms_px = std::sqrt(squared / std::max(result.corners_used, 1));
  totals->squared += squared;
  totals->used += result.corners_used;
  totals->outliers += result.outliers;
  return result;
}

// Step 6's covariance: the intrinsics' and extrinsics' standard deviations.
// (J^T J)^-1 over the cameras' blocks, the boards eliminated: J^T J's board
// blocks are 6x6 and independent of each other, so the cameras' part of the
// inverse is the inverse of the Schur complement S = H_cc - sum_b H_cb
// H_bb^-1 H_bc, a few dozen rows. Ceres's Covariance factors the whole
// matrix instead, which took half the calibration's time. The columns are
// the blocks' tangent spaces (held terms left out); nullopt when S is
// singular (some combination of the cameras' parameters is not observed).
std::optional<Eigen::MatrixXd> CameraCovariance(ceres::Problem* problem,
                                                const std::vector<double*>& camera_blocks,
                                                const std::vector<double*>& boards,
                                                int camera_columns) {
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.parameter_blocks = camera_blocks;
  evaluate.parameter_blocks.insert(evaluate.parameter_blocks.end(), boards.begin(), boards.end());
  // The information matrix of the least-squares fit, not Huber-reweighted.
  evaluate.apply_loss_function = false;
  ceres::CRSMatrix jacobian;
  if (!problem->Evaluate(evaluate, nullptr, nullptr, nullptr, &jacobian)) return std::nullopt;
  const int n = camera_columns;
  Eigen::MatrixXd h_cc = Eigen::MatrixXd::Zero(n, n);
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, kPoseSize>> h_cb(
      boards.size(), Eigen::Matrix<double, Eigen::Dynamic, kPoseSize>::Zero(n, kPoseSize));
  std::vector<Eigen::Matrix<double, kPoseSize, kPoseSize>> h_bb(
      boards.size(), Eigen::Matrix<double, kPoseSize, kPoseSize>::Zero());
  std::vector<std::pair<int, double>> camera_part;
  for (int row = 0; row < jacobian.num_rows; ++row) {
    camera_part.clear();
    Eigen::Matrix<double, kPoseSize, 1> board_part = Eigen::Matrix<double, kPoseSize, 1>::Zero();
    int board = -1;
    for (int k = jacobian.rows[size_t(row)]; k < jacobian.rows[size_t(row) + 1]; ++k) {
      const int column = jacobian.cols[size_t(k)];
      const double value = jacobian.values[size_t(k)];
      if (column < n) {
        camera_part.emplace_back(column, value);
      } else {
        board = (column - n) / kPoseSize;  // a residual sees one board at most
        board_part((column - n) % kPoseSize) = value;
      }
    }
    for (const auto& [i, a] : camera_part) {
      for (const auto& [j, b] : camera_part) h_cc(i, j) += a * b;
      if (board >= 0) h_cb[size_t(board)].row(i) += a * board_part.transpose();
    }
    if (board >= 0) h_bb[size_t(board)] += board_part * board_part.transpose();
  }
  Eigen::MatrixXd schur = h_cc;
  for (size_t b = 0; b < boards.size(); ++b) {
    const Eigen::LDLT<Eigen::Matrix<double, kPoseSize, kPoseSize>> board_inverse(h_bb[b]);
    if (board_inverse.info() != Eigen::Success) return std::nullopt;
    schur -= h_cb[b] * board_inverse.solve(h_cb[b].transpose());
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(schur);
  const Eigen::VectorXd& values = eigen.eigenvalues();
  // As Ceres's default: singular below a reciprocal condition number of 1e-14.
  if (!(values.minCoeff() > 1e-14 * values.maxCoeff())) return std::nullopt;
  return eigen.eigenvectors() * values.cwiseInverse().asDiagonal() *
         eigen.eigenvectors().transpose();
}

void ComputeCovariance(const Totals& totals, int active_boards,
                       const std::vector<int>& fixed_distortion, RigProblem* rig,
                       std::vector<RigCameraResult>* results) {
  std::vector<RigCamera>& cameras = *rig->cameras;
  int free_params = kPoseSize * active_boards;
  // The cameras' blocks and where their tangent columns start; the ambient
  // index of each intrinsics column (the held terms have none).
  std::vector<double*> camera_blocks;
  std::vector<int> intrinsics_column(cameras.size()), extrinsics_column(cameras.size(), -1);
  std::vector<std::vector<int>> free_terms(cameras.size());
  int columns = 0;
  for (size_t c = 0; c < cameras.size(); ++c) {
    const int num_params = geometry::NumParams(cameras[c].model);
    for (int i = 0; i < num_params; ++i) {
      const bool held = std::find(fixed_distortion.begin(), fixed_distortion.end(), i - 4) !=
                        fixed_distortion.end();
      if (!held) free_terms[c].push_back(i);
    }
    camera_blocks.push_back(cameras[c].intrinsics.data());
    intrinsics_column[c] = columns;
    columns += int(free_terms[c].size());
    if (c > 0) {
      camera_blocks.push_back(cameras[c].cam_from_rig.data());
      extrinsics_column[c] = columns;
      columns += kPoseSize;
    }
  }
  free_params += columns;
  std::vector<double*> boards;
  for (std::optional<std::array<double, kPoseSize>>& board : *rig->boards) {
    if (board && rig->problem->HasParameterBlock(board->data())) boards.push_back(board->data());
  }
  const int dof = 2 * totals.used - free_params;
  const std::optional<Eigen::MatrixXd> unscaled =
      dof > 0 ? CameraCovariance(rig->problem.get(), camera_blocks, boards, columns) : std::nullopt;
  const double sigma2 = dof > 0 ? totals.squared / dof : kInfinity;
  for (size_t c = 0; c < cameras.size(); ++c) {
    RigCameraResult& result = (*results)[c];
    const int num_params = geometry::NumParams(cameras[c].model);
    // Held terms have no spread (0, as Calibrate reports them) even unsolved.
    result.param_std.assign(size_t(num_params), 0.0);
    for (size_t k = 0; k < free_terms[c].size(); ++k) {
      const int column = intrinsics_column[c] + int(k);
      result.param_std[size_t(free_terms[c][k])] =
          unscaled ? std::sqrt(std::max(0.0, sigma2 * (*unscaled)(column, column))) : kInfinity;
    }
    if (c == 0) continue;
    if (!unscaled) {
      result.rotation_std_deg.fill(kInfinity);
      result.translation_std_mm.fill(kInfinity);
      result.baseline_std_mm = kInfinity;
      continue;
    }
    const Eigen::Matrix<double, kPoseSize, kPoseSize> extrinsics =
        sigma2 * unscaled->block<kPoseSize, kPoseSize>(extrinsics_column[c], extrinsics_column[c]);
    for (int i = 0; i < 3; ++i) {
      result.rotation_std_deg[size_t(i)] =
          std::sqrt(std::max(0.0, extrinsics(i, i))) * kDegreesPerRadian;
      result.translation_std_mm[size_t(i)] =
          std::sqrt(std::max(0.0, extrinsics(3 + i, 3 + i))) * 1e3;
    }
    // |centre| = |t|: its variance along t's direction.
    const Eigen::Vector3d t(result.cam_from_rig.translation.data());
    const Eigen::Vector3d direction = t.normalized();
    const double variance = direction.dot(extrinsics.bottomRightCorner<3, 3>() * direction);
    result.baseline_std_mm = std::sqrt(std::max(0.0, variance)) * 1e3;
  }
}

std::vector<Warning> CheckRig(std::span<const RigCameraViews> inputs,
                              const RigCalibrationOptions& options,
                              const std::vector<std::vector<int>>& shared,
                              const std::vector<RigCameraResult>& cameras) {
  std::vector<Warning> warnings;
  for (size_t c = 1; c < cameras.size(); ++c) {
    const int parent = cameras[c].parent;
    const int count = shared[c][size_t(parent)];
    if (count < options.min_shared_views) {
      warnings.push_back(
          {"few_shared_views",
           fmt::format("cameras {} and {} share {} view{} (fewer than {}): their relative pose "
                       "rests on too few instants; hold the target where both see it",
                       inputs[size_t(parent)].name, inputs[c].name, count, count == 1 ? "" : "s",
                       options.min_shared_views)});
    }
  }
  // Where views disagree, every camera that shares them fits worse: one
  // warning names them all.
  std::vector<std::string> worse;
  for (const RigCameraResult& camera : cameras) {
    if (camera.rms_px > options.disagreement_ratio * camera.rms_alone_px &&
        camera.rms_px > camera.rms_alone_px + 0.1) {
      worse.push_back(fmt::format("{} {:.3f} px in the rig against {:.3f} px alone", camera.name,
                                  camera.rms_px, camera.rms_alone_px));
    }
  }
  if (!worse.empty()) {
    warnings.push_back({"extrinsics_disagree",
                        fmt::format("the views disagree with one pose of the cameras in the rig "
                                    "({}): a loose mount, or frames of a moving target not taken "
                                    "at the same instant",
                                    fmt::join(worse, "; "))});
  }
  if (options.nominal_baseline_m) {
    const RigCameraResult& camera = cameras[1];
    const double nominal = *options.nominal_baseline_m;
    const double off_mm = std::abs(camera.baseline_m - nominal) * 1e3;
    if (off_mm > 0.05 * nominal * 1e3 && off_mm > 3 * camera.baseline_std_mm) {
      warnings.push_back(
          {"baseline_off_nominal",
           fmt::format("the baseline from {} to {} is {:.1f} +- {:.2f} mm, {:.1f} mm from the "
                       "nominal {:.1f} mm: check the mount, the target's square size, or the "
                       "nominal value",
                       cameras[0].name, camera.name, camera.baseline_m * 1e3,
                       camera.baseline_std_mm, off_mm, nominal * 1e3)});
    }
  }
  return warnings;
}

}  // namespace

absl::StatusOr<RigCalibrationResult> CalibrateRig(const geometry::TargetSpec& target,
                                                  std::span<const RigCameraViews> inputs,
                                                  const RigCalibrationOptions& options) {
  const auto start_time = std::chrono::steady_clock::now();
  if (absl::Status status = CheckInputs(inputs, options); !status.ok()) return status;

  // 1. Each camera alone.
  std::vector<RigCamera> cameras;
  for (const RigCameraViews& input : inputs) {
    absl::StatusOr<RigCamera> camera = CalibrateAlone(target, input, options);
    if (!camera.ok()) return camera.status();
    cameras.push_back(*std::move(camera));
  }
  const size_t num_views = inputs[0].views.size();
  RigCalibrationResult result;
  result.shared_views.assign(cameras.size(), std::vector<int>(cameras.size(), 0));
  for (size_t i = 0; i < cameras.size(); ++i) {
    for (size_t j = 0; j < cameras.size(); ++j) {
      for (size_t v = 0; v < num_views; ++v) {
        result.shared_views[i][j] +=
            cameras[i].sightings[v].active && cameras[j].sightings[v].active;
      }
    }
  }

  // 2-4. The start.
  std::vector<int> parent;
  if (absl::Status status = InitialiseExtrinsics(inputs, result.shared_views, &cameras, &parent);
      !status.ok()) {
    return status;
  }
  std::vector<std::optional<std::array<double, kPoseSize>>> boards = InitialiseBoards(cameras);

  // 5. The joint solve, with outlier rounds.
  const ceres::Solver::Options solver_options_template =
      SchurSolverOptions(options.solve.max_iterations);
  RigProblem rig = BuildProblem(&cameras, &boards, options.solve);
  {
    // First with every camera's intrinsics held: poses from views that do
    // not fit one rig (unsynchronised frames) must not drag a lens away
    // before the outlier rounds see them.
    for (RigCamera& camera : cameras)
      rig.problem->SetParameterBlockConstant(camera.intrinsics.data());
    ceres::Solver::Options solver_options = solver_options_template;
    solver_options.linear_solver_ordering = rig.ordering;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, rig.problem.get(), &summary);
    result.iterations += int(summary.iterations.size()) - 1;
  }
  for (int round = 0;; ++round) {
    rig = BuildProblem(&cameras, &boards, options.solve);
    ceres::Solver::Options solver_options = solver_options_template;
    solver_options.linear_solver_ordering = rig.ordering;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, rig.problem.get(), &summary);
    result.iterations += int(summary.iterations.size()) - 1;
    if (!summary.IsSolutionUsable()) {
      return absl::InternalError(
          fmt::format("CalibrateRig: the joint refinement failed: {}", summary.message));
    }
    ComputeResiduals(&cameras, boards);
    if (round >= options.solve.outlier_rounds || !ClassifyOutliers(options.solve, &cameras)) break;
  }

  // 6. Results, covariance and checks.
  Totals totals;
  for (size_t c = 0; c < cameras.size(); ++c) {
    result.cameras.push_back(SummarizeCamera(inputs[c], cameras[c], boards, &totals));
    result.cameras.back().parent = parent[c];
  }
  for (const RigCameraResult& camera : result.cameras) {
    if (camera.rms_px > std::max(kMisfitRatio * camera.rms_alone_px, camera.rms_alone_px + 2.0)) {
      return absl::FailedPreconditionError(fmt::format(
          "CalibrateRig: the views do not fit one rig: camera {} has an RMS of {:.2f} px in the "
          "rig against {:.3f} px alone. Were the cameras' frames taken at the same instants "
          "(synchronised), and are the folders' images paired in the same order?",
          camera.name, camera.rms_px, camera.rms_alone_px));
    }
  }
  int active_boards = 0;
  for (size_t v = 0; v < num_views; ++v) {
    bool used = false;
    for (const RigCamera& camera : cameras) used |= camera.sightings[v].active;
    if (boards[v] && used) {
      result.rig_from_board.push_back(RigidFromPose(*boards[v]));
      ++active_boards;
    } else {
      result.rig_from_board.push_back(std::nullopt);
    }
  }
  result.rms_px = std::sqrt(totals.squared / std::max(totals.used, 1));
  result.corners_used = totals.used;
  result.outliers = totals.outliers;
  if (options.solve.compute_covariance) {
    ComputeCovariance(totals, active_boards, options.solve.fixed_distortion, &rig, &result.cameras);
  }
  result.warnings = CheckRig(inputs, options, result.shared_views, result.cameras);
  result.solve_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return result;
}

}  // namespace iris::calib
