// A pose as the solver's parameter block: angle-axis (radians), then
// translation (metres), as reprojection_cost.h takes it.
#pragma once

#include <array>

#include "iris/geometry/rigid3.h"
#include "reprojection_cost.h"

namespace iris::calib {

inline std::array<double, kPoseSize> PoseFromRigid(const geometry::Rigid3& rigid) {
  const std::array<double, 3> angle_axis = rigid.AngleAxis();
  return {angle_axis[0],        angle_axis[1],        angle_axis[2],
          rigid.translation[0], rigid.translation[1], rigid.translation[2]};
}

inline geometry::Rigid3 RigidFromPose(const std::array<double, kPoseSize>& pose) {
  return geometry::Rigid3::FromAngleAxis({pose[0], pose[1], pose[2]}, {pose[3], pose[4], pose[5]});
}

}  // namespace iris::calib
