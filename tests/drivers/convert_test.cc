#include "iris/drivers/convert.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "iris/drivers/frame.h"

namespace iris::drivers {
namespace {

constexpr int kWidth = 64;
constexpr int kHeight = 48;

Frame MakeFrame(int width, int height, PixelFormat format, const std::vector<uint8_t>& bytes,
                int stride = 0) {
  auto frame = Frame::FromBytes(width, height, format, bytes, stride);
  EXPECT_TRUE(frame.ok()) << frame.status();
  return *frame;
}

// Smooth ramps, so that interpolating formats (Bayer, chroma subsampling,
// JPEG) stay close to the truth.
Frame GreyRamp() {
  std::vector<uint8_t> pixels(kWidth * kHeight);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) pixels[y * kWidth + x] = uint8_t(20 + 2 * x + y);
  return MakeFrame(kWidth, kHeight, PixelFormat::kMono8, pixels);
}

Frame ColourRamp() {
  std::vector<uint8_t> pixels(kWidth * kHeight * 3);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      uint8_t* bgr = &pixels[(y * kWidth + x) * 3];
      bgr[0] = uint8_t(30 + 2 * x);
      bgr[1] = uint8_t(40 + 3 * y);
      bgr[2] = uint8_t(200 - x - y);
    }
  }
  return MakeFrame(kWidth, kHeight, PixelFormat::kBgr8, pixels);
}

Frame Uniform(int width, int height, uint8_t b, uint8_t g, uint8_t r) {
  std::vector<uint8_t> pixels;
  for (int i = 0; i < width * height; ++i) pixels.insert(pixels.end(), {b, g, r});
  return MakeFrame(width, height, PixelFormat::kBgr8, pixels);
}

// A header over a Mono8 or Bgr8 frame's pixels.
cv::Mat MatOf(const Frame& frame) {
  const int type = frame.format == PixelFormat::kBgr8 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(frame.height, frame.width, type, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride));
}

// Largest difference of any channel, `border` pixels in from the edges.
int MaxDifference(const cv::Mat& a, const cv::Mat& b, int border = 0) {
  const cv::Rect interior(border, border, a.cols - 2 * border, a.rows - 2 * border);
  cv::Mat diff;
  cv::absdiff(a(interior), b(interior), diff);
  double max = 0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &max);
  return int(max);
}

cv::Mat GreyOf(const Frame& bgr) {
  cv::Mat grey;
  cv::cvtColor(MatOf(bgr), grey, cv::COLOR_BGR2GRAY);
  return grey;
}

cv::Mat BgrOf(const cv::Mat& grey) {
  cv::Mat bgr;
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

bool IsBayer(PixelFormat format) {
  return format == PixelFormat::kBayerRggb8 || format == PixelFormat::kBayerBggr8 ||
         format == PixelFormat::kBayerGrbg8 || format == PixelFormat::kBayerGbrg8;
}

struct Tolerance {
  int grey;    // grey ramp -> format -> ToMono8
  int colour;  // colour ramp -> format -> ToBgr8
  int border;  // pixels at the edges left out (demosaicing extrapolates there)
};

Tolerance ToleranceFor(PixelFormat format) {
  if (format == PixelFormat::kYuyv) return {1, 3, 0};
  if (format == PixelFormat::kMjpeg) return {2, 6, 0};
  if (IsBayer(format)) return {2, 2, 2};
  return {0, 0, 0};  // lossless
}

class RoundTrip : public testing::TestWithParam<PixelFormat> {};

TEST_P(RoundTrip, GreyComesBackThroughToMono8) {
  const Frame grey = GreyRamp();
  auto encoded = EncodeAs(grey, GetParam());
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  EXPECT_EQ(encoded->format, GetParam());
  auto decoded = ToMono8(*encoded);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  ASSERT_EQ(decoded->format, PixelFormat::kMono8);
  ASSERT_EQ(decoded->width, kWidth);
  ASSERT_EQ(decoded->height, kHeight);
  ASSERT_EQ(decoded->stride, kWidth);
  const Tolerance tolerance = ToleranceFor(GetParam());
  EXPECT_LE(MaxDifference(MatOf(*decoded), MatOf(grey), tolerance.border), tolerance.grey);
}

TEST_P(RoundTrip, ColourComesBackThroughToBgr8) {
  const Frame colour = ColourRamp();
  auto encoded = EncodeAs(colour, GetParam());
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  auto decoded = ToBgr8(*encoded);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  ASSERT_EQ(decoded->format, PixelFormat::kBgr8);
  ASSERT_EQ(decoded->stride, 3 * kWidth);
  ASSERT_EQ(decoded->size_bytes, size_t(3 * kWidth * kHeight));
  const Tolerance tolerance = ToleranceFor(GetParam());
  const bool grey_format = GetParam() == PixelFormat::kMono8 || GetParam() == PixelFormat::kMono16;
  // Grey formats keep the luma only.
  const cv::Mat expected = grey_format ? BgrOf(GreyOf(colour)) : MatOf(colour);
  EXPECT_LE(MaxDifference(MatOf(*decoded), expected, tolerance.border), tolerance.colour);
}

TEST_P(RoundTrip, ColourGivesItsLumaThroughToMono8) {
  const Frame colour = ColourRamp();
  auto encoded = EncodeAs(colour, GetParam());
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  auto decoded = ToMono8(*encoded);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  const Tolerance tolerance = ToleranceFor(GetParam());
  // ToMono8 agrees with the grey of ToBgr8, whatever the format.
  EXPECT_LE(MaxDifference(MatOf(*decoded), GreyOf(colour), tolerance.border),
            std::max(tolerance.grey, tolerance.colour) + 1);
}

TEST_P(RoundTrip, KeepsSequenceAndTimestamps) {
  Frame colour = ColourRamp();
  colour.sequence = 1234;
  colour.device_timestamp_ns = 5'000'000'001;
  colour.host_timestamp_ns = 7'000'000'003;
  auto encoded = EncodeAs(colour, GetParam());
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  for (const auto& decoded : {ToMono8(*encoded), ToBgr8(*encoded)}) {
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->sequence, 1234u);
    EXPECT_EQ(decoded->device_timestamp_ns, 5'000'000'001);
    EXPECT_EQ(decoded->host_timestamp_ns, 7'000'000'003);
  }
  EXPECT_EQ(encoded->sequence, 1234u);
}

// The formats with rows: all but MJPEG.
class RowLayout : public testing::TestWithParam<PixelFormat> {};

// A copy of `frame` whose rows are `padding` bytes longer, filled with junk.
Frame Padded(const Frame& frame, int padding, bool trim_last_row = false) {
  const int stride = frame.stride + padding;
  std::vector<uint8_t> bytes(size_t(stride) * frame.height, 0xEE);
  for (int y = 0; y < frame.height; ++y)
    std::copy(frame.Row(y), frame.Row(y) + frame.stride, bytes.begin() + y * stride);
  Frame padded = MakeFrame(frame.width, frame.height, frame.format, bytes, stride);
  if (trim_last_row) padded.size_bytes -= padding;
  return padded;
}

TEST_P(RowLayout, HonoursStridePadding) {
  auto packed = EncodeAs(ColourRamp(), GetParam());
  ASSERT_TRUE(packed.ok()) << packed.status();
  ASSERT_EQ(packed->stride, PackedStride(GetParam(), kWidth));
  for (const bool trim_last_row : {false, true}) {
    SCOPED_TRACE(trim_last_row ? "last row unpadded" : "every row padded");
    const Frame padded = Padded(*packed, 8, trim_last_row);
    auto mono = ToMono8(padded);
    auto bgr = ToBgr8(padded);
    ASSERT_TRUE(mono.ok()) << mono.status();
    ASSERT_TRUE(bgr.ok()) << bgr.status();
    EXPECT_EQ(mono->stride, kWidth);
    EXPECT_EQ(bgr->stride, 3 * kWidth);
    EXPECT_EQ(MaxDifference(MatOf(*mono), MatOf(*ToMono8(*packed))), 0);
    EXPECT_EQ(MaxDifference(MatOf(*bgr), MatOf(*ToBgr8(*packed))), 0);
  }
}

TEST_P(RoundTrip, EncodesFromPaddedRows) {
  auto from_packed = EncodeAs(ColourRamp(), GetParam());
  auto from_padded = EncodeAs(Padded(ColourRamp(), 5), GetParam());
  ASSERT_TRUE(from_packed.ok()) << from_packed.status();
  ASSERT_TRUE(from_padded.ok()) << from_padded.status();
  ASSERT_EQ(from_padded->size_bytes, from_packed->size_bytes);
  EXPECT_EQ(std::vector<uint8_t>(from_padded->Bytes().begin(), from_padded->Bytes().end()),
            std::vector<uint8_t>(from_packed->Bytes().begin(), from_packed->Bytes().end()));
}

TEST_P(RowLayout, RejectsTruncatedBuffer) {
  auto frame = EncodeAs(GreyRamp(), GetParam());
  ASSERT_TRUE(frame.ok()) << frame.status();
  frame->size_bytes -= 1;
  for (const auto& result : {ToMono8(*frame), ToBgr8(*frame)}) {
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(result.status().message().find("bytes"), absl::string_view::npos) << result.status();
  }
}

TEST_P(RowLayout, RejectsStrideShorterThanARow) {
  auto frame = EncodeAs(GreyRamp(), GetParam());
  ASSERT_TRUE(frame.ok()) << frame.status();
  frame->stride -= 2;
  EXPECT_EQ(ToMono8(*frame).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ToBgr8(*frame).status().code(), absl::StatusCode::kInvalidArgument);
}

std::string FormatTestName(const testing::TestParamInfo<PixelFormat>& info) {
  return std::string(PixelFormatName(info.param));
}

INSTANTIATE_TEST_SUITE_P(AllFormats, RoundTrip, testing::ValuesIn(kAllPixelFormats),
                         FormatTestName);

std::vector<PixelFormat> FormatsWithRows() {
  std::vector<PixelFormat> formats;
  for (PixelFormat format : kAllPixelFormats)
    if (format != PixelFormat::kMjpeg) formats.push_back(format);
  return formats;
}

INSTANTIATE_TEST_SUITE_P(AllButMjpeg, RowLayout, testing::ValuesIn(FormatsWithRows()),
                         FormatTestName);

struct BayerCase {
  PixelFormat format;
  const char* pattern;  // colours of sites (0,0) (0,1) (1,0) (1,1)
};

class BayerOrder : public testing::TestWithParam<BayerCase> {};

int ChannelOf(char colour) { return colour == 'B' ? 0 : colour == 'G' ? 1 : 2; }

TEST_P(BayerOrder, EncodesEachSiteWithItsColour) {
  const Frame colour = Uniform(8, 8, 10, 20, 30);  // B, G, R
  auto mosaic = EncodeAs(colour, GetParam().format);
  ASSERT_TRUE(mosaic.ok()) << mosaic.status();
  const uint8_t bgr[3] = {10, 20, 30};
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 8; ++x) {
      const char site = GetParam().pattern[2 * (y % 2) + x % 2];
      EXPECT_EQ(mosaic->Row(y)[x], bgr[ChannelOf(site)]) << "at " << x << "," << y;
    }
  }
}

TEST_P(BayerOrder, DemosaicsPureColoursBackToThemselves) {
  const struct {
    const char* name;
    uint8_t b, g, r;
  } kColours[] = {{"red", 0, 0, 255}, {"green", 0, 255, 0}, {"blue", 255, 0, 0}};
  for (const auto& c : kColours) {
    SCOPED_TRACE(c.name);
    auto mosaic = EncodeAs(Uniform(16, 12, c.b, c.g, c.r), GetParam().format);
    ASSERT_TRUE(mosaic.ok()) << mosaic.status();
    auto bgr = ToBgr8(*mosaic);
    ASSERT_TRUE(bgr.ok()) << bgr.status();
    EXPECT_LE(MaxDifference(MatOf(*bgr), MatOf(Uniform(16, 12, c.b, c.g, c.r)), 2), 1);
  }
}

INSTANTIATE_TEST_SUITE_P(AllOrders, BayerOrder,
                         testing::Values(BayerCase{PixelFormat::kBayerRggb8, "RGGB"},
                                         BayerCase{PixelFormat::kBayerBggr8, "BGGR"},
                                         BayerCase{PixelFormat::kBayerGrbg8, "GRBG"},
                                         BayerCase{PixelFormat::kBayerGbrg8, "GBRG"}),
                         [](const testing::TestParamInfo<BayerCase>& param) {
                           return std::string(param.param.pattern);
                         });

TEST(ToBgr8, SwapsRgbChannels) {
  const Frame rgb = MakeFrame(2, 1, PixelFormat::kRgb8, {255, 0, 0, 1, 2, 3});
  auto bgr = ToBgr8(rgb);
  ASSERT_TRUE(bgr.ok()) << bgr.status();
  EXPECT_EQ(std::vector<uint8_t>(bgr->Bytes().begin(), bgr->Bytes().end()),
            (std::vector<uint8_t>{0, 0, 255, 3, 2, 1}));
}

TEST(EncodeAs, YuyvUsesBt601LimitedRange) {
  auto yuyv = EncodeAs(Uniform(2, 1, 0, 0, 255), PixelFormat::kYuyv);
  ASSERT_TRUE(yuyv.ok()) << yuyv.status();
  // Pure red in BT.601 video range: Y 81, U 90, V 240.
  EXPECT_EQ(std::vector<uint8_t>(yuyv->Bytes().begin(), yuyv->Bytes().end()),
            (std::vector<uint8_t>{81, 90, 81, 240}));
  auto white = EncodeAs(Uniform(2, 1, 255, 255, 255), PixelFormat::kYuyv);
  ASSERT_TRUE(white.ok()) << white.status();
  EXPECT_EQ(std::vector<uint8_t>(white->Bytes().begin(), white->Bytes().end()),
            (std::vector<uint8_t>{235, 128, 235, 128}));
}

TEST(ToMono8, StretchesYuyvVideoRangeToFullRange) {
  const Frame yuyv = MakeFrame(4, 1, PixelFormat::kYuyv, {16, 128, 235, 128, 126, 128, 126, 128});
  auto mono = ToMono8(yuyv);
  ASSERT_TRUE(mono.ok()) << mono.status();
  EXPECT_EQ(std::vector<uint8_t>(mono->Bytes().begin(), mono->Bytes().end()),
            (std::vector<uint8_t>{0, 255, 128, 128}));
  // ... as ToBgr8 does.
  auto bgr = ToBgr8(yuyv);
  ASSERT_TRUE(bgr.ok()) << bgr.status();
  EXPECT_EQ(bgr->Row(0)[0], 0);
  EXPECT_EQ(bgr->Row(0)[3], 255);
}

TEST(ToMono8, KeepsTheHighByteOfMono16SignificantBits) {
  // Little-endian 12-bit values: 0, 16, 4095 and 5000 (above 12 bits).
  const std::vector<uint16_t> values = {0, 16, 4095, 5000};
  std::vector<uint8_t> bytes;
  for (uint16_t v : values) bytes.insert(bytes.end(), {uint8_t(v & 0xff), uint8_t(v >> 8)});
  const Frame frame = MakeFrame(4, 1, PixelFormat::kMono16, bytes);
  auto twelve = ToMono8(frame, 12);
  ASSERT_TRUE(twelve.ok()) << twelve.status();
  EXPECT_EQ(std::vector<uint8_t>(twelve->Bytes().begin(), twelve->Bytes().end()),
            (std::vector<uint8_t>{0, 1, 255, 255}));
  auto sixteen = ToMono8(frame);
  ASSERT_TRUE(sixteen.ok()) << sixteen.status();
  EXPECT_EQ(std::vector<uint8_t>(sixteen->Bytes().begin(), sixteen->Bytes().end()),
            (std::vector<uint8_t>{0, 0, 15, 19}));
  auto bgr = ToBgr8(frame, 12);
  ASSERT_TRUE(bgr.ok()) << bgr.status();
  EXPECT_EQ(bgr->Row(0)[3 * 1 + 2], 1);
}

TEST(ToMono8, RejectsMono16BitsOutsideEightToSixteen) {
  const Frame frame = MakeFrame(1, 1, PixelFormat::kMono16, {0, 0});
  EXPECT_EQ(ToMono8(frame, 7).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ToMono8(frame, 17).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ToBgr8(frame, 0).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(EncodeAs, Mono16ShiftsToSixteenSignificantBits) {
  auto mono16 = EncodeAs(MakeFrame(2, 1, PixelFormat::kMono8, {1, 255}), PixelFormat::kMono16);
  ASSERT_TRUE(mono16.ok()) << mono16.status();
  EXPECT_EQ(std::vector<uint8_t>(mono16->Bytes().begin(), mono16->Bytes().end()),
            (std::vector<uint8_t>{0x00, 0x01, 0x00, 0xff}));
}

TEST(ToMono8, SharesPixelsOfAPackedMono8Frame) {
  const Frame grey = GreyRamp();
  auto mono = ToMono8(grey);
  ASSERT_TRUE(mono.ok()) << mono.status();
  EXPECT_EQ(mono->data.get(), grey.data.get());
}

TEST(Mjpeg, RejectsCorruptBytes) {
  std::mt19937 random(7);
  std::vector<uint8_t> junk(4000);
  for (uint8_t& byte : junk) byte = uint8_t(random());
  junk[0] = 0xFF;  // a JPEG start marker, then nonsense
  junk[1] = 0xD8;
  for (const auto& result : {ToMono8(MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, junk)),
                             ToBgr8(MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, junk))}) {
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument) << result.status();
  }
}

TEST(Mjpeg, RejectsTruncatedHeader) {
  auto jpeg = EncodeAs(ColourRamp(), PixelFormat::kMjpeg);
  ASSERT_TRUE(jpeg.ok()) << jpeg.status();
  Frame truncated = *jpeg;
  truncated.size_bytes = 40;
  EXPECT_EQ(ToBgr8(truncated).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Mjpeg, RejectsEmptyFrame) {
  Frame empty = MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, {});
  EXPECT_EQ(ToMono8(empty).status().code(), absl::StatusCode::kInvalidArgument);
  empty.data = nullptr;
  EXPECT_EQ(ToBgr8(empty).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Mjpeg, RejectsAnImageOfAnotherFormatThatOpenCvCouldDecode) {
  // OpenCV would decode these PNG bytes; an MJPEG frame must be a JPEG.
  auto png = EncodePng(ColourRamp());
  ASSERT_TRUE(png.ok()) << png.status();
  const Frame frame = MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, *png);
  for (const auto& result : {ToMono8(frame), ToBgr8(frame)}) {
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument) << result.status();
    EXPECT_NE(result.status().message().find("not a JPEG"), absl::string_view::npos);
  }
}

TEST(Mjpeg, RejectsImageOfAnotherSize) {
  auto jpeg = EncodeAs(ColourRamp(), PixelFormat::kMjpeg);
  ASSERT_TRUE(jpeg.ok()) << jpeg.status();
  jpeg->width = kWidth * 2;
  auto bgr = ToBgr8(*jpeg);
  EXPECT_EQ(bgr.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bgr.status().message().find("64x48"), absl::string_view::npos) << bgr.status();
}

// A JPEG whose frame header (SOF0) declares `width` x `height`: the scan
// data stays that of the 64x48 image it was encoded from.
std::vector<uint8_t> JpegDeclaring(int width, int height) {
  auto jpeg = EncodeAs(ColourRamp(), PixelFormat::kMjpeg);
  EXPECT_TRUE(jpeg.ok()) << jpeg.status();
  std::vector<uint8_t> bytes(jpeg->data.get(), jpeg->data.get() + jpeg->size_bytes);
  for (size_t i = 0; i + 9 < bytes.size(); ++i) {
    if (bytes[i] == 0xFF && bytes[i + 1] == 0xC0) {  // SOF0: length, precision, height, width
      bytes[i + 5] = uint8_t(height >> 8);
      bytes[i + 6] = uint8_t(height);
      bytes[i + 7] = uint8_t(width >> 8);
      bytes[i + 8] = uint8_t(width);
      return bytes;
    }
  }
  ADD_FAILURE() << "no SOF0 marker";
  return bytes;
}

TEST(Mjpeg, RejectsADeclaredSizeOtherThanTheFramesBeforeDecoding) {
  const Frame frame = MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, JpegDeclaring(11011, 63864));
  for (const auto& result : {ToMono8(frame), ToBgr8(frame)}) {
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument) << result.status();
    EXPECT_NE(result.status().message().find("11011x63864"), absl::string_view::npos)
        << result.status();
  }
}

TEST(Mjpeg, RejectsADeclaredSizeAboveFiftyMegapixelsWhenTheFrameGivesNone) {
  // 700 MP, 2 GB of colour pixels: refused from the header alone. A frame
  // without a size cannot come from Frame::FromBytes, but a driver can make
  // one by hand.
  Frame frame = MakeFrame(kWidth, kHeight, PixelFormat::kMjpeg, JpegDeclaring(11011, 63864));
  frame.width = 0;
  frame.height = 0;
  auto bgr = ToBgr8(frame);
  EXPECT_EQ(bgr.status().code(), absl::StatusCode::kInvalidArgument) << bgr.status();
  EXPECT_NE(bgr.status().message().find("above 50000000 pixels"), absl::string_view::npos)
      << bgr.status();
}

TEST(Mjpeg, LowerQualityGivesFewerBytes) {
  auto high = EncodeAs(ColourRamp(), PixelFormat::kMjpeg, 95);
  auto low = EncodeAs(ColourRamp(), PixelFormat::kMjpeg, 10);
  ASSERT_TRUE(high.ok()) << high.status();
  ASSERT_TRUE(low.ok()) << low.status();
  EXPECT_EQ(high->stride, 0);
  EXPECT_LT(low->size_bytes, high->size_bytes);
  EXPECT_EQ(EncodeAs(ColourRamp(), PixelFormat::kMjpeg, 101).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(EncodeAs, RejectsInputOtherThanMono8OrBgr8) {
  auto rgb = EncodeAs(ColourRamp(), PixelFormat::kRgb8);
  ASSERT_TRUE(rgb.ok()) << rgb.status();
  EXPECT_EQ(EncodeAs(*rgb, PixelFormat::kMono8).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Yuyv, RejectsOddWidth) {
  const Frame odd = MakeFrame(3, 2, PixelFormat::kMono8, std::vector<uint8_t>(6, 100));
  EXPECT_EQ(EncodeAs(odd, PixelFormat::kYuyv).status().code(), absl::StatusCode::kInvalidArgument);
  const Frame yuyv = MakeFrame(3, 1, PixelFormat::kYuyv, std::vector<uint8_t>(6, 100));
  EXPECT_EQ(ToBgr8(yuyv).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Resize, AveragesTheSourcePixelsEachOutputPixelCovers) {
  // 4x2 grey halving to 2x1: each output pixel is the mean of a 2x2 block.
  const Frame grey =
      MakeFrame(4, 2, PixelFormat::kMono8, {10, 20, 100, 200, 30, 40, 100, 200}, /*stride=*/0);
  auto half = Resize(grey, 2, 1);
  ASSERT_TRUE(half.ok()) << half.status();
  EXPECT_EQ(half->format, PixelFormat::kMono8);
  EXPECT_EQ(half->width, 2);
  EXPECT_EQ(half->height, 1);
  EXPECT_EQ(half->stride, 2);
  EXPECT_EQ(half->Row(0)[0], 25);
  EXPECT_EQ(half->Row(0)[1], 150);
}

TEST(Resize, MatchesOpenCvAreaScalingAndKeepsTheMetadata) {
  Frame colour = Padded(ColourRamp(), 5);
  colour.sequence = 41;
  colour.device_timestamp_ns = 1234;
  colour.host_timestamp_ns = 5678;
  auto scaled = Resize(colour, 24, 18);
  ASSERT_TRUE(scaled.ok()) << scaled.status();
  EXPECT_EQ(scaled->format, PixelFormat::kBgr8);
  EXPECT_EQ(scaled->stride, 24 * 3);
  EXPECT_EQ(scaled->size_bytes, size_t(24 * 3 * 18));
  EXPECT_EQ(scaled->sequence, 41u);
  EXPECT_EQ(scaled->device_timestamp_ns, 1234);
  EXPECT_EQ(scaled->host_timestamp_ns, 5678);
  cv::Mat expected;
  cv::resize(MatOf(colour), expected, cv::Size(24, 18), 0, 0, cv::INTER_AREA);
  EXPECT_EQ(MaxDifference(MatOf(*scaled), expected), 0);
}

TEST(Resize, RejectsOtherFormatsAndEmptySizes) {
  auto rgb = EncodeAs(ColourRamp(), PixelFormat::kRgb8);
  ASSERT_TRUE(rgb.ok()) << rgb.status();
  EXPECT_EQ(Resize(*rgb, 8, 8).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Resize(GreyRamp(), 0, 8).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(EncodePng, DecodesBackToTheSamePixels) {
  for (const Frame& frame : {GreyRamp(), ColourRamp()}) {
    auto file = EncodePng(frame);
    ASSERT_TRUE(file.ok()) << file.status();
    const cv::Mat decoded = cv::imdecode(*file, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(decoded.channels(), frame.format == PixelFormat::kBgr8 ? 3 : 1);
    EXPECT_EQ(MaxDifference(decoded, MatOf(frame)), 0);
  }
}

TEST(EncodePng, HigherCompressionGivesFewerBytes) {
  auto fast = EncodePng(ColourRamp(), 0);
  auto small = EncodePng(ColourRamp(), 9);
  ASSERT_TRUE(fast.ok() && small.ok());
  EXPECT_LT(small->size(), fast->size());
}

TEST(EncodePng, RejectsOtherFormatsAndLevels) {
  auto yuyv = EncodeAs(ColourRamp(), PixelFormat::kYuyv);
  ASSERT_TRUE(yuyv.ok()) << yuyv.status();
  EXPECT_EQ(EncodePng(*yuyv).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodePng(GreyRamp(), 10).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace iris::drivers
