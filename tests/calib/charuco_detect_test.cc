// ChArUco boards against the simulator's exact corners and against OpenCV
// 4.6's own ChArUco pipeline (detectMarkers + interpolateCornersCharuco, as
// its tutorial runs them) on the same images, and on OpenCV's tutorial
// photos.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>
#include <vector>

#include "detect_test_support.h"
#include "iris/calib/detect.h"

namespace iris::calib {
namespace {

using testing::Grey;
using testing::RendererOrDie;
using testing::RmsAccumulator;
using testing::SceneOrDie;
using testing::ToMat;
using testing::TruthById;

// OpenCV 4.6 returns ChArUco corners shifted by (+0.5, +0.5) px
// (opencv/opencv#25539; tests/sim/renderer_test.cc measures it on the
// simulator): where a comparison needs OpenCV's estimate of the junction
// itself, the shift is taken off.
constexpr double kOpenCvShiftPx = 0.5;
// A corner with the right id is within a fraction of a pixel of its truth;
// one with a wrong id would be a whole square (tens of pixels) away.
constexpr double kSameCornerPx = 1.0;

const geometry::CharucoSpec& Board(const geometry::TargetSpec& target) {
  return std::get<geometry::CharucoSpec>(target.board);
}

using Corners = std::map<int, cv::Point2d>;

// OpenCV 4.6's ChArUco pipeline as its tutorial runs it, corners as OpenCV
// returns them (with its shift).
Corners OpenCvCharuco(const cv::Mat& grey, const geometry::CharucoSpec& spec) {
  const geometry::ArucoDictionary* info = geometry::FindArucoDictionary(spec.dictionary);
  const auto dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::PREDEFINED_DICTIONARY_NAME(info->opencv_id));
  const auto board =
      cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y, float(spec.square_size_m),
                                      float(spec.marker_size_m), dictionary);
  std::vector<std::vector<cv::Point2f>> markers;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(grey, dictionary, markers, marker_ids);
  Corners out;
  if (marker_ids.empty()) return out;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(markers, marker_ids, grey, board, corners, ids);
  for (size_t k = 0; k < ids.size(); ++k) out[ids[k]] = cv::Point2d(corners[k]);
  return out;
}

Corners IrisCorners(const TargetDetection& detection) {
  Corners out;
  for (const CornerObservation& c : detection.corners) {
    out[c.corner_id] = cv::Point2d(c.pixel.x(), c.pixel.y());
  }
  return out;
}

struct Comparison {
  RmsAccumulator iris;
  RmsAccumulator opencv;            // as OpenCV 4.6 returns them
  RmsAccumulator opencv_unshifted;  // with its 0.5 px shift taken off
  int views = 0;
  int iris_corners = 0;
  int opencv_corners = 0;
};

// Iris and OpenCV on one image against its truth: every Iris corner at its
// id's truth, every corner OpenCV reports also reported by Iris.
void CompareOnImage(const geometry::TargetSpec& target, const cv::Mat& image,
                    const std::map<int, std::array<double, 2>>& truth, const std::string& what,
                    Comparison* stats) {
  absl::StatusOr<TargetDetection> detection = DetectTarget(target, Grey(image));
  ASSERT_TRUE(detection.ok()) << what << ": " << detection.status();
  const Corners iris = IrisCorners(*detection);
  const Corners opencv = OpenCvCharuco(image, Board(target));
  ++stats->views;
  stats->iris_corners += int(iris.size());
  stats->opencv_corners += int(opencv.size());
  for (const auto& [id, pixel] : iris) {
    const auto it = truth.find(id);
    ASSERT_NE(it, truth.end()) << what << ": corner " << id << " is not in view";
    const double dx = pixel.x - it->second[0], dy = pixel.y - it->second[1];
    EXPECT_LT(std::hypot(dx, dy), kSameCornerPx) << what << ": corner " << id;
    stats->iris.Add(dx, dy);
  }
  for (const auto& [id, pixel] : opencv) {
    EXPECT_EQ(iris.count(id), 1u) << what << ": OpenCV finds corner " << id << ", Iris does not"
                                  << "; notes: "
                                  << fmt::format("{}", fmt::join(detection->notes, "; "));
    const auto it = truth.find(id);
    ASSERT_NE(it, truth.end()) << what << ": OpenCV's corner " << id << " is not in view";
    const double dx = pixel.x - it->second[0], dy = pixel.y - it->second[1];
    stats->opencv.Add(dx, dy);
    stats->opencv_unshifted.Add(dx - kOpenCvShiftPx, dy - kOpenCvShiftPx);
  }
}

void Report(const std::string& name, const Comparison& s) {
  std::cout << fmt::format(
      "{}: {} views, Iris {} corners RMS {:.4f} px (max {:.3f}); OpenCV 4.6 {} corners RMS "
      "{:.4f} px as returned, {:.4f} px without its 0.5 px shift; ratio {:.3f} / {:.3f}\n",
      name, s.views, s.iris_corners, s.iris.Rms(), s.iris.max, s.opencv_corners, s.opencv.Rms(),
      s.opencv_unshifted.Rms(), s.iris.Rms() / s.opencv.Rms(),
      s.iris.Rms() / s.opencv_unshifted.Rms());
  ::testing::Test::RecordProperty(name + "_iris_rms_px", fmt::format("{:.4f}", s.iris.Rms()));
  ::testing::Test::RecordProperty(name + "_opencv_rms_px", fmt::format("{:.4f}", s.opencv.Rms()));
  ::testing::Test::RecordProperty(name + "_opencv_unshifted_rms_px",
                                  fmt::format("{:.4f}", s.opencv_unshifted.Rms()));
}

// Renders `frames` views of `uri` and compares Iris and OpenCV on each;
// `occlude` may paint over the image first (and says where, in pixels).
void CompareOnScene(const std::string& uri, int frames, Comparison* stats, bool occlude = false) {
  const sim::SimScene scene = SceneOrDie(uri);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  for (uint64_t sequence = 0; sequence < uint64_t(frames); ++sequence) {
    cv::Mat image = ToMat(renderer->Render(sequence, {}));
    const sim::FrameTruth truth = sim::TruthForFrame(scene, sequence);
    auto truth_by_id = TruthById(truth);
    if (occlude && !truth.corners.empty()) {
      // A hand-sized grey blob over a corner near the board's middle: the
      // corners under it must not be reported.
      const auto& centre = truth.corners[truth.corners.size() / 2].pixel;
      const auto& next = truth.corners[truth.corners.size() / 2 + 1].pixel;
      const double radius = 1.3 * std::hypot(next[0] - centre[0], next[1] - centre[1]);
      cv::circle(image, cv::Point(int(centre[0]), int(centre[1])), int(radius), cv::Scalar(110),
                 cv::FILLED, cv::LINE_AA);
      for (auto it = truth_by_id.begin(); it != truth_by_id.end();) {
        const double d = std::hypot(it->second[0] - centre[0], it->second[1] - centre[1]);
        it = d < radius + 2 ? truth_by_id.erase(it) : std::next(it);
      }
    }
    CompareOnImage(scene.target, image, truth_by_id, fmt::format("{} frame {}", uri, sequence),
                   stats);
    if (::testing::Test::HasFatalFailure()) return;
  }
}

TEST(DetectCharuco, CornersAtTruthWithHalfOpenCvsErrorOnRenderedBoards) {
  struct Case {
    std::string name, uri;
    int frames;
    bool occlude;
  };
  const std::vector<Case> cases = {
      {"sharp", "sim:charuco?blur=0.7&noise=2&seed=5", 6, false},
      {"blurred", "sim:charuco?blur=1.2&noise=3&seed=6&max_tilt=55", 6, false},
      {"distorted", "sim:charuco?dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise=2&seed=7", 6,
       false},
      {"partial", "sim:charuco?full_board=0&blur=0.8&noise=2&seed=8", 6, false},
      {"occluded", "sim:charuco?blur=0.7&noise=2&seed=9", 4, true},
  };
  Comparison all;
  for (const Case& c : cases) {
    Comparison stats;
    CompareOnScene(c.uri, c.frames, &stats, c.occlude);
    if (HasFatalFailure()) return;
    Report(c.name, stats);
    all.iris.sum_sq += stats.iris.sum_sq;
    all.iris.count += stats.iris.count;
    all.iris.max = std::max(all.iris.max, stats.iris.max);
    all.opencv.sum_sq += stats.opencv.sum_sq;
    all.opencv.count += stats.opencv.count;
    all.opencv_unshifted.sum_sq += stats.opencv_unshifted.sum_sq;
    all.opencv_unshifted.count += stats.opencv_unshifted.count;
    all.views += stats.views;
    all.iris_corners += stats.iris_corners;
    all.opencv_corners += stats.opencv_corners;
    EXPECT_LE(stats.iris.Rms(), 0.5 * stats.opencv.Rms()) << c.name;
  }
  Report("all", all);
  EXPECT_LE(all.iris.Rms(), 0.5 * all.opencv.Rms());
}

}  // namespace
}  // namespace iris::calib
