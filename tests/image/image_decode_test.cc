// The image decoder of uploads and image folders: sizes from the libraries'
// own header reads, limits before allocation, corrupt and truncated files,
// cancellation between rows, and the shared memory budget.
#include <gtest/gtest.h>

#include <atomic>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "hostile_images.h"
#include "iris/image/decode.h"

namespace iris::image {
namespace {

using iris::testing::JpegWithHiddenSof;
using iris::testing::PeakRssGrowthMiB;
using iris::testing::PngDeclaring;
using iris::testing::PngOfZeros;

std::vector<uint8_t> Encode(const cv::Mat& mat, const std::string& ext,
                            const std::vector<int>& params = {}) {
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(ext, mat, bytes, params));
  return bytes;
}

// A grey test card: gradients and noise, so that the codecs have work.
cv::Mat Card(int width, int height, int type = CV_8UC1) {
  cv::Mat card(height, width, type);
  cv::randu(card, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(card, card, cv::Size(5, 5), 1.5);
  return card;
}

TEST(ImageDecode, DecodesPngAndJpegToTheGreyOpenCvReads) {
  for (int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3}) {
    const cv::Mat card = Card(321, 240, type);
    const std::vector<uint8_t> png = Encode(card, ".png");
    absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(png);
    ASSERT_TRUE(grey.ok()) << grey.status();
    const cv::Mat expected = cv::imdecode(png, cv::IMREAD_GRAYSCALE);
    ASSERT_EQ(grey->width, 321);
    ASSERT_EQ(grey->height, 240);
    const cv::Mat got(grey->height, grey->width, CV_8UC1, grey->pixels.data());
    EXPECT_LE(cv::norm(got, expected, cv::NORM_INF), 1) << "type " << type;
  }
  {  // 1 bit per pixel
    cv::Mat bilevel;
    cv::threshold(Card(100, 60), bilevel, 128, 255, cv::THRESH_BINARY);
    const std::vector<uint8_t> png = Encode(bilevel, ".png", {cv::IMWRITE_PNG_BILEVEL, 1});
    absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(png);
    ASSERT_TRUE(grey.ok()) << grey.status();
    const cv::Mat got(grey->height, grey->width, CV_8UC1, grey->pixels.data());
    EXPECT_EQ(cv::norm(got, cv::imdecode(png, cv::IMREAD_GRAYSCALE), cv::NORM_INF), 0);
  }
  for (const std::vector<int>& params :
       {std::vector<int>{}, std::vector<int>{cv::IMWRITE_JPEG_PROGRESSIVE, 1}}) {
    const std::vector<uint8_t> jpeg = Encode(Card(320, 241, CV_8UC3), ".jpg", params);
    absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(jpeg);
    ASSERT_TRUE(grey.ok()) << grey.status();
    const cv::Mat expected = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
    const cv::Mat got(grey->height, grey->width, CV_8UC1, grey->pixels.data());
    EXPECT_LE(cv::norm(got, expected, cv::NORM_INF), 1);
  }
}

TEST(ImageDecode, ReadsTheJpegSizeLibjpegDecodesNotAFakeSofBehindATemMarker) {
  const std::vector<uint8_t> real = Encode(cv::Mat::zeros(3000, 4000, CV_8UC1), ".jpg");
  const std::vector<uint8_t> hostile = JpegWithHiddenSof(real);
  // libjpeg itself decodes the real frame of the crafted file.
  const cv::Mat decoded = cv::imdecode(hostile, cv::IMREAD_GRAYSCALE);
  ASSERT_EQ(decoded.cols, 4000);
  ASSERT_EQ(decoded.rows, 3000);
  absl::StatusOr<ImageHeader> header = ReadImageHeader(hostile);
  ASSERT_TRUE(header.ok()) << header.status();
  EXPECT_EQ(header->format, ImageFormat::kJpeg);
  EXPECT_EQ(header->width, 4000);
  EXPECT_EQ(header->height, 3000);
  absl::StatusOr<GreyImageBuffer> refused = DecodeGrey(hostile, {.max_pixels = 1'000'000});
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
}

TEST(ImageDecode, RefusesAHugeDeclaredPngBeforeAllocatingIt) {
  const std::vector<uint8_t> bomb = PngOfZeros(10000, 10000);  // 100 MP in ~100 KB
  ASSERT_LT(bomb.size(), 200'000u);
  absl::StatusOr<GreyImageBuffer> grey;
  const double grown_mib = PeakRssGrowthMiB([&] { grey = DecodeGrey(bomb); });
  EXPECT_EQ(grey.status().code(), absl::StatusCode::kResourceExhausted) << grey.status();
  EXPECT_NE(grey.status().message().find("10000x10000"), std::string_view::npos) << grey.status();
  EXPECT_LT(grown_mib, 20);
}

TEST(ImageDecode, MaximalPngDimensionsAreRefusedWithoutOverflow) {
  const std::vector<uint8_t> small = Encode(Card(16, 16), ".png");
  // 0xFFFFFFFF is beyond PNG's 2^31 - 1: corrupt, as libpng says.
  const std::vector<uint8_t> beyond = PngDeclaring(small, 0xFFFFFFFF, 0xFFFFFFFF);
  absl::StatusOr<ImageHeader> header = ReadImageHeader(beyond);
  EXPECT_EQ(header.status().code(), absl::StatusCode::kInvalidArgument) << header.status();
  EXPECT_NE(header.status().message().find("out of range"), std::string_view::npos)
      << header.status();
  // The largest legal size: its product is computed in range and refused.
  const std::vector<uint8_t> largest = PngDeclaring(small, 0x7FFFFFFF, 0x7FFFFFFF);
  header = ReadImageHeader(largest);
  ASSERT_TRUE(header.ok()) << header.status();
  EXPECT_EQ(header->Pixels(), int64_t(0x7FFFFFFF) * 0x7FFFFFFF);
  EXPECT_EQ(DecodeGrey(largest).status().code(), absl::StatusCode::kResourceExhausted);
}

TEST(ImageDecode, TruncatedAndCorruptFilesAreInvalidArgument) {
  const cv::Mat card = Card(640, 480);
  const std::vector<uint8_t> jpeg = Encode(card, ".jpg");
  const std::vector<uint8_t> jpeg_cut(jpeg.begin(), jpeg.begin() + jpeg.size() * 3 / 10);
  absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(jpeg_cut);
  EXPECT_EQ(grey.status().code(), absl::StatusCode::kInvalidArgument) << grey.status();
  EXPECT_NE(grey.status().message().find("Premature end"), std::string_view::npos) << grey.status();

  const std::vector<uint8_t> png = Encode(card, ".png");
  const std::vector<uint8_t> png_cut(png.begin(), png.begin() + png.size() / 2);
  grey = DecodeGrey(png_cut);
  EXPECT_EQ(grey.status().code(), absl::StatusCode::kInvalidArgument) << grey.status();
  EXPECT_NE(grey.status().message().find("truncated"), std::string_view::npos) << grey.status();

  std::vector<uint8_t> png_flipped = png;
  png_flipped[png.size() / 2] ^= 0xFF;  // inside IDAT: the CRC no longer matches
  EXPECT_EQ(DecodeGrey(png_flipped).status().code(), absl::StatusCode::kInvalidArgument);

  const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
  EXPECT_EQ(ReadImageHeader(text).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeGrey(text).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeGrey({}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ImageDecode, CancellationStopsTheDecodeWithinAFewRows) {
  const cv::Mat card = Card(4000, 3000);
  const std::vector<std::pair<std::string, std::vector<uint8_t>>> files = {
      {"png", Encode(card, ".png")},
      {"jpeg", Encode(card, ".jpg")},
      {"progressive jpeg", Encode(card, ".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1})}};
  for (const auto& [what, bytes] : files) {
    std::atomic<int> polls{0};
    // Cancelled once a few rows are in, as a client that goes away mid-call.
    const DecodeLimits limits{.cancelled = [&] { return ++polls > 3; }};
    absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(bytes, limits);
    EXPECT_EQ(grey.status().code(), absl::StatusCode::kCancelled) << what << ": " << grey.status();
    // It stopped at the first poll that said so (polls come every 16 rows
    // of a PNG, every row of a JPEG).
    EXPECT_EQ(polls.load(), 4) << what;
    // Not cancelled: the same file decodes whole.
    EXPECT_TRUE(DecodeGrey(bytes, {.cancelled = [] { return false; }}).ok()) << what;
  }
}

TEST(ImageDecode, MemoryBudgetRefusesAtOnceWhatDoesNotFitAndFreesOnRelease) {
  MemoryBudget budget(100);
  absl::StatusOr<MemoryBudget::Lease> first = budget.Reserve(60);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(budget.in_use(), 60);
  EXPECT_EQ(budget.Reserve(50).status().code(), absl::StatusCode::kResourceExhausted);
  {
    absl::StatusOr<MemoryBudget::Lease> second = budget.Reserve(40);
    ASSERT_TRUE(second.ok());
    EXPECT_EQ(budget.in_use(), 100);
  }
  EXPECT_EQ(budget.in_use(), 60);
  MemoryBudget::Lease moved = *std::move(first);
  EXPECT_EQ(budget.in_use(), 60);
  moved = MemoryBudget::Lease();
  EXPECT_EQ(budget.in_use(), 0);
  EXPECT_TRUE(budget.Reserve(100).ok());
}

}  // namespace
}  // namespace iris::image
