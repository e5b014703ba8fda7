// Detection on the boards people bring, one test per variation of
// bench/robustness_bench.cc (each at the bench's strengths, on fewer
// frames): faint prints, glare, uneven light, small boards, JPEG, colour,
// Bayer and 16-bit frames, the other colouring, partial aprilgrids. Each
// renders its variation, detects, and checks every corner's id and distance
// from the truth; where OpenCV's detectors run on the same images, Iris must
// find every board they find, with corners no worse than OpenCV classic +
// cornerSubPix's. Timings live in the bench.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "detect_test_support.h"
#include "iris/calib/detect.h"
#include "iris/drivers/convert.h"

namespace iris::calib::testing {
namespace {

// The bench's camera: 640x480, fx 500, mild barrel distortion, blur 0.7 px,
// read noise 2, a new still view every frame.
constexpr char kCamera[] =
    "width=640&height=480&fx=500&fy=500&model=radtan5&dist=-0.12,0.03,0,0,0&blur=0.7&noise=2"
    "&motion=jump";
constexpr int kFrames = 3;
constexpr double kSameCornerPx = 0.5;  // a corner this near the truth has its id

std::string Board(const std::string& keys) {
  return fmt::format("sim:checkerboard?{}{}{}", kCamera, keys.empty() ? "" : "&", keys);
}

// Frame `sequence` as a detector gets it: delivered in the scene's format and
// converted back to grey by drivers::ToMono8.
cv::Mat GreyFrame(const sim::Renderer& renderer, uint64_t sequence) {
  drivers::Frame frame = renderer.Render(sequence, {});
  const drivers::PixelFormat format = renderer.scene().format;
  if (frame.format != format) {
    auto delivered = drivers::EncodeAs(frame, format);
    EXPECT_TRUE(delivered.ok()) << delivered.status();
    frame = *std::move(delivered);
  }
  auto grey = drivers::ToMono8(frame);
  EXPECT_TRUE(grey.ok()) << grey.status();
  return ToMat(*grey);
}

// OpenCV's calibration sample: classic detector, then cornerSubPix 11x11.
std::optional<std::vector<cv::Point2f>> OpenCvClassic(const cv::Mat& image, cv::Size pattern) {
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCorners(
          image, pattern, corners,
          cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_FAST_CHECK | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return std::nullopt;
  }
  cv::cornerSubPix(image, corners, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.0001));
  return corners;
}

bool OpenCvSectorBased(const cv::Mat& image, cv::Size pattern) {
  std::vector<cv::Point2f> corners;
  return cv::findChessboardCornersSB(image, pattern, corners, 0);
}

// Squared distance from `p` to the nearest true corner.
double NearestSquared(const sim::FrameTruth& truth, const cv::Point2f& p) {
  double best = INFINITY;
  for (const sim::CornerTruth& c : truth.corners) {
    best = std::min(best, std::pow(c.pixel[0] - p.x, 2) + std::pow(c.pixel[1] - p.y, 2));
  }
  return best;
}

struct Expectation {
  bool every_frame = true;               // Iris finds the board in every frame
  double max_corner_px = kSameCornerPx;  // every corner this near its truth
  bool no_worse_than_opencv = true;      // RMS <= OpenCV classic's on the frames both found
};

// Renders kFrames frames of `uri` (its target replaced by `target` if given)
// and holds Iris to `expect` and to finding every board OpenCV finds.
void ExpectCheckerboardHolds(const std::string& uri, const Expectation& expect,
                             const std::optional<geometry::TargetSpec>& target = std::nullopt) {
  sim::SimScene scene = SceneOrDie(uri);
  if (target) scene.target = *target;
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const auto& board = std::get<geometry::CheckerboardSpec>(scene.target.board);
  const cv::Size pattern(board.cols, board.rows);
  const int n = scene.target.NumCorners();
  RmsAccumulator iris_rms, iris_common, opencv_common;
  int iris_found = 0, opencv_found = 0;
  for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
    SCOPED_TRACE(fmt::format("{}, frame {}", uri, sequence));
    const cv::Mat image = GreyFrame(*renderer, sequence);
    const sim::FrameTruth truth = sim::TruthForFrame(scene, sequence);
    const auto found = DetectTarget(scene.target, Grey(image));
    const auto classic = OpenCvClassic(image, pattern);
    const bool sector_based = OpenCvSectorBased(image, pattern);
    opencv_found += classic || sector_based;
    if (classic || sector_based || expect.every_frame) {
      ASSERT_TRUE(found.ok()) << found.status()
                              << (classic || sector_based ? " (OpenCV found it)" : "");
    }
    if (!found.ok()) continue;
    ++iris_found;
    const auto truth_by_id = TruthById(truth);
    std::set<int> ids;
    RmsAccumulator frame_rms;
    for (const CornerObservation& corner : found->corners) {
      EXPECT_TRUE(ids.insert(corner.corner_id).second) << "id " << corner.corner_id << " twice";
      const auto it = truth_by_id.find(corner.corner_id);
      ASSERT_NE(it, truth_by_id.end()) << "id " << corner.corner_id << " not in view";
      const double dx = corner.pixel.x() - it->second[0], dy = corner.pixel.y() - it->second[1];
      EXPECT_LT(std::hypot(dx, dy), expect.max_corner_px)
          << "corner id " << corner.corner_id << " at (" << corner.pixel.x() << ", "
          << corner.pixel.y() << "), its truth at (" << it->second[0] << ", " << it->second[1]
          << ")";
      frame_rms.Add(dx, dy);
    }
    EXPECT_GE(int(found->corners.size()), n - 2)
        << "corners dropped: " << n - int(found->corners.size());
    iris_rms.sum_sq += frame_rms.sum_sq;
    iris_rms.count += frame_rms.count;
    if (classic) {
      iris_common.sum_sq += frame_rms.sum_sq;
      iris_common.count += frame_rms.count;
      for (const cv::Point2f& p : *classic) {
        opencv_common.sum_sq += NearestSquared(truth, p);
        ++opencv_common.count;
      }
    }
  }
  std::cout << fmt::format(
      "{}: Iris {}/{} boards, RMS {:.4f} px; OpenCV (classic or SB) {}/{}; on the boards classic "
      "found, Iris {:.4f} px, classic + cornerSubPix {:.4f} px\n",
      uri, iris_found, kFrames, iris_rms.Rms(), opencv_found, kFrames, iris_common.Rms(),
      opencv_common.Rms());
  if (expect.no_worse_than_opencv && opencv_common.count > 0) {
    EXPECT_LE(iris_common.Rms(), opencv_common.Rms());
  }
}

TEST(CheckerboardDetect, FindsFaintPrintsDownTo25GreyLevels) {
  for (const auto& [white, black] : {std::pair{230, 25}, {180, 80}, {155, 105}, {140, 115}}) {
    ExpectCheckerboardHolds(Board(fmt::format("white={}&black={}", white, black)), {});
    if (HasFatalFailure()) return;
  }
}

// A glossy print's specular patch clips the squares under it: a board with
// a corner lost under it is not found by anyone; the others are. The patch
// adds light unevenly across the corners near it, which the saddle fit's
// point symmetry does not model: those corners move by up to ~2 px (the
// README's robustness table), so they are bounded apart and not compared
// with cornerSubPix's.
TEST(CheckerboardDetect, FindsBoardUnderGlarePatch) {
  for (const char* glare : {"0.5", "1", "2"}) {
    ExpectCheckerboardHolds(
        Board(fmt::format("glare={}", glare)),
        {.every_frame = false, .max_corner_px = 3, .no_worse_than_opencv = false});
    if (HasFatalFailure()) return;
  }
}

TEST(CheckerboardDetect, FindsBoardUnderLightFallingAcrossIt) {
  for (const char* gradient : {"0.3", "0.6", "0.9"}) {
    ExpectCheckerboardHolds(Board(fmt::format("gradient={}", gradient)), {});
    if (HasFatalFailure()) return;
  }
}

// The 9x6 board's squares span 30%, 15% and 10% of the image width face-on:
// squares of 19, 10 and 6 px.
TEST(CheckerboardDetect, FindsSmallBoardsDownToATenthOfTheImageWidth) {
  const sim::SimScene scene = SceneOrDie(Board(""));
  const auto extent = scene.target.PatternExtent();
  for (const double fraction : {0.3, 0.15, 0.1}) {
    const double d = scene.camera.params[0] * (extent[2] - extent[0]) / (fraction * 640);
    ExpectCheckerboardHolds(Board(fmt::format("min_distance={0:.4f}&max_distance={0:.4f}", d)), {});
    if (HasFatalFailure()) return;
  }
}

TEST(CheckerboardDetect, FindsBoardInJpegCompressedFrames) {
  for (const char* quality : {"90", "70", "50"}) {
    ExpectCheckerboardHolds(Board(fmt::format("jpeg_quality={}", quality)), {});
    if (HasFatalFailure()) return;
  }
}

// Delivered as colour, Bayer (demosaiced to grey by the drivers) and 16-bit
// (whose high byte the drivers keep), also at 25 grey levels.
TEST(CheckerboardDetect, FindsBoardInColourBayerAnd16BitFrames) {
  for (const char* keys : {"format=rgb8", "format=bayer_rggb8", "format=mono16",
                           "format=mono16&white=140&black=115"}) {
    ExpectCheckerboardHolds(Board(keys), {});
    if (HasFatalFailure()) return;
  }
}

// 8x6 (cols + rows even): printed inverted it is no turn of the usual board,
// and its ids follow the roll as the usual board's do.
TEST(CheckerboardDetect, FindsEvenBoardPrintedInvertedUnderItsIds) {
  const geometry::TargetSpec even{geometry::CheckerboardSpec{8, 6, 0.03, 0.03}};
  ExpectCheckerboardHolds(Board(""), {}, even);
  ExpectCheckerboardHolds(Board("invert=1"), {}, even);
}

// Aprilgrids in part out of view, also faint and unevenly lit: every tag
// corner Iris reports is where the truth puts its id, and it finds at least
// the tags the AprilTag library finds with the board's 2-bit family.
TEST(AprilGridDetect, FindsPartialBoardsUnderTheirIds) {
  for (const char* keys :
       {"", "&full_board=0", "&full_board=0&white=155&black=105", "&full_board=0&gradient=0.6"}) {
    const std::string uri = fmt::format("sim:aprilgrid?{}{}", kCamera, keys);
    const sim::SimScene scene = SceneOrDie(uri);
    auto renderer = RendererOrDie(scene);
    ASSERT_NE(renderer, nullptr);
    const auto& grid = std::get<geometry::AprilGridSpec>(scene.target.board);
    int iris_tags = 0, library_tags = 0;
    RmsAccumulator rms;
    for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
      SCOPED_TRACE(fmt::format("{}, frame {}", uri, sequence));
      const cv::Mat image = GreyFrame(*renderer, sequence);
      const auto truth = TruthById(sim::TruthForFrame(scene, sequence));
      AprilTagOptions library;
      library.border_bits = grid.border_bits;
      const auto tags = DetectAprilTags(Grey(image), library);
      ASSERT_TRUE(tags.ok()) << tags.status();
      for (const AprilTagDetection& tag : *tags)
        library_tags += tag.id < grid.tag_cols * grid.tag_rows;
      const auto found = DetectTarget(scene.target, Grey(image));
      ASSERT_TRUE(found.ok()) << found.status();
      std::set<int> found_tags;
      for (const CornerObservation& corner : found->corners) {
        const auto it = truth.find(corner.corner_id);
        ASSERT_NE(it, truth.end()) << "id " << corner.corner_id << " not in view";
        const double dx = corner.pixel.x() - it->second[0], dy = corner.pixel.y() - it->second[1];
        EXPECT_LT(std::hypot(dx, dy), kSameCornerPx) << "corner id " << corner.corner_id;
        rms.Add(dx, dy);
        found_tags.insert(corner.corner_id / 4);
      }
      iris_tags += int(found_tags.size());
    }
    std::cout << fmt::format("{}: Iris {} tags, RMS {:.4f} px; the library {} tags\n", uri,
                             iris_tags, rms.Rms(), library_tags);
    EXPECT_GE(iris_tags, library_tags) << uri;
  }
}

}  // namespace
}  // namespace iris::calib::testing
