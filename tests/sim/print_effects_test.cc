// The print and lighting keys of a scene: each does what scene.h says, a bad
// value is InvalidArgument naming the key, and left at its default each
// changes nothing.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/convert.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::sim {
namespace {

using ::testing::HasSubstr;

// Noise-free 640x480 pinhole frames with no blur or vignetting: the pixels
// are the radiance, times white, rounded.
constexpr char kClean[] =
    "sim:checkerboard?width=640&height=480&fx=500&fy=500&model=pinhole&noise=0&shot_noise=0"
    "&blur=0&vignetting=0&seed=3&motion=jump";

absl::StatusOr<SimScene> Scene(const std::string& uri_text) {
  auto uri = drivers::ParseCameraUri(uri_text);
  if (!uri.ok()) return uri.status();
  return SceneFromUri(*uri);
}

drivers::Frame RenderOrDie(const std::string& uri, uint64_t sequence) {
  auto scene = Scene(uri);
  EXPECT_TRUE(scene.ok()) << scene.status();
  auto renderer = Renderer::Create(*scene);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  return (*renderer)->Render(sequence, {});
}

// A copy as a float Mat (Mono8, or Mono16 scaled back to 0..255).
cv::Mat Levels(const drivers::Frame& frame) {
  cv::Mat levels;
  if (frame.format == drivers::PixelFormat::kMono16) {
    cv::Mat(frame.height, frame.width, CV_16U, const_cast<uint8_t*>(frame.data.get()),
            size_t(frame.stride))
        .convertTo(levels, CV_32F, 1.0 / 257);
  } else {
    cv::Mat(frame.height, frame.width, CV_8U, const_cast<uint8_t*>(frame.data.get()),
            size_t(frame.stride))
        .convertTo(levels, CV_32F);
  }
  return levels;
}

std::string InvalidArgumentMessage(const std::string& uri) {
  auto scene = Scene(uri);
  EXPECT_FALSE(scene.ok()) << uri;
  if (scene.ok()) return "";
  EXPECT_EQ(scene.status().code(), absl::StatusCode::kInvalidArgument) << scene.status();
  return std::string(scene.status().message());
}

TEST(PrintEffects, DefaultsAddNothingAndExplicitDefaultsGiveTheSameBytes) {
  auto scene = Scene("sim:checkerboard");
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_FALSE(scene->invert);
  EXPECT_EQ(scene->gradient, 0);
  EXPECT_EQ(scene->glare, 0);
  EXPECT_EQ(scene->jpeg_quality, 0);
  const std::string noisy = "sim:checkerboard?width=640&height=480&noise=2&seed=5";
  const drivers::Frame plain = RenderOrDie(noisy, 2);
  const drivers::Frame zeros =
      RenderOrDie(noisy + "&invert=0&gradient=0&glare=0&jpeg_quality=0", 2);
  ASSERT_EQ(plain.size_bytes, zeros.size_bytes);
  EXPECT_EQ(std::memcmp(plain.data.get(), zeros.data.get(), plain.size_bytes), 0);
}

TEST(PrintEffects, ParsesEveryKeyFromTheQueryAndFromAFile) {
  auto scene = Scene("sim:checkerboard?invert=1&gradient=0.6&glare=1.5&jpeg_quality=70");
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_TRUE(scene->invert);
  EXPECT_EQ(scene->gradient, 0.6);
  EXPECT_EQ(scene->glare, 1.5);
  EXPECT_EQ(scene->jpeg_quality, 70);

  const std::string path = ::testing::TempDir() + "/print_effects_scene.yaml";
  {
    std::FILE* file = std::fopen(path.c_str(), "w");
    ASSERT_NE(file, nullptr);
    std::fputs("invert: 1\ngradient: 0.3\nglare: 0.5\njpeg_quality: 90\n", file);
    std::fclose(file);
  }
  auto from_file = LoadSceneYaml(path);
  ASSERT_TRUE(from_file.ok()) << from_file.status();
  EXPECT_TRUE(from_file->invert);
  EXPECT_EQ(from_file->gradient, 0.3);
  EXPECT_EQ(from_file->glare, 0.5);
  EXPECT_EQ(from_file->jpeg_quality, 90);
  std::remove(path.c_str());
}

TEST(PrintEffects, BadValuesAreInvalidArgumentNamingTheKey) {
  struct Case {
    const char* query;
    const char* mentions;
  };
  for (const Case& c : std::initializer_list<Case>{
           {"invert=2", "'invert=2': expected 0 or 1"},
           {"invert=yes", "'invert=yes'"},
           {"gradient=1", "'gradient=1': expected a fraction of light lost in 0..0.99"},
           {"gradient=-0.1", "'gradient=-0.1'"},
           {"glare=-1", "'glare=-1': expected a glare strength of 0..10"},
           {"glare=abc", "'glare=abc'"},
           {"jpeg_quality=101", "'jpeg_quality=101': expected a JPEG quality of 1..100 (0: off)"},
           {"jpeg_quality=7.5", "'jpeg_quality=7.5'"},
           {"jpeg_quality=50&format=mono16", "'jpeg_quality=50': expected 0 with format mono16"},
       }) {
    EXPECT_THAT(InvalidArgumentMessage(std::string("sim:checkerboard?") + c.query),
                HasSubstr(c.mentions))
        << c.query;
  }
}

// Face-on and upright, 0.5 m away: square (i, j) of the 9x6 board is black
// when i + j is even; invert swaps that, and the margin stays paper.
TEST(PrintEffects, InvertSwapsPaperAndInkOnThePatternOnly) {
  auto scene = Scene(kClean);
  ASSERT_TRUE(scene.ok());
  auto inverted = *scene;
  inverted.invert = true;
  const auto face_on = geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-0.12, -0.075, 0.5});
  scene->scripted_cam_from_board = {face_on};
  inverted.scripted_cam_from_board = {face_on};
  const cv::Mat usual = Levels((*Renderer::Create(*scene))->Render(0, {}));
  const cv::Mat other = Levels((*Renderer::Create(inverted))->Render(0, {}));
  // Board point (x, y) is at pixel (cx + fx x / z, cy + fy y / z).
  const auto at = [&](const cv::Mat& image, double x, double y) {
    const int u = int(std::lround(319.5 + 500 * (x - 0.12) / 0.5));
    const int v = int(std::lround(239.5 + 500 * (y - 0.075) / 0.5));
    return image.at<float>(v, u);
  };
  const float white = float(scene->white), black = float(scene->black);
  for (int i = -1; i < 9; ++i) {
    for (int j = -1; j < 6; ++j) {
      const double x = (i + 0.5) * 0.03, y = (j + 0.5) * 0.03;
      const bool ink = (i + j) % 2 == 0;
      EXPECT_EQ(at(usual, x, y), ink ? black : white) << "square " << i << ", " << j;
      EXPECT_EQ(at(other, x, y), ink ? white : black) << "square " << i << ", " << j;
    }
  }
  EXPECT_EQ(at(other, -0.045, 0.015), white) << "the margin is paper either way";
}

TEST(PrintEffects, GradientDimsTheBoardByItsFractionFromOneSideToTheOther) {
  for (const double gradient : {0.3, 0.9}) {
    for (uint64_t view = 0; view < 3; ++view) {
      const cv::Mat flat = Levels(RenderOrDie(kClean, view));
      const cv::Mat dim =
          Levels(RenderOrDie(std::string(kClean) + "&gradient=" + std::to_string(gradient), view));
      // The light kept at every white pixel (white paper at 230).
      double lo = 2, hi = 0;
      for (int v = 0; v < flat.rows; ++v) {
        for (int u = 0; u < flat.cols; ++u) {
          if (flat.at<float>(v, u) < 229.5f) continue;
          const double kept = dim.at<float>(v, u) / flat.at<float>(v, u);
          lo = std::min(lo, kept);
          hi = std::max(hi, kept);
        }
      }
      EXPECT_NEAR(hi, 1.0, 0.01) << "gradient " << gradient << ", view " << view;
      EXPECT_NEAR(lo, 1 - gradient, 0.02) << "gradient " << gradient << ", view " << view;
    }
  }
}

// Where a view's glare lies: the pixels it brightens by more than 2 levels.
struct GlareRegion {
  double peak = 0;  // added levels at most
  int pixels = 0;
  cv::Point2d centroid;
};

GlareRegion Glare(const cv::Mat& plain, const cv::Mat& glared) {
  GlareRegion region;
  for (int v = 0; v < plain.rows; ++v) {
    for (int u = 0; u < plain.cols; ++u) {
      const double added = glared.at<float>(v, u) - plain.at<float>(v, u);
      EXPECT_GE(added, 0) << "glare only adds light, at (" << u << ", " << v << ")";
      region.peak = std::max(region.peak, added);
      if (added > 2) {
        ++region.pixels;
        region.centroid += cv::Point2d(u, v);
      }
    }
  }
  if (region.pixels > 0) region.centroid /= region.pixels;
  return region;
}

TEST(PrintEffects, GlareIsABrightPatchOverAFewSquaresThatMovesFromViewToView) {
  const std::string glare = std::string(kClean) + "&glare=0.5";
  std::vector<cv::Point2d> centres;
  for (uint64_t view = 0; view < 4; ++view) {
    const cv::Mat plain = Levels(RenderOrDie(kClean, view));
    const GlareRegion region = Glare(plain, Levels(RenderOrDie(glare, view)));
    // Half of white's light (115 levels) at the peak, clipped at 255 on paper.
    EXPECT_GT(region.peak, 25) << "view " << view;
    EXPECT_LE(region.peak, 0.5 * 230 + 1) << "view " << view;
    // A few squares: a radius of 0.3-0.6 squares brightens by 2 levels or
    // more out to 2.85 radii, 0.7 to 9.2 squares' area (face-on).
    auto scene = Scene(kClean);
    ASSERT_TRUE(scene.ok());
    const FrameTruth truth = TruthForFrame(*scene, view);
    ASSERT_GE(truth.corners.size(), 10u);
    const double square_px = std::hypot(truth.corners[1].pixel[0] - truth.corners[0].pixel[0],
                                        truth.corners[1].pixel[1] - truth.corners[0].pixel[1]);
    const double squares = region.pixels / (square_px * square_px);
    EXPECT_GT(squares, 0.3) << "view " << view;
    EXPECT_LT(squares, 12) << "view " << view;
    centres.push_back(region.centroid);
  }
  for (size_t k = 1; k < centres.size(); ++k) {
    EXPECT_GT(cv::norm(centres[k] - centres[0]), 5) << "view " << k << " has view 0's glare";
  }
  // Held views keep their glare.
  const std::string held = std::string(kClean) + "&glare=0.5&hold=2";
  const drivers::Frame first = RenderOrDie(held, 0);
  const drivers::Frame second = RenderOrDie(held, 1);
  EXPECT_EQ(std::memcmp(first.data.get(), second.data.get(), first.size_bytes), 0);
}

TEST(PrintEffects, StrongGlareClipsTheSquaresUnderIt) {
  const cv::Mat plain = Levels(RenderOrDie(kClean, 1));
  const cv::Mat glared = Levels(RenderOrDie(std::string(kClean) + "&glare=2", 1));
  int clipped_ink = 0;
  for (int v = 0; v < plain.rows; ++v)
    for (int u = 0; u < plain.cols; ++u)
      clipped_ink += plain.at<float>(v, u) == 25 && glared.at<float>(v, u) == 255;
  EXPECT_GT(clipped_ink, 20) << "ink under twice white's light reads as white paper";
}

TEST(PrintEffects, JpegQualityDeliversTheDecodedJpegOfTheFrame) {
  const std::string noisy = "sim:checkerboard?width=640&height=480&noise=2&seed=8";
  for (const int quality : {90, 50}) {
    const drivers::Frame raw = RenderOrDie(noisy, 1);
    const drivers::Frame coded = RenderOrDie(noisy + "&jpeg_quality=" + std::to_string(quality), 1);
    ASSERT_EQ(coded.format, drivers::PixelFormat::kMono8);
    auto jpeg = drivers::EncodeAs(raw, drivers::PixelFormat::kMjpeg, quality);
    ASSERT_TRUE(jpeg.ok()) << jpeg.status();
    auto decoded = drivers::ToMono8(*jpeg);
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    ASSERT_EQ(decoded->size_bytes, coded.size_bytes);
    EXPECT_EQ(std::memcmp(decoded->data.get(), coded.data.get(), coded.size_bytes), 0)
        << "quality " << quality;
    EXPECT_GT(cv::norm(Levels(raw), Levels(coded), cv::NORM_L1) / double(raw.size_bytes), 0.3)
        << "quality " << quality << " leaves artefacts";
  }
}

TEST(PrintEffects, Mono16CarriesTheLevelsFinerThanEightBits) {
  const std::string uri = "sim:checkerboard?width=640&height=480&noise=1&seed=4";
  const drivers::Frame mono8 = RenderOrDie(uri, 0);
  const drivers::Frame mono16 = RenderOrDie(uri + "&format=mono16", 0);
  ASSERT_EQ(mono16.format, drivers::PixelFormat::kMono16);
  ASSERT_EQ(mono16.stride, 2 * 640);
  const cv::Mat fine = Levels(mono16);
  const cv::Mat coarse = Levels(mono8);
  int between_levels = 0;
  for (int v = 0; v < fine.rows; ++v) {
    for (int u = 0; u < fine.cols; ++u) {
      const float f = fine.at<float>(v, u);
      ASSERT_LE(std::abs(f - coarse.at<float>(v, u)), 0.5f + 1e-3f) << u << ", " << v;
      between_levels += std::abs(f - std::round(f)) > 0.05f;
    }
  }
  EXPECT_GT(between_levels, fine.rows * fine.cols / 2) << "most pixels fall between 8-bit levels";
  // The drivers' conversion to 8 bits (the detectors' input) keeps the high byte.
  auto converted = drivers::ToMono8(mono16);
  ASSERT_TRUE(converted.ok()) << converted.status();
  EXPECT_LE(cv::norm(Levels(*converted), coarse, cv::NORM_INF), 1);
}

}  // namespace
}  // namespace iris::sim
