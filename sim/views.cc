#include "views.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <variant>

#include "iris/sim/renderer.h"
#include "random.h"

namespace iris::sim {
namespace internal {
namespace {

constexpr double kDegree = std::numbers::pi / 180;
// Random views: how much of the image the board spans, the border it keeps
// from the image edge, and how often to redraw before giving up.
constexpr double kMinFill = 0.3;
constexpr double kMaxFill = 0.8;
constexpr double kImageMarginFraction = 0.03;
constexpr double kExtraViewAngleDeg = 15;
constexpr int kMaxAttempts = 1000;
constexpr int kOutlineSamplesPerEdge = 16;

double Dot(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

std::array<double, 3> Rotate(const geometry::Rigid3& pose, const std::array<double, 3>& v) {
  const auto& r = pose.rotation;
  return {r[0] * v[0] + r[1] * v[1] + r[2] * v[2], r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
          r[6] * v[0] + r[7] * v[1] + r[8] * v[2]};
}

// The white quiet zone the detectors need around the pattern, in metres.
double BoardMargin(const geometry::TargetSpec& target) {
  if (const auto* cb = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    return 0.5 * std::min(cb->col_spacing_m, cb->row_spacing_m);
  }
  if (const auto* ch = std::get_if<geometry::CharucoSpec>(&target.board)) {
    return 0.25 * ch->square_size_m;  // the outer squares' edges, inside the printed margin
  }
  const auto& grid = std::get<geometry::AprilGridSpec>(target.board);
  return grid.tag_size_m * grid.tag_spacing;
}

// The lens the views are drawn for: camera 0's in a rig.
const geometry::Camera& ViewsCamera(const SimScene& scene) {
  return scene.rig ? scene.rig->views_camera : scene.camera;
}

// Draws rig_from_board (cam_from_board for a camera on its own).
class ViewSampler {
 public:
  explicit ViewSampler(const SimScene& scene) : scene_(scene) {
    const geometry::Camera& camera = ViewsCamera(scene);
    const auto extent = scene.target.PatternExtent();
    centre_in_board_ = {(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2, 0};
    // Distance at which the board would span the whole image (its tighter axis).
    const double full_span_m = std::max((extent[2] - extent[0]) * camera.params[0] / camera.width,
                                        (extent[3] - extent[1]) * camera.params[1] / camera.height);
    const ViewRange& views = scene.views;
    max_distance_ = views.max_distance_m > 0 ? views.max_distance_m : full_span_m / kMinFill;
    min_distance_ = views.min_distance_m > 0 ? views.min_distance_m : full_span_m / kMaxFill;
    min_distance_ = std::min(min_distance_, max_distance_);
    cos_max_view_angle_ =
        std::cos(std::min(views.max_tilt_deg + kExtraViewAngleDeg, 85.0) * kDegree);

    const double m = BoardMargin(scene.target);
    const double x0 = extent[0] - m, y0 = extent[1] - m, x1 = extent[2] + m, y1 = extent[3] + m;
    for (int k = 0; k < kOutlineSamplesPerEdge; ++k) {
      const double s = double(k) / kOutlineSamplesPerEdge;
      outline_.push_back({x0 + s * (x1 - x0), y0, 0});
      outline_.push_back({x1, y0 + s * (y1 - y0), 0});
      outline_.push_back({x1 - s * (x1 - x0), y1, 0});
      outline_.push_back({x0, y1 - s * (y1 - y0), 0});
    }
    if (scene.target.IsAprilGrid()) base_.rotation = {1, 0, 0, 0, -1, 0, 0, 0, -1};
  }

  geometry::Rigid3 Draw(uint64_t view) const {
    Random rng(StreamSeed(scene_.seed, Stream::kViews, view));
    const geometry::Camera& camera = ViewsCamera(scene_);
    const ViewRange& views = scene_.views;
    for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
      const double roll = rng.Uniform(-views.max_roll_deg, views.max_roll_deg) * kDegree;
      const double tilt = rng.Uniform(0, views.max_tilt_deg) * kDegree;
      const double tilt_direction = rng.Uniform(0, 2 * std::numbers::pi);
      const double distance = rng.Uniform(min_distance_, max_distance_);
      const double u = rng.Uniform(-0.5, camera.width - 0.5);
      const double v = rng.Uniform(-0.5, camera.height - 0.5);

      const auto ray = camera.CamFromImg({u, v});
      if (!ray) continue;
      const geometry::Rigid3 rotation =
          geometry::Rigid3::FromAngleAxis(
              {tilt * std::cos(tilt_direction), tilt * std::sin(tilt_direction), 0}, {0, 0, 0}) *
          geometry::Rigid3::FromAngleAxis({0, 0, roll}, {0, 0, 0}) * base_;
      const double norm = std::sqrt((*ray)[0] * (*ray)[0] + (*ray)[1] * (*ray)[1] + 1);
      const std::array<double, 3> centre_in_cam{distance * (*ray)[0] / norm,
                                                distance * (*ray)[1] / norm, distance / norm};
      geometry::Rigid3 cam_from_board = rotation;
      const auto rotated_centre = Rotate(rotation, centre_in_board_);
      for (int i = 0; i < 3; ++i) {
        cam_from_board.translation[i] = centre_in_cam[i] - rotated_centre[i];
      }
      if (!Acceptable(cam_from_board, centre_in_cam)) continue;
      return cam_from_board;
    }
    // Nothing fitted (a board too large for the distance range): face-on and centred.
    geometry::Rigid3 fallback = base_;
    const auto rotated_centre = Rotate(base_, centre_in_board_);
    fallback.translation = {-rotated_centre[0], -rotated_centre[1],
                            max_distance_ - rotated_centre[2]};
    return fallback;
  }

 private:
  bool Acceptable(const geometry::Rigid3& cam_from_board,
                  const std::array<double, 3>& centre_in_cam) const {
    const auto normal_in_cam = Rotate(cam_from_board, FrontNormalInBoard(scene_.target));
    const double cos_view =
        -Dot(normal_in_cam, centre_in_cam) / std::sqrt(Dot(centre_in_cam, centre_in_cam));
    if (!(cos_view > cos_max_view_angle_)) return false;
    if (!scene_.views.full_board) return true;
    const geometry::Camera& camera = ViewsCamera(scene_);
    const double mx = kImageMarginFraction * camera.width;
    const double my = kImageMarginFraction * camera.height;
    for (const auto& point : outline_) {
      const auto pixel = ProjectChecked(camera, cam_from_board.Apply(point));
      if (!pixel) return false;
      if ((*pixel)[0] < mx - 0.5 || (*pixel)[0] > camera.width - 0.5 - mx) return false;
      if ((*pixel)[1] < my - 0.5 || (*pixel)[1] > camera.height - 0.5 - my) return false;
    }
    return true;
  }

  const SimScene& scene_;
  std::array<double, 3> centre_in_board_{};
  double min_distance_ = 0;
  double max_distance_ = 0;
  double cos_max_view_angle_ = 0;
  std::vector<std::array<double, 3>> outline_;
  geometry::Rigid3 base_;  // upright and facing the camera
};

}  // namespace

std::array<double, 3> FrontNormalInBoard(const geometry::TargetSpec& target) {
  if (target.IsCheckerboard() || target.IsCharuco()) return {0, 0, -1};
  return {0, 0, 1};
}

bool BoardFacesCamera(const geometry::TargetSpec& target, const geometry::Rigid3& cam_from_board) {
  // The camera centre in the board frame must lie on the printed side of z = 0.
  const auto camera_in_board = cam_from_board.Inverse().translation;
  return Dot(camera_in_board, FrontNormalInBoard(target)) > 0;
}

std::optional<std::array<double, 2>> ProjectChecked(const geometry::Camera& camera,
                                                    const std::array<double, 3>& point_in_cam) {
  const auto pixel = camera.ImgFromCam(point_in_cam);
  if (!pixel) return std::nullopt;
  const auto ray = camera.CamFromImg(*pixel);
  if (!ray) return std::nullopt;
  const double x = point_in_cam[0] / point_in_cam[2];
  const double y = point_in_cam[1] / point_in_cam[2];
  const double tolerance = 1e-6 * (1 + std::abs(x) + std::abs(y));
  if (std::abs((*ray)[0] - x) > tolerance || std::abs((*ray)[1] - y) > tolerance) {
    return std::nullopt;
  }
  return pixel;
}

}  // namespace internal

namespace internal {
namespace {

// Where the board is `s` of the way (0..1) from `from` to `to`: its centre on
// the straight line between, its attitude turning about one fixed axis.
geometry::Rigid3 Between(const geometry::Rigid3& from, const geometry::Rigid3& to, double s,
                         const std::array<double, 3>& centre_in_board) {
  const geometry::Rigid3 turn = from.Inverse() * to;  // rotation part only matters
  std::array<double, 3> angle_axis = geometry::Rigid3{turn.rotation, {0, 0, 0}}.AngleAxis();
  for (double& a : angle_axis) a *= s;
  geometry::Rigid3 pose = from * geometry::Rigid3::FromAngleAxis(angle_axis, {0, 0, 0});
  pose.translation = {0, 0, 0};
  const auto a = from.Apply(centre_in_board), b = to.Apply(centre_in_board);
  const auto rotated_centre = pose.Apply(centre_in_board);
  for (int i = 0; i < 3; ++i) pose.translation[i] = a[i] + s * (b[i] - a[i]) - rotated_centre[i];
  return pose;
}

// What this camera sees of a board at `rig_from_board`.
geometry::Rigid3 CamFromRigPose(const SimScene& scene, const geometry::Rigid3& rig_from_board) {
  return scene.rig ? scene.rig->cam_from_rig * rig_from_board : rig_from_board;
}

// Smooth motion (rig_from_board): view k is held from k * cycle for pause_s,
// then glides to view k + 1, easing in and out (a hand starts and stops
// gently).
geometry::Rigid3 SmoothPoseAt(const SimScene& scene, const ViewSampler& sampler, double t_s) {
  const double cycle = scene.pause_s + scene.move_s;
  const double k = std::floor(std::max(t_s, 0.0) / cycle);
  const double into_move = std::max(t_s, 0.0) - k * cycle - scene.pause_s;
  const geometry::Rigid3 from = sampler.Draw(uint64_t(k));
  if (into_move <= 0 || scene.move_s <= 0) return from;
  const double s = std::min(into_move / scene.move_s, 1.0);
  const auto extent = scene.target.PatternExtent();
  return Between(from, sampler.Draw(uint64_t(k) + 1), s * s * (3 - 2 * s),
                 {(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2, 0});
}

// The largest distance a pattern corner travels in the image between two
// poses, in pixels, from the pinhole part of the lens (enough to choose how
// finely to sample a motion).
double ImageTravelPx(const SimScene& scene, const geometry::Rigid3& a, const geometry::Rigid3& b) {
  const auto extent = scene.target.PatternExtent();
  const double fx = scene.camera.params[0], fy = scene.camera.params[1];
  double travel = 0;
  for (const double x : {extent[0], extent[2]}) {
    for (const double y : {extent[1], extent[3]}) {
      const auto p = a.Apply({x, y, 0}), q = b.Apply({x, y, 0});
      if (!(p[2] > 0 && q[2] > 0)) return std::numeric_limits<double>::infinity();
      travel = std::max(
          travel, std::hypot(fx * (p[0] / p[2] - q[0] / q[2]), fy * (p[1] / p[2] - q[1] / q[2])));
    }
  }
  return travel;
}

}  // namespace

std::vector<geometry::Rigid3> PosesDuringExposure(const SimScene& scene, uint64_t sequence,
                                                  double exposure_s) {
  if (!scene.scripted_cam_from_board.empty() || scene.motion != SimScene::Motion::kSmooth) {
    return {CamFromBoardForFrame(scene, sequence)};
  }
  const ViewSampler sampler(scene);
  const auto pose_at = [&](double t_s) {
    return CamFromRigPose(scene, SmoothPoseAt(scene, sampler, t_s));
  };
  const double t = double(sequence) / scene.fps;
  const double start = t - exposure_s / 2, end = t + exposure_s / 2;
  const double travel = ImageTravelPx(scene, pose_at(start), pose_at(end));
  const int samples =
      int(std::clamp(std::ceil(travel / kMotionSampleStepPx), 1.0, double(kMaxMotionSamples)));
  if (samples == 1) return {pose_at(t)};
  std::vector<geometry::Rigid3> poses;
  for (int i = 0; i < samples; ++i) {
    poses.push_back(pose_at(start + exposure_s * (i + 0.5) / samples));
  }
  return poses;
}

}  // namespace internal

namespace {

// The board pose of frame `sequence` in the rig frame (the camera's own
// frame for a camera on its own).
geometry::Rigid3 RigFromBoardForFrame(const SimScene& scene, uint64_t sequence) {
  const auto& scripted = scene.scripted_cam_from_board;
  if (!scripted.empty()) return scripted[sequence % scripted.size()];
  if (scene.motion == SimScene::Motion::kSmooth) {
    return internal::SmoothPoseAt(scene, internal::ViewSampler(scene),
                                  double(sequence) / scene.fps);
  }
  const uint64_t view = sequence / uint64_t(std::max(scene.hold_frames, 1));
  return internal::ViewSampler(scene).Draw(view);
}

}  // namespace

geometry::Rigid3 CamFromBoardForFrame(const SimScene& scene, uint64_t sequence) {
  return internal::CamFromRigPose(scene, RigFromBoardForFrame(scene, sequence));
}

FrameTruth TruthForFrame(const SimScene& scene, uint64_t sequence) {
  FrameTruth truth;
  truth.sequence = sequence;
  truth.cam_from_board = CamFromBoardForFrame(scene, sequence);
  if (!internal::BoardFacesCamera(scene.target, truth.cam_from_board)) return truth;
  const geometry::Camera& camera = scene.camera;
  for (int id = 0; id < scene.target.NumCorners(); ++id) {
    const auto pixel = internal::ProjectChecked(
        camera, truth.cam_from_board.Apply(scene.target.CornerInBoard(id)));
    if (!pixel) continue;
    if ((*pixel)[0] < -0.5 || (*pixel)[0] > camera.width - 0.5) continue;
    if ((*pixel)[1] < -0.5 || (*pixel)[1] > camera.height - 0.5) continue;
    truth.corners.push_back({id, *pixel});
  }
  return truth;
}

}  // namespace iris::sim
