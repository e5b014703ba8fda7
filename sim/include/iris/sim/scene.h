// What the synthetic camera sees: a lens, a target, lighting and noise, and
// how the target moves. Built from a `sim:` URI or a YAML scene file.
//
//   sim:checkerboard?width=1280&height=960&fx=900&fy=900&cx=639.5&cy=479.5
//       &model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=1
//   sim:aprilgrid?target=board/target.yaml&blur=0.7&noise=2
//   sim:scenes/lab.yaml             (any path that is not a built-in name)
//
// Every key has a default; unknown keys are an error (typos must not pass).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

namespace iris::sim {

struct ViewRange {
  double min_distance_m = 0;  // 0: chosen from the focal length so the board fills the view
  double max_distance_m = 0;
  double max_tilt_deg = 40;  // board normal vs optical axis
  double max_roll_deg = 20;  // rotation about the optical axis
  bool full_board = true;    // every corner inside the image (with a margin)
};

struct SimScene {
  std::string name = "sim";
  geometry::Camera camera;  // the true lens
  geometry::TargetSpec target;
  drivers::PixelFormat format = drivers::PixelFormat::kMono8;

  double fps = 30;
  // Image formation, in grey levels of the 8-bit output where it applies.
  double blur_sigma_px = 0.5;  // Gaussian optical blur
  double read_noise = 1.0;     // standard deviation, grey levels
  bool shot_noise = true;      // photon noise, ~ sqrt(signal)
  double full_well = 4000;     // electrons at white, for the shot noise
  double vignetting = 0.15;    // fraction of light lost at the image corners
  double exposure_us = 10000;  // initial control values
  double gain_db = 0;
  double white = 230;        // grey level of white paper at exposure 10 ms, gain 0
  double black = 25;         // grey level of black ink likewise
  double background = 0.45;  // albedo around the target, 0..1
  int supersample = 4;       // samples per pixel edge, on edges

  uint64_t seed = 1;
  int hold_frames = 1;  // frames each random view is held still
  ViewRange views;
  // Scripted trajectory; when non-empty it replaces the random views and
  // frame n shows poses[n % size].
  std::vector<geometry::Rigid3> scripted_cam_from_board;
};

absl::StatusOr<SimScene> SceneFromUri(const drivers::CameraUri& uri);
// The YAML form: the same keys as the URI query, plus `poses:` (a list of
// {angle_axis: [..], translation: [..]}, cam_from_board) and `target:` inline
// or as a path.
absl::StatusOr<SimScene> LoadSceneYaml(const std::string& path);

}  // namespace iris::sim
