// Board poses and projection helpers shared by the renderer and the truth.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"
#include "iris/sim/scene.h"

namespace iris::sim::internal {

// The printed side's normal in the board frame: -z for a checkerboard or a
// charuco board (z points into it), +z for an aprilgrid (x right, y up).
std::array<double, 3> FrontNormalInBoard(const geometry::TargetSpec& target);

// True when the printed side faces the camera centre.
bool BoardFacesCamera(const geometry::TargetSpec& target, const geometry::Rigid3& cam_from_board);

// ImgFromCam, but only where the lens is one-to-one: a point the distortion
// folds back into view from outside the field (unprojecting the pixel gives
// another ray) is nullopt, as is a point behind the camera.
std::optional<std::array<double, 2>> ProjectChecked(const geometry::Camera& camera,
                                                    const std::array<double, 3>& point_in_cam);

// Motion blur: the board poses to average over frame `sequence`'s exposure
// of `exposure_s` seconds, centred on the frame's time. One pose (the
// frame's own) when the board is still, jumps between frames or follows a
// script; while it glides, enough that no pattern corner moves more than
// kMotionSampleStepPx between samples, at most kMaxMotionSamples (each costs
// a render: capped so that a live camera keeps a few frames a second while
// the board moves; the optical blur hides the steps of a longer smear).
inline constexpr double kMotionSampleStepPx = 1;
inline constexpr int kMaxMotionSamples = 6;
std::vector<geometry::Rigid3> PosesDuringExposure(const SimScene& scene, uint64_t sequence,
                                                  double exposure_s);

}  // namespace iris::sim::internal
