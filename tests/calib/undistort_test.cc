#include "iris/calib/undistort.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <random>
#include <thread>
#include <vector>

#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"

namespace iris::calib {
namespace {

using drivers::Frame;
using drivers::PixelFormat;
using geometry::Camera;
using geometry::ModelId;

// A 1280x720 lens with OpenCV's usual strong barrel distortion and a little
// tangential, principal point off centre.
Camera BarrelLens() {
  const std::array<double, 5> distortion{-0.28, 0.09, 2e-4, -3e-4, 0};
  return *Camera::Create(ModelId::kRadTan5, 1280, 720, 740, 738, 645.3, 357.9, distortion);
}

// A kb4 fisheye of about 150 degrees across the diagonal.
Camera FisheyeLens() {
  const std::array<double, 4> distortion{0.05, -0.012, 0.003, -0.0006};
  return *Camera::Create(ModelId::kKannalaBrandt4, 1024, 768, 420, 420, 515.1, 380.6, distortion);
}

// Scene-like content: blurred noise at two scales plus hard-edged blocks.
cv::Mat Texture(int width, int height, int channels, uint32_t seed) {
  cv::RNG rng(seed);
  cv::Mat sum(height, width, CV_32FC(channels), cv::Scalar::all(128));
  for (double sigma : {1.2, 6.0}) {
    cv::Mat noise(height, width, CV_32FC(channels));
    rng.fill(noise, cv::RNG::NORMAL, 0, 1);
    cv::GaussianBlur(noise, noise, cv::Size(), sigma);
    cv::normalize(noise, noise, -50, 50, cv::NORM_MINMAX);
    sum += noise;
  }
  for (int k = 0; k < 12; ++k) {
    const cv::Rect block(rng.uniform(0, width), rng.uniform(0, height), width / 8, height / 8);
    cv::rectangle(sum, block, cv::Scalar::all(k % 2 ? 25 : 230), cv::FILLED);
  }
  cv::Mat image;
  sum.convertTo(image, CV_8UC(channels));
  return image;
}

Frame ToFrame(const cv::Mat& image) {
  const PixelFormat format = image.channels() == 1 ? PixelFormat::kMono8 : PixelFormat::kBgr8;
  return *Frame::FromBytes(image.cols, image.rows, format,
                           {image.data, image.total() * image.elemSize()});
}

cv::Mat ToMat(const Frame& frame) {
  const int type = frame.format == PixelFormat::kMono8 ? CV_8UC1 : CV_8UC3;
  return cv::Mat(frame.height, frame.width, type, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride))
      .clone();
}

cv::Matx33d CameraMatrix(const Camera& camera) {
  const auto& p = camera.params;
  return {p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1};
}

// OpenCV's undistortion of `image` by the same lens into the map's output
// camera, with fixed-point CV_16SC2 maps.
cv::Mat OpenCvUndistort(const UndistortMap& map, const cv::Mat& image,
                        const cv::Matx33d& rotation = cv::Matx33d::eye()) {
  const Camera& lens = map.source();
  const auto distortion = lens.Distortion();
  const std::vector<double> d(distortion.begin(), distortion.end());
  const cv::Size size(map.output().width, map.output().height);
  cv::Mat map1, map2;
  if (lens.model == ModelId::kKannalaBrandt4) {
    cv::fisheye::initUndistortRectifyMap(CameraMatrix(lens), d, rotation,
                                         CameraMatrix(map.output()), size, CV_16SC2, map1, map2);
  } else {
    cv::initUndistortRectifyMap(CameraMatrix(lens), d, rotation, CameraMatrix(map.output()), size,
                                CV_16SC2, map1, map2);
  }
  cv::Mat out;
  cv::remap(image, out, map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

struct Difference {
  double mean = 0;
  int max = 0;
  double equal_fraction = 0;
  int compared = 0;
};

// Over output pixels sampling at least one pixel inside the source border,
// where no border rule (OpenCV's blend with black, Iris's replication) applies.
Difference CompareInterior(const UndistortMap& map, const cv::Mat& ours, const cv::Mat& theirs) {
  Difference d;
  int64_t sum = 0, equal = 0;
  const int channels = ours.channels();
  for (int y = 0; y < ours.rows; ++y) {
    for (int x = 0; x < ours.cols; ++x) {
      const auto source = map.SourcePixel(x, y);
      if (!source || (*source)[0] < 1 || (*source)[1] < 1 ||
          (*source)[0] > map.source().width - 2 || (*source)[1] > map.source().height - 2) {
        continue;
      }
      for (int c = 0; c < channels; ++c) {
        const int diff = std::abs(int(ours.ptr<uint8_t>(y)[x * channels + c]) -
                                  int(theirs.ptr<uint8_t>(y)[x * channels + c]));
        sum += diff;
        equal += diff == 0;
        d.max = std::max(d.max, diff);
        ++d.compared;
      }
    }
  }
  d.mean = double(sum) / std::max(d.compared, 1);
  d.equal_fraction = double(equal) / std::max(d.compared, 1);
  return d;
}

void ExpectMatchesOpenCv(const UndistortMap& map, int channels,
                         const cv::Matx33d& rotation = cv::Matx33d::eye()) {
  const cv::Mat image = Texture(map.source().width, map.source().height, channels, 11);
  auto ours = map.Apply(ToFrame(image));
  ASSERT_TRUE(ours.ok()) << ours.status();
  const Difference d = CompareInterior(map, ToMat(*ours), OpenCvUndistort(map, image, rotation));
  // Most of the output must be compared, not just a sliver.
  EXPECT_GT(d.compared, channels * map.output().width * map.output().height / 2);
  EXPECT_LT(d.mean, 0.5);
  EXPECT_LE(d.max, 2);
  // Same positions and arithmetic: identical but where the two map
  // computations round a position differently.
  EXPECT_GT(d.equal_fraction, 0.99);
  std::printf("vs cv::remap: mean |diff| %.5f, max %d, identical %.4f%% of %d\n", d.mean, d.max,
              100 * d.equal_fraction, d.compared);
}

TEST(UndistortMap, PinholeWithoutDistortionIsTheIdentity) {
  const Camera pinhole = *Camera::Create(ModelId::kPinhole, 321, 240, 300, 310, 161.2, 118.7, {});
  const std::array<double, 5> zeros{};
  const Camera radtan = *Camera::Create(ModelId::kRadTan5, 321, 240, 300, 310, 161.2, 118.7, zeros);
  for (const Camera& lens : {pinhole, radtan}) {
    auto output = UndistortedCamera(lens);
    ASSERT_TRUE(output.ok()) << output.status();
    for (int i = 0; i < 4; ++i)
      EXPECT_NEAR(output->params[size_t(i)], lens.params[size_t(i)], 1e-9);
    auto map = UndistortMap::Create(lens, *output);
    ASSERT_TRUE(map.ok()) << map.status();
    for (int channels : {1, 3}) {
      const cv::Mat image = Texture(lens.width, lens.height, channels, 3);
      auto out = map->Apply(ToFrame(image));
      ASSERT_TRUE(out.ok()) << out.status();
      EXPECT_EQ(cv::norm(ToMat(*out), image, cv::NORM_INF), 0) << channels << " channels";
    }
  }
}

TEST(UndistortMap, Mono8MatchesOpenCvRemap) {
  auto map = UndistortMap::Create(BarrelLens(), {.balance = 0});
  ASSERT_TRUE(map.ok()) << map.status();
  ExpectMatchesOpenCv(*map, 1);
}

TEST(UndistortMap, Bgr8MatchesOpenCvRemap) {
  auto map = UndistortMap::Create(BarrelLens(), {.balance = 0.5});
  ASSERT_TRUE(map.ok()) << map.status();
  ExpectMatchesOpenCv(*map, 3);
}

TEST(UndistortMap, HalfSizeOutputMatchesOpenCvRemap) {
  auto map = UndistortMap::Create(BarrelLens(), {.balance = 1, .width = 640, .height = 360});
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->output().width, 640);
  EXPECT_EQ(map->output().height, 360);
  ExpectMatchesOpenCv(*map, 1);
}

TEST(UndistortMap, Kb4MatchesOpenCvFisheye) {
  auto map = UndistortMap::Create(FisheyeLens(), {.balance = 0});
  ASSERT_TRUE(map.ok()) << map.status();
  ExpectMatchesOpenCv(*map, 1);
  ExpectMatchesOpenCv(*map, 3);
}

TEST(UndistortMap, RectifyingMapsMatchOpenCvsWithTheSameRotation) {
  // A rectifying rotation as stereoRectify gives one: a few degrees.
  cv::Matx33d rotation;
  cv::Rodrigues(cv::Vec3d(0.01, -0.05, 0.02), rotation);
  std::array<double, 9> output_from_source{};
  for (int i = 0; i < 9; ++i) output_from_source[size_t(i)] = rotation.val[i];
  for (const Camera& lens : {BarrelLens(), FisheyeLens()}) {
    auto output = UndistortedCamera(lens, {.balance = 0});
    ASSERT_TRUE(output.ok()) << output.status();
    auto map = UndistortMap::Create(lens, *output, output_from_source);
    ASSERT_TRUE(map.ok()) << map.status();
    ExpectMatchesOpenCv(*map, 1, rotation);
  }
  // A matrix that is not a rotation is refused.
  std::array<double, 9> scaled = output_from_source;
  for (double& value : scaled) value *= 1.01;
  auto output = UndistortedCamera(BarrelLens(), {.balance = 0});
  ASSERT_TRUE(output.ok());
  const auto refused = UndistortMap::Create(BarrelLens(), *output, scaled);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("must be a rotation"), std::string::npos)
      << refused.status();
}

TEST(UndistortMap, SourcePositionsAreTheLensWithinTheFixedPointStep) {
  for (const Camera& lens : {BarrelLens(), FisheyeLens()}) {
    auto map = UndistortMap::Create(lens, {.balance = 0.7});
    ASSERT_TRUE(map.ok()) << map.status();
    const Camera& out = map->output();
    double worst = 0;
    int checked = 0;
    for (int y = 0; y < out.height; y += 3) {
      for (int x = 0; x < out.width; x += 3) {
        const auto sampled = map->SourcePixel(x, y);
        const auto exact = lens.ImgFromCam(
            {(x - out.params[2]) / out.params[0], (y - out.params[3]) / out.params[1], 1});
        ASSERT_TRUE(exact.has_value());
        const bool inside = (*exact)[0] > 0.5 && (*exact)[1] > 0.5 &&
                            (*exact)[0] < lens.width - 1.5 && (*exact)[1] < lens.height - 1.5;
        if (!inside) continue;
        ASSERT_TRUE(sampled.has_value()) << x << "," << y;
        worst = std::max(
            {worst, std::abs((*sampled)[0] - (*exact)[0]), std::abs((*sampled)[1] - (*exact)[1])});
        ++checked;
      }
    }
    EXPECT_GT(checked, 25000);
    EXPECT_LE(worst, 1.0 / 64 + 1e-9) << geometry::ModelName(lens.model);
  }
}

// Bilinear interpolation of the map's source positions at output (u, v).
std::optional<std::array<double, 2>> InterpolatedSource(const UndistortMap& map, double u,
                                                        double v) {
  const int x0 = int(std::floor(u)), y0 = int(std::floor(v));
  const double a = u - x0, b = v - y0;
  const auto p00 = map.SourcePixel(x0, y0), p01 = map.SourcePixel(x0 + 1, y0);
  const auto p10 = map.SourcePixel(x0, y0 + 1), p11 = map.SourcePixel(x0 + 1, y0 + 1);
  if (!p00 || !p01 || !p10 || !p11) return std::nullopt;
  std::array<double, 2> s;
  for (int i = 0; i < 2; ++i) {
    s[size_t(i)] = (1 - b) * ((1 - a) * (*p00)[size_t(i)] + a * (*p01)[size_t(i)]) +
                   b * ((1 - a) * (*p10)[size_t(i)] + a * (*p11)[size_t(i)]);
  }
  return s;
}

// The output position whose interpolated source position is `source`, by
// Newton's method on the map alone.
std::optional<std::array<double, 2>> OutputPixelOf(const UndistortMap& map,
                                                   const std::array<double, 2>& source,
                                                   std::array<double, 2> guess) {
  for (int iter = 0; iter < 30; ++iter) {
    const auto s = InterpolatedSource(map, guess[0], guess[1]);
    constexpr double kStep = 1e-3;
    const auto sx = InterpolatedSource(map, guess[0] + kStep, guess[1]);
    const auto sy = InterpolatedSource(map, guess[0], guess[1] + kStep);
    if (!s || !sx || !sy) return std::nullopt;
    const double j00 = ((*sx)[0] - (*s)[0]) / kStep, j10 = ((*sx)[1] - (*s)[1]) / kStep;
    const double j01 = ((*sy)[0] - (*s)[0]) / kStep, j11 = ((*sy)[1] - (*s)[1]) / kStep;
    const double ex = source[0] - (*s)[0], ey = source[1] - (*s)[1];
    const double det = j00 * j11 - j01 * j10;
    guess[0] += (j11 * ex - j01 * ey) / det;
    guess[1] += (-j10 * ex + j00 * ey) / det;
    if (std::hypot(ex, ey) < 1e-9) break;
  }
  return guess;
}

// Largest distance of `points` from their total-least-squares line.
double LineFitResidual(const std::vector<std::array<double, 2>>& points) {
  double mx = 0, my = 0;
  for (const auto& p : points) mx += p[0], my += p[1];
  mx /= double(points.size());
  my /= double(points.size());
  double sxx = 0, sxy = 0, syy = 0;
  for (const auto& p : points) {
    sxx += (p[0] - mx) * (p[0] - mx);
    sxy += (p[0] - mx) * (p[1] - my);
    syy += (p[1] - my) * (p[1] - my);
  }
  // Normal of the line: eigenvector of the smaller eigenvalue.
  const double angle = 0.5 * std::atan2(2 * sxy, sxx - syy);
  const double nx = -std::sin(angle), ny = std::cos(angle);
  double worst = 0;
  for (const auto& p : points)
    worst = std::max(worst, std::abs((p[0] - mx) * nx + (p[1] - my) * ny));
  return worst;
}

TEST(UndistortMap, StraightWorldLinesComeOutStraight) {
  const Camera lens = BarrelLens();
  auto map = UndistortMap::Create(lens, {.balance = 0});
  ASSERT_TRUE(map.ok()) << map.status();
  const Camera& out = map->output();
  // Lines (ends at normalised x, y and depth z) near the top, bottom and left
  // edges and across a corner, where the lens bends them most.
  const std::array<std::array<double, 6>, 4> lines{{
      {-0.95, -0.45, 2, 0.95, -0.44, 2.5},
      {-0.95, 0.46, 2.2, 0.95, 0.45, 2},
      {-0.92, -0.45, 2, -0.90, 0.45, 1.5},
      {-0.98, -0.05, 2, -0.35, -0.50, 3},
  }};
  for (const auto& line : lines) {
    std::vector<std::array<double, 2>> in_source, in_output;
    for (int i = 0; i <= 60; ++i) {
      const double t = i / 60.0;
      const std::array<double, 3> a = {line[0] * line[2], line[1] * line[2], line[2]};
      const std::array<double, 3> b = {line[3] * line[5], line[4] * line[5], line[5]};
      const std::array<double, 3> point = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]),
                                           a[2] + t * (b[2] - a[2])};
      const auto pixel = lens.ImgFromCam(point);
      ASSERT_TRUE(pixel.has_value());
      // A starting point only; the answer is the map's.
      const std::array<double, 2> guess = {out.params[0] * point[0] / point[2] + out.params[2],
                                           out.params[1] * point[1] / point[2] + out.params[3]};
      const auto undistorted = OutputPixelOf(*map, *pixel, guess);
      if (!undistorted) continue;  // outside the balance-0 view
      in_source.push_back(*pixel);
      in_output.push_back(*undistorted);
    }
    ASSERT_GT(in_output.size(), 30u);
    // The lens really bends it, and the map really straightens it.
    EXPECT_GT(LineFitResidual(in_source), 3.0);
    EXPECT_LT(LineFitResidual(in_output), 0.05);
    std::printf("line bent by %.2f px in the source, straight to %.4f px after\n",
                LineFitResidual(in_source), LineFitResidual(in_output));
  }
}

TEST(UndistortMap, BalanceZeroShowsNoBlack) {
  for (const Camera& lens : {BarrelLens(), FisheyeLens()}) {
    auto map = UndistortMap::Create(lens, {.balance = 0});
    ASSERT_TRUE(map.ok()) << map.status();
    // Every output pixel samples the source: no zero in the output of a
    // source without zeros.
    const cv::Mat image(lens.height, lens.width, CV_8UC1, cv::Scalar(200));
    auto out = map->Apply(ToFrame(image));
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_EQ(cv::countNonZero(ToMat(*out) != 200), 0) << geometry::ModelName(lens.model);
  }
}

TEST(UndistortMap, BalanceOneKeepsEverySourceCorner) {
  for (const Camera& lens : {BarrelLens(), FisheyeLens()}) {
    auto map = UndistortMap::Create(lens, {.balance = 1});
    ASSERT_TRUE(map.ok()) << map.status();
    const Camera& out = map->output();
    // Geometrically: the corners of the source area land inside the output.
    for (double u : {-0.5, lens.width - 0.5}) {
      for (double v : {-0.5, lens.height - 0.5}) {
        const auto ray = lens.CamFromImg({u, v});
        ASSERT_TRUE(ray.has_value());
        const double x = out.params[0] * (*ray)[0] + out.params[2];
        const double y = out.params[1] * (*ray)[1] + out.params[3];
        EXPECT_GE(x, -0.5 - 1e-6) << u << "," << v;
        EXPECT_LE(x, out.width - 0.5 + 1e-6) << u << "," << v;
        EXPECT_GE(y, -0.5 - 1e-6) << u << "," << v;
        EXPECT_LE(y, out.height - 0.5 + 1e-6) << u << "," << v;
      }
    }
    // In the pixels: bright corner patches of the source all show up, in
    // their own quadrant of the output.
    cv::Mat image(lens.height, lens.width, CV_8UC1, cv::Scalar(0));
    for (int x : {0, lens.width - 8}) {
      for (int y : {0, lens.height - 8}) image(cv::Rect(x, y, 8, 8)) = 255;
    }
    auto undistorted = map->Apply(ToFrame(image));
    ASSERT_TRUE(undistorted.ok()) << undistorted.status();
    const cv::Mat result = ToMat(*undistorted);
    for (int qx : {0, 1}) {
      for (int qy : {0, 1}) {
        const cv::Rect quadrant(qx * out.width / 2, qy * out.height / 2, out.width / 2,
                                out.height / 2);
        EXPECT_GT(cv::countNonZero(result(quadrant) > 128), 4) << qx << "," << qy;
      }
    }
    // And a barrel lens seen whole leaves black around it.
    EXPECT_FALSE(map->SourcePixel(0, 0).has_value());
  }
}

TEST(UndistortMap, ThreadsAndSimdGiveIdenticalBytes) {
  for (const Camera& lens : {BarrelLens(), FisheyeLens()}) {
    auto map = UndistortMap::Create(lens, {.balance = 0.6});
    ASSERT_TRUE(map.ok()) << map.status();
    for (int channels : {1, 3}) {
      const Frame in = ToFrame(Texture(lens.width, lens.height, channels, 5));
      auto reference = map->Apply(in, {.threads = 1, .use_simd = false});
      ASSERT_TRUE(reference.ok()) << reference.status();
      for (int threads : {1, 2, 3}) {
        for (bool simd : {false, true}) {
          auto out = map->Apply(in, {.threads = threads, .use_simd = simd});
          ASSERT_TRUE(out.ok()) << out.status();
          ASSERT_EQ(out->size_bytes, reference->size_bytes);
          EXPECT_EQ(std::memcmp(out->data.get(), reference->data.get(), out->size_bytes), 0)
              << channels << " channels, " << threads << " threads, simd " << simd;
        }
      }
    }
  }
}

TEST(UndistortMap, ConcurrentAppliesAndMovesGiveTheSameBytes) {
  const Camera lens = BarrelLens();
  auto created = UndistortMap::Create(lens, {.balance = 0.2, .width = 640, .height = 360});
  ASSERT_TRUE(created.ok()) << created.status();
  const Frame in = ToFrame(Texture(lens.width, lens.height, 1, 4));
  auto reference = created->Apply(in, {.threads = 2});
  ASSERT_TRUE(reference.ok()) << reference.status();
  // Moved with its helper threads running: they move along.
  const UndistortMap map = *std::move(created);
  std::atomic<int> mismatches = 0;
  auto apply_many = [&] {
    for (int i = 0; i < 50; ++i) {
      auto out = map.Apply(in, {.threads = 2});
      if (!out.ok() ||
          std::memcmp(out->data.get(), reference->data.get(), reference->size_bytes) != 0) {
        ++mismatches;
      }
    }
  };
  std::thread other(apply_many);
  apply_many();
  other.join();
  EXPECT_EQ(mismatches, 0);
}

TEST(UndistortMap, PaddedRowsGiveTheSamePixels) {
  const Camera lens = BarrelLens();
  auto map = UndistortMap::Create(lens, {.balance = 0.3});
  ASSERT_TRUE(map.ok()) << map.status();
  const cv::Mat image = Texture(lens.width, lens.height, 3, 9);
  const int stride = lens.width * 3 + 64;
  std::vector<uint8_t> padded(size_t(stride) * size_t(lens.height), 77);
  for (int y = 0; y < lens.height; ++y) {
    std::memcpy(padded.data() + size_t(y) * size_t(stride), image.ptr(y), size_t(lens.width) * 3);
  }
  auto in = Frame::FromBytes(lens.width, lens.height, PixelFormat::kBgr8, padded, stride);
  ASSERT_TRUE(in.ok()) << in.status();
  auto from_padded = map->Apply(*in);
  auto from_packed = map->Apply(ToFrame(image));
  ASSERT_TRUE(from_padded.ok()) << from_padded.status();
  ASSERT_TRUE(from_packed.ok()) << from_packed.status();
  EXPECT_EQ(cv::norm(ToMat(*from_padded), ToMat(*from_packed), cv::NORM_INF), 0);
}

TEST(UndistortMap, OutputKeepsFrameMetadataAndUsesThePool) {
  const Camera lens = BarrelLens();
  auto map = UndistortMap::Create(lens, {.balance = 0, .width = 800, .height = 450});
  ASSERT_TRUE(map.ok()) << map.status();
  Frame in = ToFrame(Texture(lens.width, lens.height, 1, 1));
  in.sequence = 42;
  in.device_timestamp_ns = 123;
  in.host_timestamp_ns = 456;
  auto pool = drivers::BufferPool::Create();
  auto out = map->Apply(in, {.threads = 2, .pool = pool.get()});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->width, 800);
  EXPECT_EQ(out->height, 450);
  EXPECT_EQ(out->stride, 800);
  EXPECT_EQ(out->format, PixelFormat::kMono8);
  EXPECT_EQ(out->sequence, 42u);
  EXPECT_EQ(out->device_timestamp_ns, 123);
  EXPECT_EQ(out->host_timestamp_ns, 456);
  EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  *out = Frame{};
  EXPECT_EQ(pool->OutstandingBuffers(), 0u);
  EXPECT_EQ(pool->FreeBuffers(), 1u);
}

TEST(UndistortMap, RejectsOtherFormatsSizesAndThreadCounts) {
  const Camera lens = BarrelLens();
  auto map = UndistortMap::Create(lens);
  ASSERT_TRUE(map.ok()) << map.status();
  for (PixelFormat format :
       {PixelFormat::kRgb8, PixelFormat::kMono16, PixelFormat::kYuyv, PixelFormat::kBayerRggb8}) {
    std::vector<uint8_t> bytes(size_t(drivers::PackedStride(format, lens.width)) *
                               size_t(lens.height));
    auto in = Frame::FromBytes(lens.width, lens.height, format, bytes);
    ASSERT_TRUE(in.ok());
    EXPECT_EQ(map->Apply(*in).status().code(), absl::StatusCode::kInvalidArgument)
        << drivers::PixelFormatName(format);
  }
  const Frame small = ToFrame(cv::Mat(lens.height / 2, lens.width / 2, CV_8UC1, cv::Scalar(9)));
  EXPECT_EQ(map->Apply(small).status().code(), absl::StatusCode::kInvalidArgument);
  const Frame right = ToFrame(cv::Mat(lens.height, lens.width, CV_8UC1, cv::Scalar(9)));
  EXPECT_TRUE(map->Apply(right).ok());
  EXPECT_EQ(map->Apply(right, {.threads = 0}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map->Apply(right, {.threads = 9}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(UndistortMap, RejectsBadBalanceSizeAndOutputModel) {
  const Camera lens = BarrelLens();
  EXPECT_EQ(UndistortedCamera(lens, {.balance = -0.1}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(UndistortedCamera(lens, {.balance = 1.5}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(UndistortedCamera(lens, {.balance = NAN}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(UndistortedCamera(lens, {.width = -1}).status().code(),
            absl::StatusCode::kInvalidArgument);
  // The output must be an ideal pinhole.
  EXPECT_EQ(UndistortMap::Create(lens, lens).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(UndistortedCamera, BalanceWidensTheViewMonotonically) {
  const Camera lens = BarrelLens();
  double previous_focal = std::numeric_limits<double>::infinity();
  for (double balance : {0.0, 0.25, 0.5, 0.75, 1.0}) {
    auto camera = UndistortedCamera(lens, {.balance = balance});
    ASSERT_TRUE(camera.ok()) << camera.status();
    EXPECT_EQ(camera->model, ModelId::kPinhole);
    EXPECT_EQ(camera->width, lens.width);
    EXPECT_EQ(camera->height, lens.height);
    // Square output pixels when the source's are (fy / fx kept).
    EXPECT_NEAR(camera->params[1] / camera->params[0], lens.params[1] / lens.params[0], 1e-12);
    EXPECT_LT(camera->params[0], previous_focal) << balance;
    previous_focal = camera->params[0];
  }
}

}  // namespace
}  // namespace iris::calib
