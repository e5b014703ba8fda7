#include "synthetic_views.h"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace iris::calib::testing {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180;

geometry::Camera MakeCamera(geometry::ModelId model, double fx, double fy, double cx, double cy,
                            std::vector<double> distortion) {
  auto camera = geometry::Camera::Create(model, 1280, 960, fx, fy, cx, cy, distortion);
  if (!camera.ok()) throw std::runtime_error(std::string(camera.status().message()));
  return *camera;
}

// Row-major product of two 3x3 rotations.
std::array<double, 9> Multiply(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  std::array<double, 9> out{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k)
        out[size_t(i * 3 + j)] += a[size_t(i * 3 + k)] * b[size_t(k * 3 + j)];
  return out;
}

bool AllCornersInside(const geometry::Camera& camera, const geometry::TargetSpec& target,
                      const geometry::Rigid3& cam_from_board, double margin_px) {
  for (int id = 0; id < target.NumCorners(); ++id) {
    const std::array<double, 3> in_cam = cam_from_board.Apply(target.CornerInBoard(id));
    if (!(in_cam[2] > 0.05)) return false;
    // Stay where radtan5's distortion is still monotonic.
    const double x = in_cam[0] / in_cam[2], y = in_cam[1] / in_cam[2];
    if (camera.model == geometry::ModelId::kRadTan5 && x * x + y * y > 0.9) return false;
    const auto pixel = camera.ImgFromCam(in_cam);
    if (!pixel) return false;
    if ((*pixel)[0] < margin_px || (*pixel)[0] > camera.width - 1 - margin_px ||
        (*pixel)[1] < margin_px || (*pixel)[1] > camera.height - 1 - margin_px) {
      return false;
    }
  }
  return true;
}

}  // namespace

geometry::TargetSpec Checkerboard9x6() {
  return geometry::TargetSpec{geometry::CheckerboardSpec{
      .cols = 9, .rows = 6, .row_spacing_m = 0.03, .col_spacing_m = 0.03}};
}

geometry::Camera PinholeTruth() {
  return MakeCamera(geometry::ModelId::kPinhole, 900, 905, 652.3, 471.8, {});
}

geometry::Camera RadTan5Truth() {
  return MakeCamera(geometry::ModelId::kRadTan5, 900, 905, 652.3, 471.8,
                    {-0.28, 0.09, 0.0008, -0.0005, 0.0});
}

geometry::Camera RadTan8Truth() {
  return MakeCamera(geometry::ModelId::kRadTan8, 900, 905, 652.3, 471.8,
                    {-0.28, 0.09, 0.0008, -0.0005, 0.0, 0.05, 0.01, 0.0});
}

geometry::Camera KannalaBrandt4Truth() {
  return MakeCamera(geometry::ModelId::kKannalaBrandt4, 600, 601, 645.1, 483.7,
                    {0.02, -0.01, 0.003, -0.001});
}

std::vector<geometry::Rigid3> TiltedPoses(const geometry::Camera& camera,
                                          const geometry::TargetSpec& target, int count,
                                          uint32_t seed, const PoseRange& range) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  const std::array<double, 4> extent = target.PatternExtent();
  const std::array<double, 3> board_centre{(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2,
                                           0};
  const double distance_scale = camera.params[0] / 900;
  std::vector<geometry::Rigid3> poses;
  for (int attempt = 0; int(poses.size()) < count; ++attempt) {
    if (attempt > 10000 * count) throw std::runtime_error("TiltedPoses: no pose fits the image");
    const double tilt =
        (range.min_tilt_deg + (range.max_tilt_deg - range.min_tilt_deg) * unit(rng)) * kDegToRad;
    const double axis_angle = 2 * std::numbers::pi * unit(rng);
    const double roll = (2 * unit(rng) - 1) * range.max_roll_deg * kDegToRad;
    const geometry::Rigid3 tilt_rotation = geometry::Rigid3::FromAngleAxis(
        {tilt * std::cos(axis_angle), tilt * std::sin(axis_angle), 0}, {0, 0, 0});
    const geometry::Rigid3 roll_rotation = geometry::Rigid3::FromAngleAxis({0, 0, roll}, {0, 0, 0});
    geometry::Rigid3 pose;
    pose.rotation = Multiply(tilt_rotation.rotation, roll_rotation.rotation);
    // Board centre on the ray through a pixel in the middle of the image.
    const double u = camera.width * (0.15 + 0.7 * unit(rng));
    const double v = camera.height * (0.15 + 0.7 * unit(rng));
    const double z = distance_scale * (0.3 + 0.25 * unit(rng));
    const std::array<double, 3> centre_in_cam{z * (u - camera.params[2]) / camera.params[0],
                                              z * (v - camera.params[3]) / camera.params[1], z};
    pose.translation = {0, 0, 0};
    const std::array<double, 3> rotated_centre = pose.Apply(board_centre);
    for (int i = 0; i < 3; ++i) {
      pose.translation[size_t(i)] = centre_in_cam[size_t(i)] - rotated_centre[size_t(i)];
    }
    if (AllCornersInside(camera, target, pose, range.margin_px)) poses.push_back(pose);
  }
  return poses;
}

std::vector<ViewObservations> ObserveViews(const geometry::Camera& camera,
                                           const geometry::TargetSpec& target,
                                           std::span<const geometry::Rigid3> cam_from_board,
                                           double noise_px, std::mt19937* rng) {
  std::normal_distribution<double> noise(0, 1);
  std::vector<ViewObservations> views;
  for (size_t v = 0; v < cam_from_board.size(); ++v) {
    ViewObservations view;
    view.name = "view_" + std::to_string(v);
    for (int id = 0; id < target.NumCorners(); ++id) {
      const auto pixel = camera.ImgFromCam(cam_from_board[v].Apply(target.CornerInBoard(id)));
      if (!pixel) continue;
      Eigen::Vector2d observed((*pixel)[0], (*pixel)[1]);
      if (noise_px > 0) observed += noise_px * Eigen::Vector2d(noise(*rng), noise(*rng));
      view.corners.push_back({id, observed});
    }
    views.push_back(std::move(view));
  }
  return views;
}

std::vector<ViewObservations> ObserveWholeBoards(const geometry::Camera& camera,
                                                 const geometry::TargetSpec& target,
                                                 std::span<const geometry::Rigid3> cam_from_board,
                                                 double noise_px, std::mt19937* rng) {
  std::vector<ViewObservations> views = ObserveViews(camera, target, cam_from_board, noise_px, rng);
  for (size_t v = 0; v < views.size(); ++v) {
    if (!AllCornersInside(camera, target, cam_from_board[v], /*margin_px=*/5)) {
      views[v].corners.clear();
    }
  }
  return views;
}

}  // namespace iris::calib::testing
