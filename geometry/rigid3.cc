#include "iris/geometry/rigid3.h"

#include <algorithm>
#include <cmath>

namespace iris::geometry {

Rigid3 Rigid3::FromAngleAxis(const std::array<double, 3>& angle_axis,
                             const std::array<double, 3>& t) {
  Rigid3 result;
  result.translation = t;
  const double theta = std::sqrt(angle_axis[0] * angle_axis[0] + angle_axis[1] * angle_axis[1] +
                                 angle_axis[2] * angle_axis[2]);
  if (theta < 1e-15) return result;
  const double x = angle_axis[0] / theta, y = angle_axis[1] / theta, z = angle_axis[2] / theta;
  const double c = std::cos(theta), s = std::sin(theta), k = 1 - c;
  result.rotation = {c + x * x * k,     x * y * k - z * s, x * z * k + y * s,
                     y * x * k + z * s, c + y * y * k,     y * z * k - x * s,
                     z * x * k - y * s, z * y * k + x * s, c + z * z * k};
  return result;
}

std::array<double, 3> Rigid3::AngleAxis() const {
  const auto& r = rotation;
  const double cos_theta = std::clamp((r[0] + r[4] + r[8] - 1) / 2, -1.0, 1.0);
  const double theta = std::acos(cos_theta);
  std::array<double, 3> axis{r[7] - r[5], r[2] - r[6], r[3] - r[1]};
  const double sin_theta = std::sin(theta);
  if (theta < 1e-12) return {axis[0] / 2, axis[1] / 2, axis[2] / 2};
  if (sin_theta > 1e-6) {
    const double scale = theta / (2 * sin_theta);
    return {axis[0] * scale, axis[1] * scale, axis[2] * scale};
  }
  // theta near pi: the axis from the diagonal.
  std::array<double, 3> v{std::sqrt(std::max(0.0, (r[0] + 1) / 2)),
                          std::sqrt(std::max(0.0, (r[4] + 1) / 2)),
                          std::sqrt(std::max(0.0, (r[8] + 1) / 2))};
  if (r[1] < 0) v[1] = -v[1];
  if (r[2] < 0) v[2] = -v[2];
  return {v[0] * theta, v[1] * theta, v[2] * theta};
}

Rigid3 Rigid3::Inverse() const {
  Rigid3 inv;
  const auto& r = rotation;
  inv.rotation = {r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]};
  const auto& t = translation;
  const auto& q = inv.rotation;
  inv.translation = {-(q[0] * t[0] + q[1] * t[1] + q[2] * t[2]),
                     -(q[3] * t[0] + q[4] * t[1] + q[5] * t[2]),
                     -(q[6] * t[0] + q[7] * t[1] + q[8] * t[2])};
  return inv;
}

Rigid3 Rigid3::operator*(const Rigid3& other) const {
  Rigid3 out;
  const auto& a = rotation;
  const auto& b = other.rotation;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out.rotation[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
  out.translation = Apply(other.translation);
  return out;
}

}  // namespace iris::geometry
