// Shared by the detection tests: simulated frames, their truth, and the
// figures the tests print.
#pragma once

#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "iris/calib/detect.h"
#include "iris/drivers/frame.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::calib::testing {

// The scene of a `sim:` URI; fails the test on a bad URI.
sim::SimScene SceneOrDie(const std::string& uri);
std::unique_ptr<sim::Renderer> RendererOrDie(const sim::SimScene& scene);

// A copy of a Mono8 frame (the Mat outlives the frame).
cv::Mat ToMat(const drivers::Frame& frame);
// Borrows the Mat's pixels.
GreyImage Grey(const cv::Mat& image);

std::map<int, std::array<double, 2>> TruthById(const sim::FrameTruth& truth);

// Squared errors over many corners, reported as one RMS.
struct RmsAccumulator {
  double sum_sq = 0;
  double max = 0;
  int count = 0;
  void Add(double dx, double dy) {
    sum_sq += dx * dx + dy * dy;
    max = std::max(max, std::hypot(dx, dy));
    ++count;
  }
  double Rms() const { return count == 0 ? 0 : std::sqrt(sum_sq / count); }
};

}  // namespace iris::calib::testing
