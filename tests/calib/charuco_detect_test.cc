// ChArUco boards against the simulator's exact corners and against OpenCV
// 4.6's own ChArUco pipeline (detectMarkers + interpolateCornersCharuco, as
// its tutorial runs them) on the same images, and on OpenCV's tutorial
// photos.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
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

namespace iris::calib::testing {
namespace {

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
// returns them (with its shift); the marker ids it found into `marker_ids`.
Corners OpenCvCharuco(const cv::Mat& grey, const geometry::CharucoSpec& spec,
                      std::set<int>* found_markers = nullptr) {
  const geometry::ArucoDictionary* info = geometry::FindArucoDictionary(spec.dictionary);
  const auto dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::PREDEFINED_DICTIONARY_NAME(info->opencv_id));
  const auto board =
      cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y, float(spec.square_size_m),
                                      float(spec.marker_size_m), dictionary);
  std::vector<std::vector<cv::Point2f>> markers;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(grey, dictionary, markers, marker_ids);
  if (found_markers != nullptr) found_markers->insert(marker_ids.begin(), marker_ids.end());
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
      {"sharp", "sim:charuco?motion=jump&blur=0.7&noise=2&seed=5", 6, false},
      {"blurred", "sim:charuco?motion=jump&blur=1.2&noise=3&seed=6&max_tilt=55", 6, false},
      {"distorted",
       "sim:charuco?motion=jump&dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise=2&seed=7", 6,
       false},
      {"partial", "sim:charuco?motion=jump&full_board=0&blur=0.8&noise=2&seed=8", 6, false},
      {"occluded", "sim:charuco?motion=jump&blur=0.7&noise=2&seed=9", 4, true},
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

// A legacy board (OpenCV before 4.6) with an even row count puts its markers
// on the other squares; read with the right flag every corner is at its
// truth, read as OpenCV 4.6's layout the view is rejected with a message
// naming the flag.
TEST(DetectCharuco, ReadsLegacyEvenRowBoardsAndNamesTheFlagWhenItIsWrong) {
  const std::string path = ::testing::TempDir() + "/legacy_charuco.yaml";
  {
    std::ofstream out(path);
    out << "target_type: charuco\nsquaresX: 5\nsquaresY: 6\nsquareSizeMeters: 0.04\n"
           "markerSizeMeters: 0.03\ndictionary: DICT_5X5_100\nlegacyPattern: true\n";
  }
  const sim::SimScene scene =
      SceneOrDie("sim:charuco?motion=jump&blur=0.7&noise=2&seed=12&target=" + path);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  geometry::TargetSpec as_opencv_46 = scene.target;
  std::get<geometry::CharucoSpec>(as_opencv_46.board).legacy_pattern = false;
  RmsAccumulator rms;
  for (uint64_t sequence = 0; sequence < 3; ++sequence) {
    const cv::Mat image = ToMat(renderer->Render(sequence, {}));
    const auto truth = TruthById(sim::TruthForFrame(scene, sequence));
    absl::StatusOr<TargetDetection> legacy = DetectTarget(scene.target, Grey(image));
    ASSERT_TRUE(legacy.ok()) << legacy.status();
    EXPECT_EQ(legacy->corners.size(), truth.size()) << "frame " << sequence;
    for (const CornerObservation& c : legacy->corners) {
      const auto& pixel = truth.at(c.corner_id);
      EXPECT_LT(std::hypot(c.pixel.x() - pixel[0], c.pixel.y() - pixel[1]), kSameCornerPx);
      rms.Add(c.pixel.x() - pixel[0], c.pixel.y() - pixel[1]);
    }
    absl::StatusOr<TargetDetection> wrong = DetectTarget(as_opencv_46, Grey(image));
    ASSERT_FALSE(wrong.ok()) << "frame " << sequence << ": " << wrong->corners.size()
                             << " corners from the wrong layout";
    EXPECT_NE(wrong.status().message().find("set legacyPattern: true"), std::string::npos)
        << wrong.status();
  }
  std::cout << fmt::format("legacy 5x6 board: {} corners, RMS {:.4f} px\n", rms.count, rms.Rms());
  EXPECT_LT(rms.Rms(), 0.05);
}

// Geometry's table of OpenCV's dictionaries (it has no OpenCV) is OpenCV's.
TEST(DetectCharuco, DictionaryTableMatchesOpenCvs) {
  for (const geometry::ArucoDictionary& d : geometry::ArucoDictionaries()) {
    const auto dictionary =
        cv::aruco::getPredefinedDictionary(cv::aruco::PREDEFINED_DICTIONARY_NAME(d.opencv_id));
    EXPECT_EQ(dictionary->markerSize, d.marker_bits) << d.name;
    EXPECT_EQ(dictionary->bytesList.rows, d.num_markers) << d.name;
  }
}

// A second copy of the board in view: the marker ids repeat, and the view is
// rejected rather than mixing corners of two boards.
TEST(DetectCharuco, RejectsTwoBoardsInView) {
  const sim::SimScene scene =
      SceneOrDie("sim:charuco?motion=jump&width=640&height=480&fx=450&fy=450&seed=3");
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const cv::Mat one = ToMat(renderer->Render(0, {}));
  cv::Mat two;
  cv::hconcat(one, one, two);
  absl::StatusOr<TargetDetection> detection = DetectTarget(scene.target, Grey(two));
  ASSERT_FALSE(detection.ok());
  EXPECT_EQ(detection.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(detection.status().message().find("seen more than once"), std::string::npos)
      << detection.status();
}

TEST(DetectCharuco, RejectsABlurredBoardSayingHowBlurred) {
  const sim::SimScene scene = SceneOrDie("sim:charuco?motion=jump&blur=1.2&noise=2&seed=5");
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const cv::Mat image = ToMat(renderer->Render(0, {}));
  DetectOptions options;
  options.max_edge_blur_px = 1.0;
  absl::StatusOr<TargetDetection> detection = DetectTarget(scene.target, Grey(image), options);
  ASSERT_FALSE(detection.ok());
  EXPECT_NE(detection.status().message().find("too blurred"), std::string::npos)
      << detection.status();
  options.max_edge_blur_px = 2.5;
  detection = DetectTarget(scene.target, Grey(image), options);
  ASSERT_TRUE(detection.ok()) << detection.status();
  EXPECT_GT(detection->edge_blur_px, 1.0);
  EXPECT_LT(detection->edge_blur_px, 1.6);
}

// OpenCV's ChArUco tutorial photos (tests/data/opencv-charuco/PROVENANCE.md):
// 5x7 squares of 0.04 m, 0.02 m DICT_6X6_250 markers, 640x480.
geometry::TargetSpec TutorialBoard() {
  return geometry::TargetSpec{geometry::CharucoSpec{.squares_x = 5,
                                                    .squares_y = 7,
                                                    .square_size_m = 0.04,
                                                    .marker_size_m = 0.02,
                                                    .dictionary = "DICT_6X6_250"}};
}

cv::Mat TutorialPhoto(const std::string& name) {
  const std::string path = fmt::format("{}/tests/data/opencv-charuco/{}", IRIS_SOURCE_DIR, name);
  cv::Mat grey = cv::imread(path, cv::IMREAD_GRAYSCALE);
  EXPECT_FALSE(grey.empty()) << "cannot read " << path;
  return grey;
}

// The markers in the two white squares that touch inner corner `id`.
std::vector<int> MarkersBeside(const geometry::CharucoSpec& board, int id) {
  const int c = id % (board.squares_x - 1), r = id / (board.squares_x - 1);
  std::vector<int> beside;
  for (const auto& [sc, sr] :
       {std::pair{c, r}, std::pair{c + 1, r}, std::pair{c, r + 1}, std::pair{c + 1, r + 1}}) {
    if (const int marker = board.MarkerIdAt(sc, sr); marker >= 0) beside.push_back(marker);
  }
  return beside;
}

// Iris and OpenCV read the same corners on the tutorial's photos; where both
// report a corner they put it at the same junction once OpenCV's 0.5 px
// shift is taken off. They are different estimators: OpenCV's cornerSubPix
// stops once a step is under DetectorParameters::cornerRefinementMinAccuracy
// (0.1 px by default), over a square window; Iris's symmetry fit converges
// over a disc clear of the markers. On the simulator they are off the truth
// by 0.02 and 0.05-0.13 px RMS. These photos measure 0.07-0.155 px RMS
// between the two, at most 0.30 px (the test prints it); the bounds leave a
// margin over that, well under the 0.5 px a wrong shift would show.
constexpr double kPhotoAgreementRmsPx = 0.2;
constexpr double kPhotoAgreementMaxPx = 0.4;

TEST(DetectCharuco, AgreesWithOpenCvOnItsTutorialPhotos) {
  const geometry::TargetSpec target = TutorialBoard();
  RmsAccumulator all;
  for (const char* name :
       {"choriginal.jpg", "img_00.jpg", "img_01.jpg", "img_02.jpg", "img_03.jpg"}) {
    const cv::Mat grey = TutorialPhoto(name);
    ASSERT_FALSE(grey.empty());
    absl::StatusOr<TargetDetection> detection = DetectTarget(target, Grey(grey));
    ASSERT_TRUE(detection.ok()) << name << ": " << detection.status();
    const Corners iris = IrisCorners(*detection);
    std::set<int> opencv_markers;
    const Corners opencv = OpenCvCharuco(grey, Board(target), &opencv_markers);
    // The same ids, but where OpenCV found only one of a corner's two
    // markers: its interpolateCornersCharuco needs both (minMarkers = 2),
    // Iris places the corner from one.
    int from_one_marker = 0;
    for (const auto& [id, pixel] : iris) {
      if (opencv.count(id) > 0) continue;
      const std::vector<int> beside = MarkersBeside(Board(target), id);
      EXPECT_EQ(opencv_markers.count(beside[0]) + opencv_markers.count(beside[1]), 1u)
          << name << ": corner " << id << " only Iris reports, yet OpenCV found both markers";
      ++from_one_marker;
    }
    for (const auto& [id, pixel] : opencv) {
      EXPECT_EQ(iris.count(id), 1u) << name << ": OpenCV reports corner " << id << ", Iris not";
    }
    RmsAccumulator rms;
    for (const auto& [id, pixel] : opencv) {
      if (iris.count(id) == 0) continue;
      const cv::Point2d d = iris.at(id) - (pixel - cv::Point2d(kOpenCvShiftPx, kOpenCvShiftPx));
      rms.Add(d.x, d.y);
      all.Add(d.x, d.y);
    }
    std::cout << fmt::format(
        "{}: {} corners (OpenCV {}; {} from one marker), Iris - (OpenCV - 0.5) RMS {:.4f} px, "
        "max {:.4f} px; edge blur {:.2f} px; {}\n",
        name, iris.size(), opencv.size(), from_one_marker, rms.Rms(), rms.max,
        detection->edge_blur_px, fmt::join(detection->notes, "; "));
    EXPECT_LT(rms.Rms(), kPhotoAgreementRmsPx) << name;
    EXPECT_LT(rms.max, kPhotoAgreementMaxPx) << name;
  }
  std::cout << fmt::format("all photos: {} corners, RMS {:.4f} px, max {:.4f} px\n", all.count,
                           all.Rms(), all.max);
}

// The tutorial's occluded photo: Iris reports at least every corner OpenCV
// does (and those where only one marker beside a corner is in view).
TEST(DetectCharuco, FindsEveryCornerOpenCvFindsOnTheOccludedPhoto) {
  const geometry::TargetSpec target = TutorialBoard();
  const cv::Mat grey = TutorialPhoto("chocclusion_original.jpg");
  ASSERT_FALSE(grey.empty());
  absl::StatusOr<TargetDetection> detection = DetectTarget(target, Grey(grey));
  ASSERT_TRUE(detection.ok()) << detection.status();
  const Corners iris = IrisCorners(*detection);
  const Corners opencv = OpenCvCharuco(grey, Board(target));
  EXPECT_FALSE(opencv.empty());
  RmsAccumulator rms;
  for (const auto& [id, pixel] : opencv) {
    ASSERT_EQ(iris.count(id), 1u) << "OpenCV finds corner " << id << ", Iris does not";
    const cv::Point2d d = iris.at(id) - (pixel - cv::Point2d(kOpenCvShiftPx, kOpenCvShiftPx));
    rms.Add(d.x, d.y);
  }
  std::cout << fmt::format(
      "chocclusion_original.jpg: Iris {} corners, OpenCV {}; on OpenCV's, Iris - (OpenCV - 0.5) "
      "RMS {:.4f} px, max {:.4f} px; {}\n",
      iris.size(), opencv.size(), rms.Rms(), rms.max, fmt::join(detection->notes, "; "));
  EXPECT_LT(rms.Rms(), kPhotoAgreementRmsPx);
  EXPECT_LT(rms.max, kPhotoAgreementMaxPx);
}

}  // namespace
}  // namespace iris::calib::testing
