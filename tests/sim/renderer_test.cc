// The independent check of the renderer: detectors that know nothing of it
// (OpenCV's chessboard finder, the AprilTag library) must find the corners
// where TruthForFrame says they are.
#include "iris/sim/renderer.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "iris/drivers/camera_uri.h"
#include "iris/sim/scene.h"

namespace iris::sim {
namespace {

SimScene SceneOrDie(const std::string& uri_text) {
  auto uri = drivers::ParseCameraUri(uri_text);
  EXPECT_TRUE(uri.ok()) << uri.status();
  auto scene = SceneFromUri(*uri);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return *scene;
}

std::unique_ptr<Renderer> RendererOrDie(const SimScene& scene) {
  auto renderer = Renderer::Create(scene);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  return *std::move(renderer);
}

// A copy: the Mat outlives the (often temporary) frame.
cv::Mat ToMat(const drivers::Frame& frame) {
  return cv::Mat(frame.height, frame.width, CV_8U, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride))
      .clone();
}

std::map<int, std::array<double, 2>> TruthById(const FrameTruth& truth) {
  std::map<int, std::array<double, 2>> by_id;
  for (const CornerTruth& c : truth.corners) by_id[c.id] = c.pixel;
  return by_id;
}

// Squared error sums over many views, reported as one RMS.
struct RmsAccumulator {
  double sum_sq = 0;
  int count = 0;
  void Add(double dx, double dy) {
    sum_sq += dx * dx + dy * dy;
    ++count;
  }
  double Rms() const { return count == 0 ? 0 : std::sqrt(sum_sq / count); }
};

// Runs OpenCV on `frame` and adds each corner's error to `rms`. OpenCV may
// return the grid in any of its four flips; the corners must follow one flip
// consistently.
void CheckOpenCvFindsTheTruth(const SimScene& scene, const drivers::Frame& frame,
                              RmsAccumulator* rms) {
  const auto& cb = std::get<geometry::CheckerboardSpec>(scene.target.board);
  const FrameTruth truth = TruthForFrame(scene, frame.sequence);
  ASSERT_EQ(int(truth.corners.size()), cb.cols * cb.rows) << "full_board views show every corner";
  const auto truth_by_id = TruthById(truth);

  cv::Mat image = ToMat(frame);
  std::vector<cv::Point2f> found;
  ASSERT_TRUE(
      cv::findChessboardCorners(image, cv::Size(cb.cols, cb.rows), found,
                                cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
      << "frame " << frame.sequence;
  cv::cornerSubPix(image, found, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
  ASSERT_EQ(int(found.size()), cb.cols * cb.rows);

  std::vector<int> nearest(found.size());
  for (size_t k = 0; k < found.size(); ++k) {
    double best = 1e30;
    for (const auto& [id, pixel] : truth_by_id) {
      const double d = std::hypot(found[k].x - pixel[0], found[k].y - pixel[1]);
      if (d < best) {
        best = d;
        nearest[k] = id;
      }
    }
    ASSERT_LT(best, 1.0) << "corner " << k << " of frame " << frame.sequence;
  }
  bool consistent = false;
  for (int flip = 0; flip < 4 && !consistent; ++flip) {
    consistent = true;
    for (size_t k = 0; k < found.size(); ++k) {
      int r = int(k) / cb.cols, c = int(k) % cb.cols;
      if (flip & 1) r = cb.rows - 1 - r;
      if (flip & 2) c = cb.cols - 1 - c;
      consistent = consistent && nearest[k] == r * cb.cols + c;
    }
  }
  ASSERT_TRUE(consistent) << "detected corners do not follow one ordering of the grid";
  for (size_t k = 0; k < found.size(); ++k) {
    const auto& pixel = truth_by_id.at(nearest[k]);
    rms->Add(found[k].x - pixel[0], found[k].y - pixel[1]);
  }
}

void ExpectCheckerboardViewsMatchOpenCv(const std::string& uri, const char* property) {
  const SimScene scene = SceneOrDie(uri);
  auto renderer = RendererOrDie(scene);
  RmsAccumulator rms;
  for (uint64_t sequence = 0; sequence < 4; ++sequence) {
    const drivers::Frame frame = renderer->Render(sequence, {});
    CheckOpenCvFindsTheTruth(scene, frame, &rms);
    if (::testing::Test::HasFatalFailure()) return;
  }
  std::cout << fmt::format("{}: OpenCV corner RMS vs truth {:.4f} px over {} corners\n", uri,
                           rms.Rms(), rms.count);
  ::testing::Test::RecordProperty(property, fmt::format("{:.4f}", rms.Rms()));
  EXPECT_LT(rms.Rms(), 0.1);
}

TEST(Renderer, OpenCvFindsCheckerboardCornersAtTruthThroughRadTan5) {
  ExpectCheckerboardViewsMatchOpenCv(
      "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise="
      "2&seed=11",
      "opencv_rms_px_radtan5");
}

TEST(Renderer, OpenCvFindsCheckerboardCornersAtTruthThroughKb4) {
  ExpectCheckerboardViewsMatchOpenCv(
      "sim:checkerboard?motion=jump&model=kb4&fx=700&fy=700&dist=0.03,-0.01,0.004,-0.001&blur=0.7&"
      "noise=2"
      "&seed=5",
      "opencv_rms_px_kb4");
}

// tag36h11 as Kalibr prints it: a 2-bit black border, so the data bits sit
// one bit further in and the black square is 10 bits wide.
class KalibrTag36h11 {
 public:
  KalibrTag36h11() : stock_(tag36h11_create()), family_(*stock_) {
    for (uint32_t i = 0; i < stock_->nbits; ++i) {
      bit_x_.push_back(stock_->bit_x[i] + 1);
      bit_y_.push_back(stock_->bit_y[i] + 1);
    }
    family_.bit_x = bit_x_.data();
    family_.bit_y = bit_y_.data();
    family_.width_at_border = stock_->width_at_border + 2;
    family_.total_width = stock_->total_width + 2;
    family_.impl = nullptr;
  }
  ~KalibrTag36h11() { tag36h11_destroy(stock_); }
  apriltag_family_t* family() { return &family_; }

 private:
  apriltag_family_t* stock_;
  apriltag_family_t family_;
  std::vector<uint32_t> bit_x_, bit_y_;
};

struct TagStats {
  RmsAccumulator rms;
  double mean_offset_x = 0, mean_offset_y = 0;  // library minus truth, before the 0.5 shift
  int tags = 0;
};

void DetectTagsAndCompare(const SimScene& scene, const drivers::Frame& frame,
                          apriltag_family_t* family, TagStats* stats) {
  const auto& grid = std::get<geometry::AprilGridSpec>(scene.target.board);
  const FrameTruth truth = TruthForFrame(scene, frame.sequence);
  const auto truth_by_id = TruthById(truth);

  apriltag_detector_t* detector = apriltag_detector_create();
  apriltag_detector_add_family(detector, family);
  detector->quad_decimate = 1;
  detector->nthreads = 1;  // see DetectOptions::apriltag_threads
  image_u8_t image{.width = frame.width,
                   .height = frame.height,
                   .stride = frame.stride,
                   .buf = const_cast<uint8_t*>(frame.data.get())};
  zarray_t* detections = apriltag_detector_detect(detector, &image);

  std::map<int, const apriltag_detection_t*> by_id;
  for (int i = 0; i < zarray_size(detections); ++i) {
    apriltag_detection_t* det;
    zarray_get(detections, i, &det);
    EXPECT_LT(det->id, grid.tag_cols * grid.tag_rows) << "a tag id the board does not have";
    by_id[det->id] = det;
  }
  for (int tag = 0; tag < grid.tag_cols * grid.tag_rows; ++tag) {
    bool inside = true;
    for (int k = 0; k < 4; ++k) inside = inside && truth_by_id.count(4 * tag + k) > 0;
    if (!inside) continue;
    auto it = by_id.find(tag);
    EXPECT_NE(it, by_id.end()) << "tag " << tag << " of frame " << frame.sequence << " missed";
    if (it == by_id.end()) continue;
    ++stats->tags;
    for (int k = 0; k < 4; ++k) {
      const auto& pixel = truth_by_id.at(4 * tag + k);
      const double dx = it->second->p[k][0] - pixel[0];
      const double dy = it->second->p[k][1] - pixel[1];
      stats->mean_offset_x += dx;
      stats->mean_offset_y += dy;
      // The AprilTag library puts pixel centres at (i + 0.5, j + 0.5), OpenCV
      // (and Iris) at (i, j): measured mean offset below is (+0.5, +0.5).
      stats->rms.Add(dx - 0.5, dy - 0.5);
      EXPECT_LT(std::hypot(dx - 0.5, dy - 0.5), 0.5) << "tag " << tag << " corner " << k;
    }
  }
  apriltag_detections_destroy(detections);
  apriltag_detector_destroy(detector);
}

void ExpectAprilGridViewsMatchAprilTag(SimScene scene, int border_bits, apriltag_family_t* family,
                                       const char* property) {
  std::get<geometry::AprilGridSpec>(scene.target.board).border_bits = border_bits;
  auto renderer = RendererOrDie(scene);
  TagStats stats;
  for (uint64_t sequence = 0; sequence < 3; ++sequence) {
    DetectTagsAndCompare(scene, renderer->Render(sequence, {}), family, &stats);
  }
  ASSERT_GT(stats.tags, 0);
  const int n = stats.rms.count;
  std::cout << fmt::format(
      "aprilgrid, {}-bit border: {} tags, AprilTag corner RMS vs truth {:.4f} px (library "
      "offset {:+.3f}, {:+.3f} px)\n",
      border_bits, stats.tags, stats.rms.Rms(), stats.mean_offset_x / n, stats.mean_offset_y / n);
  ::testing::Test::RecordProperty(property, fmt::format("{:.4f}", stats.rms.Rms()));
  EXPECT_NEAR(stats.mean_offset_x / n, 0.5, 0.05);
  EXPECT_NEAR(stats.mean_offset_y / n, 0.5, 0.05);
  EXPECT_LT(stats.rms.Rms(), 0.1);
}

// corner_squares=0: the AprilTag library cannot find tags whose white quiet
// zone Kalibr's crossing squares cut (AprilRobotics/apriltag#141), so these
// boards leave the crossings white. The default radtan5 lens: the library
// fits straight lines to whole tag edges, so strong distortion (k1 = -0.28)
// biases its corners by itself (measured 0.09 px RMS there).
constexpr const char* kAprilGridUri =
    "sim:aprilgrid?motion=jump&corner_squares=0&blur=0.7&noise=2&seed=3";

TEST(Renderer, AprilTagFindsKalibrTwoBitBorderTagsAtTruth) {
  KalibrTag36h11 kalibr;
  ExpectAprilGridViewsMatchAprilTag(SceneOrDie(kAprilGridUri), 2, kalibr.family(),
                                    "apriltag_rms_px_2bit");
}

TEST(Renderer, AprilTagFindsStockOneBitBorderTagsAtTruth) {
  apriltag_family_t* stock = tag36h11_create();
  ExpectAprilGridViewsMatchAprilTag(SceneOrDie(kAprilGridUri), 1, stock, "apriltag_rms_px_1bit");
  tag36h11_destroy(stock);
}

// The noise-free albedo where `point_in_board` lands in the image.
float AlbedoAt(const Renderer& renderer, const geometry::Rigid3& cam_from_board,
               const std::array<double, 3>& point_in_board) {
  const geometry::Camera& camera = renderer.scene().camera;
  const auto pixel = camera.ImgFromCam(cam_from_board.Apply(point_in_board));
  EXPECT_TRUE(pixel.has_value());
  const int x = int(std::lround((*pixel)[0])), y = int(std::lround((*pixel)[1]));
  EXPECT_TRUE(x >= 0 && x < camera.width && y >= 0 && y < camera.height);
  return renderer.RenderAlbedo(cam_from_board)[size_t(y) * camera.width + x];
}

TEST(Renderer, PrintsThePatternsAsDocumented) {
  const SimScene checkerboard = SceneOrDie("sim:checkerboard?motion=jump");
  auto renderer = RendererOrDie(checkerboard);
  const float black = float(checkerboard.black / checkerboard.white);
  // Face-on and upright: identity rotation.
  const auto face_on = geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-0.12, -0.075, 0.5});
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {-0.015, -0.015, 0}), black)
      << "the outer square diagonal to corner 0 is black";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {0.015, 0.015, 0}), black);
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {0.015, -0.015, 0}), 1.0f);
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {-0.045, 0.015, 0}), 1.0f) << "white margin";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {-0.075, 0.015, 0}), float(checkerboard.background));

  // An aprilgrid faces the camera upright with rotation diag(1, -1, -1).
  const auto upright =
      geometry::Rigid3::FromAngleAxis({std::numbers::pi, 0, 0}, {-0.15, 0.15, 0.6});
  const std::array<double, 3> crossing{0.04 + 0.006, 0.04 + 0.006, 0};  // between tags 0, 1, 6, 7
  const std::array<double, 3> outer_crossing{-0.006, -0.006, 0};
  const std::array<double, 3> border{0.002, 0.002, 0};  // inside tag 0's black border
  auto kalibr = RendererOrDie(SceneOrDie("sim:aprilgrid?motion=jump"));
  EXPECT_FLOAT_EQ(AlbedoAt(*kalibr, upright, crossing), black);
  EXPECT_FLOAT_EQ(AlbedoAt(*kalibr, upright, outer_crossing), black);
  EXPECT_FLOAT_EQ(AlbedoAt(*kalibr, upright, border), black);
  EXPECT_FLOAT_EQ(AlbedoAt(*kalibr, upright, {0.046, 0.02, 0}), 1.0f) << "the gap between tags";
  auto plain = RendererOrDie(SceneOrDie("sim:aprilgrid?motion=jump&corner_squares=0"));
  EXPECT_FLOAT_EQ(AlbedoAt(*plain, upright, crossing), 1.0f);
  EXPECT_FLOAT_EQ(AlbedoAt(*plain, upright, border), black);
}

TEST(Renderer, PrintsCharucoBoardsAsOpenCvLaysThemOut) {
  const SimScene charuco = SceneOrDie("sim:charuco");
  auto renderer = RendererOrDie(charuco);
  const float black = float(charuco.black / charuco.white);
  const auto face_on = geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-0.1, -0.14, 0.5});
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {0.02, 0.02, 0}), black) << "top-left square";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {0.045, 0.005, 0}), 1.0f)
      << "square (1, 0) around its marker";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {0.051, 0.011, 0}), black) << "marker 0's border";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {-0.01, 0.1, 0}), 1.0f) << "white margin";
  EXPECT_FLOAT_EQ(AlbedoAt(*renderer, face_on, {-0.03, 0.1, 0}), float(charuco.background));

  // A legacy board with an even row count starts with a marker instead.
  SimScene legacy = charuco;
  auto& board = std::get<geometry::CharucoSpec>(legacy.target.board);
  board.squares_y = 6;
  board.legacy_pattern = true;
  auto legacy_renderer = RendererOrDie(legacy);
  EXPECT_FLOAT_EQ(AlbedoAt(*legacy_renderer, face_on, {0.005, 0.005, 0}), 1.0f);
  EXPECT_FLOAT_EQ(AlbedoAt(*legacy_renderer, face_on, {0.011, 0.011, 0}), black);
  EXPECT_FLOAT_EQ(AlbedoAt(*legacy_renderer, face_on, {0.06, 0.02, 0}), black);
}

// OpenCV's own ChArUco pipeline (detectMarkers, interpolateCornersCharuco)
// reads every marker id and corner of the rendered boards where the truth
// puts them. OpenCV 4.6 returns its ChArUco corners shifted by (+0.5, +0.5)
// px: it moves them by -0.5 into cornerSubPix, which converges to the
// junction anyway, and adds 0.5 back (opencv/opencv#25539, fixed upstream in
// opencv/opencv#28380). This test expects that shift, so that it fails once
// Debian's OpenCV no longer has it.
TEST(Renderer, OpenCvFindsCharucoMarkersAndCornersAtTruth) {
  const SimScene scene = SceneOrDie("sim:charuco?motion=jump&blur=0.7&noise=2&seed=5");
  const auto& spec = std::get<geometry::CharucoSpec>(scene.target.board);
  auto renderer = RendererOrDie(scene);
  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
  const auto board =
      cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y, float(spec.square_size_m),
                                      float(spec.marker_size_m), dictionary);
  RmsAccumulator unshifted;
  double sum_dx = 0, sum_dy = 0;
  for (uint64_t sequence = 0; sequence < 4; ++sequence) {
    const drivers::Frame frame = renderer->Render(sequence, {});
    const cv::Mat image = ToMat(frame);
    std::vector<std::vector<cv::Point2f>> markers;
    std::vector<int> marker_ids;
    cv::aruco::detectMarkers(image, dictionary, markers, marker_ids);
    std::vector<int> sorted_ids = marker_ids;
    std::sort(sorted_ids.begin(), sorted_ids.end());
    std::vector<int> all_markers(size_t(spec.NumMarkers()));
    for (size_t i = 0; i < all_markers.size(); ++i) all_markers[i] = int(i);
    EXPECT_EQ(sorted_ids, all_markers) << "frame " << sequence;
    std::vector<cv::Point2f> corners;
    std::vector<int> ids;
    cv::aruco::interpolateCornersCharuco(markers, marker_ids, image, board, corners, ids);
    const FrameTruth truth = TruthForFrame(scene, sequence);
    ASSERT_EQ(int(truth.corners.size()), scene.target.NumCorners());
    ASSERT_EQ(ids.size(), truth.corners.size()) << "frame " << sequence;
    const auto truth_by_id = TruthById(truth);
    for (size_t k = 0; k < ids.size(); ++k) {
      const auto& pixel = truth_by_id.at(ids[k]);
      const double dx = corners[k].x - pixel[0], dy = corners[k].y - pixel[1];
      sum_dx += dx;
      sum_dy += dy;
      EXPECT_LT(std::hypot(dx - 0.5, dy - 0.5), 0.3)
          << "corner " << ids[k] << " of frame " << sequence;
      unshifted.Add(dx - 0.5, dy - 0.5);
    }
  }
  const double mean_dx = sum_dx / unshifted.count, mean_dy = sum_dy / unshifted.count;
  std::cout << fmt::format(
      "sim:charuco: OpenCV ChArUco corners off truth by ({:.3f}, {:.3f}) px on average; RMS "
      "{:.4f} px over {} corners after removing its 0.5 px shift\n",
      mean_dx, mean_dy, unshifted.Rms(), unshifted.count);
  EXPECT_NEAR(mean_dx, 0.5, 0.05);
  EXPECT_NEAR(mean_dy, 0.5, 0.05);
  EXPECT_LT(unshifted.Rms(), 0.1);
}

TEST(Renderer, SameSeedAndSequenceGiveIdenticalBytes) {
  const SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&seed=42&noise=3");
  auto renderer = RendererOrDie(scene);
  auto again = RendererOrDie(scene);
  const drivers::Frame a = renderer->Render(7, {});
  const drivers::Frame b = again->Render(7, {});
  ASSERT_EQ(a.size_bytes, b.size_bytes);
  EXPECT_EQ(std::memcmp(a.data.get(), b.data.get(), a.size_bytes), 0);

  const SimScene other = SceneOrDie("sim:checkerboard?motion=jump&seed=43&noise=3");
  const drivers::Frame c = RendererOrDie(other)->Render(7, {});
  EXPECT_NE(std::memcmp(a.data.get(), c.data.get(), a.size_bytes), 0);
  const drivers::Frame next = renderer->Render(8, {});
  EXPECT_NE(std::memcmp(a.data.get(), next.data.get(), a.size_bytes), 0);
}

TEST(Renderer, LongerExposureRaisesMeanBrightness) {
  const SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&noise=0&shot_noise=0");
  auto renderer = RendererOrDie(scene);
  const double dim = cv::mean(ToMat(renderer->Render(0, {.exposure_us = 4000})))[0];
  const double bright = cv::mean(ToMat(renderer->Render(0, {.exposure_us = 8000})))[0];
  const double gained =
      cv::mean(ToMat(renderer->Render(0, {.exposure_us = 4000, .gain_db = 6})))[0];
  EXPECT_GT(dim, 10);
  EXPECT_NEAR(bright / dim, 2.0, 0.05);  // linear sensor, nothing saturates at 8 ms
  EXPECT_NEAR(gained / dim, std::pow(10, 6.0 / 20), 0.05);
}

// A 48x48 window of one albedo in the noise-free image of frame 0.
cv::Rect FlatWindow(const Renderer& renderer) {
  const SimScene& scene = renderer.scene();
  const int w = scene.camera.width, h = scene.camera.height;
  const std::vector<float> albedo = renderer.RenderAlbedo(CamFromBoardForFrame(scene, 0));
  constexpr int kSize = 48;
  for (int y = 0; y + kSize <= h; y += kSize / 2) {
    for (int x = 0; x + kSize <= w; x += kSize / 2) {
      const float first = albedo[size_t(y) * w + x];
      bool flat = first > 0.3f;  // away from black, so nothing clips at 0
      for (int j = y; j < y + kSize && flat; ++j)
        for (int i = x; i < x + kSize && flat; ++i) flat = albedo[size_t(j) * w + i] == first;
      if (flat) return {x, y, kSize, kSize};
    }
  }
  return {};
}

double StdDev(const cv::Mat& image) {
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev);
  return stddev[0];
}

TEST(Renderer, MoreReadNoiseRaisesStdDevInAFlatRegion) {
  const SimScene quiet_scene =
      SceneOrDie("sim:checkerboard?motion=jump&noise=0.5&shot_noise=0&blur=0&vignetting=0");
  const SimScene noisy_scene =
      SceneOrDie("sim:checkerboard?motion=jump&noise=4&shot_noise=0&blur=0&vignetting=0");
  auto quiet = RendererOrDie(quiet_scene);
  auto noisy = RendererOrDie(noisy_scene);
  const cv::Rect window = FlatWindow(*quiet);
  ASSERT_GT(window.area(), 0) << "no flat window in the view";
  const double quiet_std = StdDev(ToMat(quiet->Render(0, {}))(window));
  const double noisy_std = StdDev(ToMat(noisy->Render(0, {}))(window));
  EXPECT_LT(quiet_std, 1.0);
  EXPECT_NEAR(noisy_std, 4.0, 0.4);  // rounding adds 1/12 grey level^2

  // Shot noise: variance grows with the signal, gain amplifies it.
  const SimScene shot_scene = SceneOrDie(
      "sim:checkerboard?motion=jump&noise=0&shot_noise=1&full_well=1000&blur=0&vignetting=0");
  auto shot = RendererOrDie(shot_scene);
  const cv::Mat patch = ToMat(shot->Render(0, {}))(window);
  const double level = cv::mean(patch)[0];
  EXPECT_NEAR(StdDev(patch), std::sqrt(level * 230.0 / 1000 + 1.0 / 12), 0.3);
  EXPECT_GT(StdDev(ToMat(shot->Render(0, {.exposure_us = 5000, .gain_db = 6}))(window)),
            StdDev(ToMat(shot->Render(0, {.exposure_us = 10000, .gain_db = 0}))(window)));
}

TEST(Renderer, TruthCornersAreInsideTheImageAndAreTheForwardProjection) {
  for (const char* uri : {"sim:checkerboard?motion=jump&dist=-0.28,0.09,0.0008,-0.0005,0",
                          "sim:aprilgrid?motion=jump&model=kb4",
                          "sim:checkerboard?motion=jump&full_board=0&seed=9&max_tilt=60"}) {
    const SimScene scene = SceneOrDie(uri);
    const geometry::Camera& camera = scene.camera;
    for (uint64_t sequence = 0; sequence < 20; ++sequence) {
      const FrameTruth truth = TruthForFrame(scene, sequence);
      EXPECT_EQ(truth.sequence, sequence);
      if (scene.views.full_board) {
        EXPECT_EQ(int(truth.corners.size()), scene.target.NumCorners()) << uri << " " << sequence;
      }
      for (const CornerTruth& corner : truth.corners) {
        EXPECT_GE(corner.pixel[0], -0.5);
        EXPECT_LE(corner.pixel[0], camera.width - 0.5);
        EXPECT_GE(corner.pixel[1], -0.5);
        EXPECT_LE(corner.pixel[1], camera.height - 0.5);
        const auto expected =
            camera.ImgFromCam(truth.cam_from_board.Apply(scene.target.CornerInBoard(corner.id)));
        ASSERT_TRUE(expected.has_value());
        EXPECT_EQ(corner.pixel, *expected);
      }
    }
  }
}

TEST(Renderer, ViewsAreHeldForHoldFramesAndFaceTheCamera) {
  const SimScene scene = SceneOrDie("sim:aprilgrid?hold=3&seed=5");
  const auto pose = [&](uint64_t n) { return CamFromBoardForFrame(scene, n).translation; };
  EXPECT_EQ(pose(0), pose(2));
  EXPECT_NE(pose(2), pose(3));
  EXPECT_EQ(pose(3), pose(5));
  for (uint64_t n = 0; n < 30; n += 3) {
    // An aprilgrid's front normal is +z of the board; it must point at the camera.
    const geometry::Rigid3 cam_from_board = CamFromBoardForFrame(scene, n);
    const auto& r = cam_from_board.rotation;
    const std::array<double, 3> normal_in_cam{r[2], r[5], r[8]};
    const auto& t = cam_from_board.translation;
    EXPECT_LT(normal_in_cam[0] * t[0] + normal_in_cam[1] * t[1] + normal_in_cam[2] * t[2], 0);
  }
}

// As a hand moves a board: still for `pause` s at each view, then gliding
// to the next over `move` s, starting and stopping gently; every frame of
// the glide a small step from the last.
TEST(Renderer, DefaultMotionPausesAtEachViewAndGlidesBetweenThem) {
  const SimScene scene = SceneOrDie("sim:checkerboard?seed=4");
  ASSERT_EQ(scene.fps, 30);
  const auto corner = [&](uint64_t n) {
    const FrameTruth truth = TruthForFrame(scene, n);
    EXPECT_FALSE(truth.corners.empty()) << "frame " << n;
    return truth.corners.empty() ? std::array<double, 2>{0, 0} : truth.corners.front().pixel;
  };
  const auto pose = [&](uint64_t n) { return CamFromBoardForFrame(scene, n).translation; };
  // Frames 0..29 are the first second: the pause.
  EXPECT_EQ(pose(0), pose(29));
  EXPECT_NE(pose(29), pose(31));
  EXPECT_EQ(pose(60), pose(89));  // the second view's pause
  EXPECT_NE(pose(0), pose(60));
  double first_step = 0, largest_step = 0;
  for (uint64_t n = 30; n < 60; ++n) {
    const auto a = corner(n), b = corner(n + 1);
    const double step = std::hypot(b[0] - a[0], b[1] - a[1]);
    if (n == 30) first_step = step;
    largest_step = std::max(largest_step, step);
  }
  EXPECT_GT(largest_step, 0);
  EXPECT_LT(first_step, 0.2 * largest_step) << "the glide eases in";
  const auto start = corner(30), end = corner(60);
  const double travel = std::hypot(end[0] - start[0], end[1] - start[1]);
  EXPECT_LT(largest_step, 0.1 * travel) << "no jump within the glide";
}

// A board moving during the exposure is smeared along its path: the frame
// in the middle of a glide has softer edges than a still frame at the very
// same pose, and a paused frame is exactly the still one.
TEST(Renderer, MovingBoardIsBlurredOverTheExposure) {
  const SimScene moving = SceneOrDie("sim:checkerboard?seed=4&noise=0&shot_noise=0&blur=0.3");
  const uint64_t mid_glide = 45, paused = 10;
  SimScene still = moving;
  still.scripted_cam_from_board = {CamFromBoardForFrame(moving, mid_glide),
                                   CamFromBoardForFrame(moving, paused)};
  auto moving_renderer = RendererOrDie(moving);
  auto still_renderer = RendererOrDie(still);
  const auto sharpness = [](const cv::Mat& image) {
    cv::Mat laplacian;
    cv::Laplacian(image, laplacian, CV_64F);
    cv::Scalar mean, stddev;
    cv::meanStdDev(laplacian, mean, stddev);
    return stddev[0] * stddev[0];
  };
  const double smeared = sharpness(ToMat(moving_renderer->Render(mid_glide, {})));
  const double sharp = sharpness(ToMat(still_renderer->Render(0, {})));
  EXPECT_LT(smeared, 0.8 * sharp) << "Laplacian variance, moving vs still";
  const double short_exposure = sharpness(ToMat(moving_renderer->Render(mid_glide, {1000, 20})));
  EXPECT_GT(short_exposure, smeared)
      << "a 1 ms exposure (20 dB gain, as bright) all but freezes the motion";
  EXPECT_EQ(cv::norm(ToMat(moving_renderer->Render(paused, {})),
                     ToMat(still_renderer->Render(1, {})), cv::NORM_INF),
            0);
}

TEST(Renderer, ABoardSeenFromBehindHasNoCorners) {
  SimScene scene = SceneOrDie("sim:checkerboard?motion=jump");
  // Identity faces the camera; a half turn about y shows the back.
  scene.scripted_cam_from_board = {
      geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-0.12, -0.075, 0.5}),
      geometry::Rigid3::FromAngleAxis({0, std::numbers::pi, 0}, {0.12, -0.075, 0.5})};
  EXPECT_EQ(int(TruthForFrame(scene, 0).corners.size()), 54);
  EXPECT_TRUE(TruthForFrame(scene, 1).corners.empty());
}

TEST(Renderer, CreateRejectsALensThatCannotBeInvertedOverTheImage) {
  const SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&dist=-1.5,0,0,0,0");
  auto renderer = Renderer::Create(scene);
  ASSERT_FALSE(renderer.ok());
  EXPECT_EQ(renderer.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(renderer.status().message().find("cannot be inverted"), std::string::npos)
      << renderer.status();
}

TEST(Renderer, StampsAFrameWithItsTimeInTheSequenceOnBothClocks) {
  const SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&width=320&height=240&fps=25");
  auto renderer = RendererOrDie(scene);
  const drivers::Frame frame = renderer->Render(5, {});
  EXPECT_EQ(frame.sequence, 5u);
  EXPECT_EQ(frame.device_timestamp_ns, 200'000'000);
  EXPECT_EQ(frame.host_timestamp_ns, frame.device_timestamp_ns) << "no wall clock in a render";
}

}  // namespace
}  // namespace iris::sim
