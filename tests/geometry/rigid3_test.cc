#include "iris/geometry/rigid3.h"

#include <gtest/gtest.h>

#include <numbers>

namespace iris::geometry {
namespace {

void ExpectNear(const std::array<double, 3>& a, const std::array<double, 3>& b, double tol) {
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], b[i], tol) << "component " << i;
}

TEST(Rigid3, QuarterTurnAboutZMapsXToY) {
  const Rigid3 cam_from_board = Rigid3::FromAngleAxis({0, 0, std::numbers::pi / 2}, {1, 2, 3});
  ExpectNear(cam_from_board.Apply({1, 0, 0}), {1, 3, 3}, 1e-12);
}

TEST(Rigid3, InverseUndoesTheTransform) {
  const Rigid3 a = Rigid3::FromAngleAxis({0.3, -0.2, 0.9}, {0.1, -0.4, 2.0});
  const std::array<double, 3> p{0.5, -1.5, 0.25};
  ExpectNear(a.Inverse().Apply(a.Apply(p)), p, 1e-12);
  ExpectNear((a.Inverse() * a).Apply(p), p, 1e-12);
}

TEST(Rigid3, AngleAxisRoundTripsIncludingNearPi) {
  for (const std::array<double, 3>& aa :
       {std::array<double, 3>{0.3, -0.2, 0.9}, std::array<double, 3>{1e-9, 0, 0},
        std::array<double, 3>{0, std::numbers::pi - 1e-4, 0},
        std::array<double, 3>{std::numbers::pi / 2, 0, std::numbers::pi / 2}}) {
    const Rigid3 r = Rigid3::FromAngleAxis(aa, {0, 0, 0});
    ExpectNear(r.AngleAxis(), aa, 1e-6);
  }
}

}  // namespace
}  // namespace iris::geometry
