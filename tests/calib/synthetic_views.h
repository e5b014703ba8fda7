// Synthetic calibration data with known truth for the calib tests: board
// poses a person would hold up, and the corners a perfect detector would
// report for them, plus Gaussian pixel noise.
#pragma once

#include <cstdint>
#include <random>
#include <span>
#include <vector>

#include "iris/calib/calibrate.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/rigid3.h"
#include "iris/geometry/target.h"

namespace iris::calib::testing {

// Kalibr checkerboard: 9 x 6 inner corners, 0.03 m squares.
geometry::TargetSpec Checkerboard9x6();

// 1280 x 960 test lenses.
geometry::Camera PinholeTruth();
geometry::Camera RadTan5Truth();  // k1..k3 = -0.28, 0.09, 0.0008, -0.0005, 0
geometry::Camera KannalaBrandt4Truth();
// k1 k2 p1 p2 k3 k4 k5 k6 = -0.28, 0.09, 0.0008, -0.0005, 0, 0.05, 0.01, 0:
// numerator and denominator of degree 2 in r^2, so the cubics that radtan8
// fits can share any factor (1 + a r^2) with no change to the projection.
geometry::Camera RadTan8Truth();

struct PoseRange {
  double min_tilt_deg = 20;  // board normal vs optical axis
  double max_tilt_deg = 40;
  double max_roll_deg = 20;  // about the optical axis
  double margin_px = 10;     // every corner at least this far inside the image
};

// `count` cam_from_board poses, deterministic for a `seed`: the board tilted
// about a random axis in its plane, rolled, at a distance that scales with
// fx, its centre anywhere in the middle 70% of the image, every corner
// projecting inside the image through `camera`.
std::vector<geometry::Rigid3> TiltedPoses(const geometry::Camera& camera,
                                          const geometry::TargetSpec& target, int count,
                                          uint32_t seed, const PoseRange& range = {});

// Every corner of every pose through `camera`, with N(0, noise_px^2) added to
// each pixel coordinate. Views are named "view_<i>".
std::vector<ViewObservations> ObserveViews(const geometry::Camera& camera,
                                           const geometry::TargetSpec& target,
                                           std::span<const geometry::Rigid3> cam_from_board,
                                           double noise_px, std::mt19937* rng);

// As ObserveViews, but as a checkerboard detector sees them: a view whose
// board is not wholly inside the image (5 px margin) has no corners.
std::vector<ViewObservations> ObserveWholeBoards(const geometry::Camera& camera,
                                                 const geometry::TargetSpec& target,
                                                 std::span<const geometry::Rigid3> cam_from_board,
                                                 double noise_px, std::mt19937* rng);

}  // namespace iris::calib::testing
