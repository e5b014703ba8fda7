// What the detection and calibration benchmarks share: scenes and frames
// from the simulator, the detectors' common signature, the truth to score
// them against, and how figures are printed. A bad scene or a failed render
// ends the process with a message: a benchmark has no one to return to.
#pragma once

#include <array>
#include <chrono>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <set>
#include <string>
#include <vector>

#include "iris/calib/detect.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::bench {

// The middle value (the upper one of an even count); NaN when there is none.
double Median(std::vector<double> values);

// Milliseconds since `start`, by the steady clock.
double MillisecondsSince(std::chrono::steady_clock::time_point start);

// The scene of a `sim:` URI.
sim::SimScene SceneOrExit(const std::string& uri);

// The grey images every detector gets and their truth, made before anything
// is timed: frames 0..count-1 rendered, delivered in the scene's format (as
// the sim camera does), and converted back through drivers::ToMono8 (a
// mono8 scene's pixels as rendered).
struct Frames {
  std::vector<cv::Mat> images;
  std::vector<sim::FrameTruth> truth;
};
Frames RenderOrExit(const sim::SimScene& scene, int count);

// Borrows the Mat's pixels.
calib::GreyImage Grey(const cv::Mat& image);

// A corner as a detector reports it; id -1 when the detector gives none.
struct Found {
  int id = -1;
  double x = 0;
  double y = 0;
};

// Returns false when the detector finds no target in the view.
using DetectFn = std::function<bool(const cv::Mat&, std::vector<Found>*)>;

struct Detector {
  std::string name;
  DetectFn detect;
  bool matched_by_id = false;  // corners carry target ids (else: nearest truth)
};

// calib::DetectTarget as a DetectFn body: the corners under their target ids.
bool DetectWithIris(const geometry::TargetSpec& target, const calib::DetectOptions& options,
                    const cv::Mat& image, std::vector<Found>* found);
// Corners without ids (OpenCV's checkerboard detectors).
void AppendPoints(const std::vector<cv::Point2f>& points, std::vector<Found>* found);
// calib::DetectAprilTags as Iris hands the library a board of `border_bits`
// (quad_decimate 2, 1 thread), nothing else; tag t's corners as ids 4t + k.
// With `max_tags` >= 0, tags with ids from `max_tags` on are left out.
// Returns how many tags were kept, or -1 when the call failed.
int DetectWithWidenedLibrary(int border_bits, int max_tags, const cv::Mat& image,
                             std::vector<Found>* found);

// The true corner nearest (x, y); nullptr when the frame has none.
const sim::CornerTruth* NearestTruth(const sim::FrameTruth& truth, double x, double y);

// The frame's true corners by id.
std::map<int, std::array<double, 2>> TruthById(const sim::FrameTruth& truth);

// Of the first `num_tags` tags of an aprilgrid, those wholly in view (all
// four corners in `truth`) into `in_view`, and those of them in
// `found_tags` into `found`.
void CountTagsFound(const std::map<int, std::array<double, 2>>& truth,
                    const std::set<int>& found_tags, int num_tags, int* in_view, int* found);

// The arguments of a benchmark in sections: [--quick] [--section N]. A bad
// one prints the usage and ends the process with 2.
struct BenchArgs {
  bool quick = false;
  int section = 0;  // 0: all
  bool Runs(int n) const { return section == 0 || section == n; }
};
BenchArgs ParseBenchArgs(int argc, char** argv, int sections);

// `value` by `format`, or "-" when it is not finite.
std::string Num(double value, const char* format = "{:.4f}");

}  // namespace iris::bench
