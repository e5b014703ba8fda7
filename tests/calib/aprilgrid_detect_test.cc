// AprilTag grids against the simulator's exact corners, and the AprilTag
// library's own detection test through DetectAprilTags.
#include <apriltag/apriltag.h>
#include <apriltag/common/pjpeg.h>
#include <apriltag/tag36h11.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "detect_test_support.h"
#include "iris/calib/detect.h"

namespace iris::calib::testing {
namespace {

// The built-in board: 6x6 tags of 0.04 m, spacing 0.3, 2-bit border, black
// squares at the gap crossings: Kalibr's print.
constexpr char kKalibrScene[] = "sim:aprilgrid?motion=jump&blur=0.7&noise=2&seed=3";
constexpr int kFrames = 4;
constexpr double kSameCornerPx = 0.5;
// Tags this far inside the image must be found; nearer its edge the white
// gap the library needs around a tag may be cut.
constexpr double kInsideMarginPx = 20;

const geometry::AprilGridSpec& Grid(const sim::SimScene& scene) {
  return std::get<geometry::AprilGridSpec>(scene.target.board);
}

struct TagStats {
  RmsAccumulator rms;
  int tags_in_view = 0;  // wholly inside, by kInsideMarginPx
  int tags_found = 0;    // of those
};

// Every corner of `detection` at its id's truth (errors into `stats`), and
// every tag wholly in view found, of the first `num_tags` (all by default).
void ExpectMatchesTruth(const sim::SimScene& scene, const sim::FrameTruth& truth,
                        const TargetDetection& detection, TagStats* stats, int num_tags = -1) {
  const auto truth_by_id = TruthById(truth);
  std::set<int> detected_tags;
  for (const CornerObservation& corner : detection.corners) {
    detected_tags.insert(corner.corner_id / 4);
    const auto it = truth_by_id.find(corner.corner_id);
    ASSERT_NE(it, truth_by_id.end())
        << "corner id " << corner.corner_id << " reported but not in view";
    const double dx = corner.pixel.x() - it->second[0], dy = corner.pixel.y() - it->second[1];
    EXPECT_LT(std::hypot(dx, dy), kSameCornerPx)
        << "corner id " << corner.corner_id << " of frame " << truth.sequence;
    stats->rms.Add(dx, dy);
  }
  const int w = scene.camera.width, h = scene.camera.height;
  if (num_tags < 0) num_tags = Grid(scene).tag_cols * Grid(scene).tag_rows;
  for (int tag = 0; tag < num_tags; ++tag) {
    bool inside = true;
    for (int k = 0; k < 4 && inside; ++k) {
      const auto it = truth_by_id.find(4 * tag + k);
      inside = it != truth_by_id.end() && it->second[0] > kInsideMarginPx &&
               it->second[1] > kInsideMarginPx && it->second[0] < w - kInsideMarginPx &&
               it->second[1] < h - kInsideMarginPx;
    }
    if (!inside) continue;
    ++stats->tags_in_view;
    const bool found = detected_tags.count(tag) > 0;
    stats->tags_found += found;
    EXPECT_TRUE(found) << "tag " << tag << " of frame " << truth.sequence << " missed";
  }
}

// Fraction of the tags wholly in view that the library finds on its own.
double LibraryFoundFraction(const sim::SimScene& scene, const std::vector<cv::Mat>& images,
                            const AprilTagOptions& options) {
  int in_view = 0, found = 0;
  for (size_t sequence = 0; sequence < images.size(); ++sequence) {
    const auto truth = TruthById(sim::TruthForFrame(scene, sequence));
    const auto tags = DetectAprilTags(Grey(images[sequence]), options);
    EXPECT_TRUE(tags.ok()) << tags.status();
    if (!tags.ok()) return 0;
    std::set<int> ids;
    for (const AprilTagDetection& tag : *tags) ids.insert(tag.id);
    for (int tag = 0; tag < Grid(scene).tag_cols * Grid(scene).tag_rows; ++tag) {
      if (truth.count(4 * tag) + truth.count(4 * tag + 1) + truth.count(4 * tag + 2) +
              truth.count(4 * tag + 3) <
          4) {
        continue;
      }
      ++in_view;
      found += ids.count(tag) > 0;
    }
  }
  return in_view == 0 ? 0 : double(found) / in_view;
}

void ExpectEveryTagFoundAccurately(const sim::SimScene& scene, const char* label) {
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  std::vector<cv::Mat> images;
  for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
    images.push_back(ToMat(renderer->Render(sequence, {})));
  }
  TagStats stats;
  for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
    const auto detection = DetectTarget(scene.target, Grey(images[sequence]));
    ASSERT_TRUE(detection.ok()) << "frame " << sequence << ": " << detection.status();
    EXPECT_EQ(detection->method, "apriltag+saddle");
    EXPECT_TRUE(detection->notes.empty()) << detection->notes.front();
    ExpectMatchesTruth(scene, sim::TruthForFrame(scene, sequence), *detection, &stats);
  }
  std::cout << fmt::format(
      "{}: {} of {} tags in view found, corner RMS vs truth {:.4f} px (max {:.3f}) over {} "
      "corners\n",
      label, stats.tags_found, stats.tags_in_view, stats.rms.Rms(), stats.rms.max, stats.rms.count);
  ::testing::Test::RecordProperty(fmt::format("corner_rms_px_{}bit", Grid(scene).border_bits),
                                  fmt::format("{:.4f}", stats.rms.Rms()));
  EXPECT_GT(stats.tags_in_view, 0);
  EXPECT_EQ(stats.tags_found, stats.tags_in_view);
  EXPECT_LE(stats.rms.Rms(), 0.05);

  // What the pieces contribute: the stock family, the widened one, and the
  // crossing squares parted from the tags.
  AprilTagOptions stock, widened, parted;
  for (AprilTagOptions* o : {&stock, &widened, &parted}) {
    o->quad_decimate = 2;
    o->nthreads = 1;  // see DetectOptions::apriltag_threads
  }
  widened.border_bits = parted.border_bits = Grid(scene).border_bits;
  parted.separate_touching_squares = true;
  std::cout << fmt::format(
      "{}: tags the library finds alone: stock tag36h11 {:.0f}%, {}-bit family {:.0f}%, "
      "{}-bit family with squares parted {:.0f}%\n",
      label, 100 * LibraryFoundFraction(scene, images, stock), Grid(scene).border_bits,
      100 * LibraryFoundFraction(scene, images, widened), Grid(scene).border_bits,
      100 * LibraryFoundFraction(scene, images, parted));
}

TEST(AprilGridDetect, FindsEveryTagOfKalibrBoardsWithTwoBitBorders) {
  const sim::SimScene scene = SceneOrDie(kKalibrScene);
  ASSERT_EQ(Grid(scene).border_bits, 2);
  ExpectEveryTagFoundAccurately(scene, "aprilgrid, 2-bit border");
}

// The detection bench's Kalibr board (iris_detect_bench, section 3).
constexpr char kBenchKalibrScene[] =
    "sim:aprilgrid?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise=2&"
    "seed=45";

// Where the library, as DetectAprilGrid's first pass calls it (squares
// parted), puts tag `id`'s worst corner: px from the truth, or nullopt when
// it does not find the tag.
std::optional<double> FirstPassWorstCornerPx(const sim::SimScene& scene, const cv::Mat& image,
                                             const sim::FrameTruth& truth, int id) {
  AprilTagOptions first_pass;
  first_pass.border_bits = Grid(scene).border_bits;
  first_pass.separate_touching_squares = true;
  first_pass.nthreads = 1;
  const auto tags = DetectAprilTags(Grey(image), first_pass);
  EXPECT_TRUE(tags.ok()) << tags.status();
  if (!tags.ok()) return std::nullopt;
  const auto truth_by_id = TruthById(truth);
  std::optional<double> worst;
  for (const AprilTagDetection& tag : *tags) {
    if (tag.id != id) continue;
    worst = 0;
    for (size_t k = 0; k < 4; ++k) {
      const auto& pixel = truth_by_id.at(4 * id + int(k));
      worst = std::max(*worst,
                       std::hypot(tag.corners[k].x() - pixel[0], tag.corners[k].y() - pixel[1]));
    }
  }
  return worst;
}

// Frame `sequence` of the bench's Kalibr board, rendered, with its truth;
// an empty image when the scene cannot be rendered (a test failure is
// recorded).
struct BenchView {
  sim::SimScene scene;
  cv::Mat image;
  sim::FrameTruth truth;
};

BenchView RenderBenchView(uint64_t sequence) {
  BenchView view{SceneOrDie(kBenchKalibrScene), {}, {}};
  if (auto renderer = RendererOrDie(view.scene)) {
    view.image = ToMat(renderer->Render(sequence, {}));
    view.truth = sim::TruthForFrame(view.scene, sequence);
  }
  return view;
}

// Every tag of the view found, tag `id` with all four corners, each corner
// at its truth, and nothing to note.
void ExpectWholeViewFound(const sim::SimScene& scene, const cv::Mat& image,
                          const sim::FrameTruth& truth, int id) {
  const auto detection = DetectTarget(scene.target, Grey(image));
  ASSERT_TRUE(detection.ok()) << detection.status();
  EXPECT_TRUE(detection->notes.empty()) << detection->notes.front();
  TagStats stats;
  ExpectMatchesTruth(scene, truth, *detection, &stats);
  EXPECT_EQ(stats.tags_found, stats.tags_in_view);
  EXPECT_EQ(std::count_if(detection->corners.begin(), detection->corners.end(),
                          [&](const CornerObservation& c) { return c.corner_id / 4 == id; }),
            4);
}

// Frame 6 of the bench: the first pass's dilation leaves tag 30 merged with
// a crossing square, and its quad has a corner pixels off, out of the
// junction refinement's reach. Dropping the tag lost it; a recovery pass
// that parts the squares differently finds it right.
TEST(AprilGridDetect, FindsATagWhoseFirstQuadSwallowedACrossingSquare) {
  constexpr int kTag = 30;
  const BenchView view = RenderBenchView(6);
  ASSERT_FALSE(view.image.empty());
  const std::optional<double> first_pass_px =
      FirstPassWorstCornerPx(view.scene, view.image, view.truth, kTag);
  ASSERT_TRUE(first_pass_px.has_value() && *first_pass_px > 2)
      << "the first pass no longer misreads tag " << kTag;
  ExpectWholeViewFound(view.scene, view.image, view.truth, kTag);
}

// Frame 82 of the bench's scene: tag 30, at the board's corner, stays joined
// to the crossing square outside it, which touches no other tag, so no
// pass finds it unless that square is painted out from its neighbours.
TEST(AprilGridDetect, FindsABoardCornerTagJoinedToItsOuterCrossingSquare) {
  constexpr int kTag = 30;
  const BenchView view = RenderBenchView(82);
  ASSERT_FALSE(view.image.empty());
  ASSERT_FALSE(FirstPassWorstCornerPx(view.scene, view.image, view.truth, kTag).has_value())
      << "the first pass now finds tag " << kTag;
  ExpectWholeViewFound(view.scene, view.image, view.truth, kTag);
}

TEST(AprilGridDetect, FindsEveryTagOfOneBitBorderBoards) {
  sim::SimScene scene = SceneOrDie(kKalibrScene);
  std::get<geometry::AprilGridSpec>(scene.target.board).border_bits = 1;
  ExpectEveryTagFoundAccurately(scene, "aprilgrid, 1-bit border");
}

// Without the crossing squares a tag corner is an L, not an X: nothing to
// refine as a junction, and nothing touching the tags to part. The library
// alone finds every tag; Iris must too, and place the corners better than
// the library's own edge refinement (refine_edges): 0.075 px RMS where the
// fit of the tags' edges gives 0.043 on the whole boards, 0.094 against 0.033
// on the partial views (on the bench's stronger lens, 0.09 against 0.04).
TEST(AprilGridDetect, FindsEveryTagOfBoardsWithoutCrossingSquaresMoreAccuratelyThanTheLibrary) {
  for (const char* uri :
       {"sim:aprilgrid?motion=jump&corner_squares=0&blur=0.7&noise=2&seed=3",
        "sim:aprilgrid?motion=jump&corner_squares=0&full_board=0&blur=0.7&noise=2&seed=5"}) {
    for (const int border_bits : {1, 2}) {
      SCOPED_TRACE(fmt::format("{}, {}-bit border", uri, border_bits));
      sim::SimScene scene = SceneOrDie(uri);
      std::get<geometry::AprilGridSpec>(scene.target.board).border_bits = border_bits;
      const bool whole_boards = scene.views.full_board;
      auto renderer = RendererOrDie(scene);
      ASSERT_NE(renderer, nullptr);
      // The library as Iris calls it: the family widened to the border.
      AprilTagOptions library;
      library.border_bits = border_bits;
      library.quad_decimate = 2;
      library.nthreads = 1;
      TagStats stats;
      RmsAccumulator library_rms;
      for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
        const cv::Mat image = ToMat(renderer->Render(sequence, {}));
        const sim::FrameTruth truth = sim::TruthForFrame(scene, sequence);
        const auto detection = DetectTarget(scene.target, Grey(image));
        ASSERT_TRUE(detection.ok()) << "frame " << sequence << ": " << detection.status();
        EXPECT_EQ(detection->method, "apriltag+edges");
        // Partial views may keep or drop a corner at the image's edge.
        if (whole_boards) {
          EXPECT_TRUE(detection->notes.empty()) << detection->notes.front();
        }
        ExpectMatchesTruth(scene, truth, *detection, &stats);

        std::set<int> ours;
        for (const CornerObservation& corner : detection->corners) {
          ours.insert(corner.corner_id / 4);
        }
        const auto tags = DetectAprilTags(Grey(image), library);
        ASSERT_TRUE(tags.ok()) << tags.status();
        const auto truth_by_id = TruthById(truth);
        for (const AprilTagDetection& tag : *tags) {
          EXPECT_EQ(ours.count(tag.id), 1u)
              << "tag " << tag.id << " of frame " << sequence << " found by the library only";
          for (size_t k = 0; k < 4; ++k) {
            const auto it = truth_by_id.find(4 * tag.id + int(k));
            if (it == truth_by_id.end()) continue;
            library_rms.Add(tag.corners[k].x() - it->second[0], tag.corners[k].y() - it->second[1]);
          }
        }
      }
      std::cout << fmt::format(
          "no crossing squares, {}, {}-bit border: {} of {} tags found, corner RMS vs truth "
          "{:.4f} px (max {:.3f}); the library alone {:.4f} px (max {:.3f})\n",
          whole_boards ? "whole boards" : "partial views", border_bits, stats.tags_found,
          stats.tags_in_view, stats.rms.Rms(), stats.rms.max, library_rms.Rms(), library_rms.max);
      EXPECT_GT(stats.tags_in_view, 0);
      EXPECT_EQ(stats.tags_found, stats.tags_in_view);
      EXPECT_GT(library_rms.count, 0);
      // Measured 0.33-0.57 of the library's; 0.75 still asks for a clear gain.
      EXPECT_LE(stats.rms.Rms(), 0.75 * library_rms.Rms());
    }
  }
}

TEST(AprilGridDetect, PartialViewsUseTheTagsInView) {
  const sim::SimScene scene =
      SceneOrDie("sim:aprilgrid?motion=jump&full_board=0&blur=0.7&noise=2&seed=5");
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const int n = scene.target.NumCorners();
  TagStats stats;
  int partial_views = 0;
  for (uint64_t sequence = 0; sequence < 200 && partial_views < 3; ++sequence) {
    const sim::FrameTruth truth = sim::TruthForFrame(scene, sequence);
    const int in_view = int(truth.corners.size());
    if (in_view < n / 3 || in_view == n) continue;
    ++partial_views;
    const auto detection = DetectTarget(scene.target, Grey(ToMat(renderer->Render(sequence, {}))));
    ASSERT_TRUE(detection.ok()) << "frame " << sequence << ": " << detection.status();
    EXPECT_LT(int(detection->corners.size()), n);
    ExpectMatchesTruth(scene, truth, *detection, &stats);
  }
  ASSERT_EQ(partial_views, 3) << "the scene gave too few partial views";
  std::cout << fmt::format("partial views: {} of {} tags wholly in view found, RMS {:.4f} px\n",
                           stats.tags_found, stats.tags_in_view, stats.rms.Rms());
  EXPECT_EQ(stats.tags_found, stats.tags_in_view);
  EXPECT_LE(stats.rms.Rms(), 0.05);
}

TEST(AprilGridDetect, IgnoresTagsBeyondTheGridsIds) {
  // The printed board has 6x6 tags; told it has 6x4, tags 24..35 are not on it.
  sim::SimScene scene = SceneOrDie(kKalibrScene);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const cv::Mat image = ToMat(renderer->Render(0, {}));
  geometry::TargetSpec smaller = scene.target;
  std::get<geometry::AprilGridSpec>(smaller.board).tag_rows = 4;
  const auto detection = DetectTarget(smaller, Grey(image));
  ASSERT_TRUE(detection.ok()) << detection.status();
  EXPECT_EQ(int(detection->corners.size()), 4 * 24);
  for (const CornerObservation& corner : detection->corners) EXPECT_LT(corner.corner_id, 4 * 24);
  ASSERT_FALSE(detection->notes.empty());
  EXPECT_NE(detection->notes[0].find("ignored tags not on the 6x4 grid (ids >= 24): 24, 25"),
            std::string::npos)
      << detection->notes[0];
  TagStats stats;
  ExpectMatchesTruth(scene, sim::TruthForFrame(scene, 0), *detection, &stats, 24);
  EXPECT_EQ(stats.tags_found, stats.tags_in_view);
}

TEST(AprilGridDetect, DuplicateTagIdsRejectTheView) {
  // Two boards side by side: every tag twice. Which copy belongs with which
  // is unknowable, so the view is rejected.
  const sim::SimScene scene = SceneOrDie(kKalibrScene);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  cv::Mat both;
  cv::hconcat(ToMat(renderer->Render(0, {})), ToMat(renderer->Render(1, {})), both);
  const auto detection = DetectTarget(scene.target, Grey(both));
  ASSERT_FALSE(detection.ok());
  EXPECT_EQ(detection.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(detection.status().message().find("seen more than once"), std::string::npos)
      << detection.status();
  std::cout << "two boards: " << detection.status().message() << "\n";
}

TEST(AprilGridDetect, TooFewTagsOrNoneIsNotFoundWithAReason) {
  const sim::SimScene scene = SceneOrDie(kKalibrScene);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const cv::Mat image = ToMat(renderer->Render(0, {}));
  // Only tag 0 and its surroundings left in the image.
  const auto truth = TruthById(sim::TruthForFrame(scene, 0));
  std::vector<cv::Point2f> corners;
  for (int k = 0; k < 4; ++k) corners.emplace_back(truth.at(k)[0], truth.at(k)[1]);
  const cv::Rect tag = cv::boundingRect(corners);
  const int pad = tag.width / 4;
  const cv::Rect keep = (tag + cv::Size(2 * pad, 2 * pad) - cv::Point(pad, pad)) &
                        cv::Rect(0, 0, image.cols, image.rows);
  cv::Mat one_tag(image.size(), CV_8U, cv::Scalar(200));
  image(keep).copyTo(one_tag(keep));
  const auto few = DetectTarget(scene.target, Grey(one_tag));
  ASSERT_FALSE(few.ok());
  EXPECT_EQ(few.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(few.status().message().find("too few tags of the 6x6 aprilgrid (2-bit border) "
                                        "found: 1 (0), at least 4 needed"),
            std::string::npos)
      << few.status();

  const cv::Mat blank(960, 1280, CV_8U, cv::Scalar(128));
  const auto none = DetectTarget(scene.target, Grey(blank));
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find("found: 0 (none)"), std::string::npos) << none.status();
}

// The AprilTag library's test (AprilRobotics/apriltag test/test_detection.c):
// three photos of loose stock tags, the ids and corners it expects, found
// with quad_decimate 1 and refine_edges off.
struct ExpectedTag {
  int id;
  std::array<std::array<double, 2>, 4> corners;  // the library's convention
};

std::vector<ExpectedTag> ReadExpected(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot read " << path;
  std::vector<ExpectedTag> tags;
  std::string line;
  while (std::getline(in, line)) {
    ExpectedTag tag{};
    auto& p = tag.corners;
    if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &tag.id,
                    &p[0][0], &p[0][1], &p[1][0], &p[1][1], &p[2][0], &p[2][1], &p[3][0],
                    &p[3][1]) == 9) {
      tags.push_back(tag);
    }
  }
  return tags;
}

// The library called directly, as its test does: det->p, its convention.
std::vector<ExpectedTag> LibraryDirect(const cv::Mat& image) {
  apriltag_family_t* family = tag36h11_create();
  apriltag_detector_t* detector = apriltag_detector_create();
  apriltag_detector_add_family(detector, family);
  detector->quad_decimate = 1;
  detector->refine_edges = false;
  image_u8_t im{.width = image.cols,
                .height = image.rows,
                .stride = int(image.step),
                .buf = const_cast<uint8_t*>(image.ptr<uint8_t>())};
  zarray_t* detections = apriltag_detector_detect(detector, &im);
  std::vector<ExpectedTag> tags;
  for (int i = 0; i < zarray_size(detections); ++i) {
    apriltag_detection_t* det;
    zarray_get(detections, i, &det);
    ExpectedTag& tag = tags.emplace_back();
    tag.id = det->id;
    for (int k = 0; k < 4; ++k) tag.corners[size_t(k)] = {det->p[k][0], det->p[k][1]};
  }
  apriltag_detections_destroy(detections);
  apriltag_detector_destroy(detector);
  tag36h11_destroy(family);
  return tags;
}

// Largest coordinate difference between two tags' corners, px.
double MaxDifference(const ExpectedTag& a, const ExpectedTag& b) {
  double worst = 0;
  for (size_t k = 0; k < 4; ++k)
    for (size_t c = 0; c < 2; ++c)
      worst = std::max(worst, std::abs(a.corners[k][c] - b.corners[k][c]));
  return worst;
}

// Pairs each expected tag with the closest unused found tag of its id (the
// photos show tag 0 many times); returns each expected tag's difference, +inf
// when it has no partner.
std::vector<double> PairedDifferences(const std::vector<ExpectedTag>& expected,
                                      const std::vector<ExpectedTag>& found) {
  std::vector<bool> used(found.size(), false);
  std::vector<double> differences;
  for (const ExpectedTag& e : expected) {
    double best = INFINITY;
    size_t best_index = 0;
    for (size_t i = 0; i < found.size(); ++i) {
      if (used[i] || found[i].id != e.id) continue;
      const double d = MaxDifference(e, found[i]);
      if (d < best) {
        best = d;
        best_index = i;
      }
    }
    if (best != INFINITY) used[best_index] = true;
    differences.push_back(best);
  }
  return differences;
}

double Worst(const std::vector<double>& differences) {
  return differences.empty() ? 0 : *std::max_element(differences.begin(), differences.end());
}

// A photo decoded as upstream's test decodes it, with pjpeg; null when it
// cannot, with pjpeg's error in `error`.
std::unique_ptr<image_u8_t, void (*)(image_u8_t*)> DecodeAsUpstream(const std::string& path,
                                                                    int* error) {
  *error = PJPEG_OKAY;
  const std::unique_ptr<pjpeg_t, void (*)(pjpeg_t*)> jpeg(
      pjpeg_create_from_file(path.c_str(), 0, error), pjpeg_destroy);
  image_u8_t* grey =
      jpeg != nullptr && *error == PJPEG_OKAY ? pjpeg_to_u8_baseline(jpeg.get()) : nullptr;
  return {grey, image_u8_destroy};
}

// Upstream's tolerance, and the bound for the tags AprilTag 3.3.0 moves
// further (see the test).
constexpr double kUpstreamTolerancePx = 0.1;
constexpr double kMovedBy330Px = 0.15;

// A tag AprilTag 3.3.0 finds more than kUpstreamTolerancePx from upstream's
// corners: its photo, id and centre (the mean of its expected corners, within
// kSameTagPx), which tells the photos' many tag 0s apart.
struct MovedTag {
  const char* photo;
  int id;
  double centre_x, centre_y;
};
constexpr double kSameTagPx = 2;
constexpr MovedTag kMovedBy330[] = {
    {"33369213973_9d9bb4cc96_c", 0, 409.3, 350.1},  // 0.1057 px
    {"34139872896_defdb2f8d9_c", 0, 681.8, 365.3},  // 0.1399 px
};

std::array<double, 2> Centre(const ExpectedTag& tag) {
  std::array<double, 2> centre{0, 0};
  for (const auto& corner : tag.corners) {
    centre[0] += corner[0] / 4;
    centre[1] += corner[1] / 4;
  }
  return centre;
}

bool IsMovedTag(const MovedTag& moved, const std::string& photo, const ExpectedTag& tag) {
  const auto [x, y] = Centre(tag);
  return moved.photo == photo && moved.id == tag.id &&
         std::hypot(x - moved.centre_x, y - moved.centre_y) < kSameTagPx;
}

// AprilTag's own test: its photos decoded by its decoder, its settings, its
// expected ids and corners. Those were recorded with AprilTag >= 3.4, which
// has AprilRobotics/apriltag#308 ("Stop adding duplicate points to the
// clusters"); 3.3.0 keeps duplicate edge points, which then count twice in
// the quad's line fits, and so moves 2 of the 47 tags by 0.1057 and
// 0.1399 px (kMovedBy330). 3.3.0 with #308, or 3.4.2, gives every corner
// within 0.00005 px. The test fails once kMovedBy330 is no longer needed.
TEST(AprilTags, LibraryTestPhotosGiveUpstreamsIdsAndCorners) {
  double worst_vs_upstream = 0;
  std::vector<int> moved_seen(std::size(kMovedBy330), 0);
  for (const char* name :
       {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"}) {
    SCOPED_TRACE(name);
    const std::string base = fmt::format("{}/tests/data/apriltag-test/{}", IRIS_SOURCE_DIR, name);
    int error = 0;
    const auto decoded = DecodeAsUpstream(base + ".jpg", &error);
    ASSERT_NE(decoded, nullptr) << "pjpeg cannot decode " << base << ".jpg: error " << error;
    // cv::imread's decoder differs from pjpeg by up to 1 grey level, enough to
    // move 3 tags by more than 0.1 px.
    const cv::Mat image(decoded->height, decoded->width, CV_8U, decoded->buf,
                        size_t(decoded->stride));
    const std::vector<ExpectedTag> expected = ReadExpected(base + ".txt");
    ASSERT_FALSE(expected.empty());

    // Upstream's settings; the rest are the library's defaults, as are ours.
    AprilTagOptions options;
    options.quad_decimate = 1;
    options.refine_edges = false;
    const auto tags = DetectAprilTags(Grey(image), options);
    ASSERT_TRUE(tags.ok()) << tags.status();
    // DetectAprilTags reports Iris's convention (pixel centres at integers);
    // the library's (and so the expected file's) centres are at +0.5. Convert
    // ours back to compare.
    std::vector<ExpectedTag> ours;
    for (const AprilTagDetection& tag : *tags) {
      ExpectedTag& converted = ours.emplace_back();
      converted.id = tag.id;
      for (size_t k = 0; k < 4; ++k) {
        converted.corners[k] = {tag.corners[k].x() + 0.5, tag.corners[k].y() + 0.5};
      }
    }
    // Exactly the expected ids, as many times.
    std::multiset<int> expected_ids, our_ids;
    for (const ExpectedTag& e : expected) expected_ids.insert(e.id);
    for (const ExpectedTag& o : ours) our_ids.insert(o.id);
    EXPECT_EQ(our_ids, expected_ids);

    // Our path adds nothing to the library: the same corners as calling it
    // directly on the same pixels.
    EXPECT_LT(Worst(PairedDifferences(LibraryDirect(image), ours)), 1e-9);

    const std::vector<double> differences = PairedDifferences(expected, ours);
    double worst_others = 0;
    for (size_t i = 0; i < expected.size(); ++i) {
      const auto [x, y] = Centre(expected[i]);
      const std::string tag =
          fmt::format("tag {} centred at ({:.1f} {:.1f})", expected[i].id, x, y);
      const auto moved =
          std::find_if(std::begin(kMovedBy330), std::end(kMovedBy330),
                       [&](const MovedTag& m) { return IsMovedTag(m, name, expected[i]); });
      if (moved == std::end(kMovedBy330)) {
        worst_others = std::max(worst_others, differences[i]);
        EXPECT_LT(differences[i], kUpstreamTolerancePx) << tag;
        continue;
      }
      ++moved_seen[size_t(moved - std::begin(kMovedBy330))];
      EXPECT_LT(differences[i], kMovedBy330Px) << tag;
      EXPECT_GT(differences[i], kUpstreamTolerancePx)
          << tag << " is now within upstream's tolerance: this AprilTag has #308 (>= 3.4); "
          << "drop the tag from kMovedBy330";
    }
    const double worst = Worst(differences);
    std::cout << fmt::format(
        "{}: {} tags (expected {}), worst corner difference from upstream {:.4f} px, "
        "{:.4f} px for the tags outside kMovedBy330\n",
        name, ours.size(), expected.size(), worst, worst_others);
    worst_vs_upstream = std::max(worst_vs_upstream, worst);
  }
  for (size_t i = 0; i < std::size(kMovedBy330); ++i) {
    EXPECT_EQ(moved_seen[i], 1) << "kMovedBy330[" << i << "] (" << kMovedBy330[i].photo
                                << ") names no single expected tag";
  }
  RecordProperty("apriltag_test_max_px", fmt::format("{:.4f}", worst_vs_upstream));
}

}  // namespace
}  // namespace iris::calib::testing
