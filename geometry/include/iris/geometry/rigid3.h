// Rigid transforms, named for the way they map: `cam_from_board` takes a
// point in the board frame to the camera frame.
#pragma once

#include <array>

namespace iris::geometry {

struct Rigid3 {
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major
  std::array<double, 3> translation{0, 0, 0};

  // Rotation by `angle_axis` (radians times unit axis, as Ceres), then `t`.
  static Rigid3 FromAngleAxis(const std::array<double, 3>& angle_axis,
                              const std::array<double, 3>& t);
  std::array<double, 3> AngleAxis() const;

  std::array<double, 3> Apply(const std::array<double, 3>& point) const {
    const auto& r = rotation;
    return {r[0] * point[0] + r[1] * point[1] + r[2] * point[2] + translation[0],
            r[3] * point[0] + r[4] * point[1] + r[5] * point[2] + translation[1],
            r[6] * point[0] + r[7] * point[1] + r[8] * point[2] + translation[2]};
  }
  Rigid3 Inverse() const;
  Rigid3 operator*(const Rigid3& other) const;  // this after other
};

}  // namespace iris::geometry
