// Board poses and projection helpers shared by the renderer and the truth.
#pragma once

#include <array>
#include <optional>

#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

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

}  // namespace iris::sim::internal
