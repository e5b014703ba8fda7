// The libcamera backend's pure mapping: libcamera pixel formats to Iris
// formats, the configuration choices, and the control conversions. Checked
// against libcamera's own format constants.
#include "iris/drivers/libcamera/libcamera_formats.h"

#include <gtest/gtest.h>
#include <libcamera/formats.h>

#include <cmath>
#include <vector>

namespace iris::drivers::libcam {
namespace {

LibcameraFormat Of(const libcamera::PixelFormat& format) {
  return {format.fourcc(), format.modifier()};
}

TEST(LibcameraFormats, MapLibcamerasFormatsOntoIrisFormats) {
  struct Case {
    libcamera::PixelFormat libcamera;
    PixelFormat iris;
    Conversion conversion;
  };
  const Case cases[] = {
      {libcamera::formats::R8, PixelFormat::kMono8, Conversion::kNone},
      {libcamera::formats::R10, PixelFormat::kMono16, Conversion::kRescale16},
      {libcamera::formats::R12, PixelFormat::kMono16, Conversion::kRescale16},
      {libcamera::formats::YUYV, PixelFormat::kYuyv, Conversion::kNone},
      {libcamera::formats::MJPEG, PixelFormat::kMjpeg, Conversion::kNone},
      {libcamera::formats::SRGGB8, PixelFormat::kBayerRggb8, Conversion::kNone},
      {libcamera::formats::SBGGR8, PixelFormat::kBayerBggr8, Conversion::kNone},
      {libcamera::formats::SGRBG8, PixelFormat::kBayerGrbg8, Conversion::kNone},
      {libcamera::formats::SGBRG8, PixelFormat::kBayerGbrg8, Conversion::kNone},
      {libcamera::formats::XRGB8888, PixelFormat::kBgr8, Conversion::kDropX},
      {libcamera::formats::XBGR8888, PixelFormat::kRgb8, Conversion::kDropX},
  };
  for (const Case& c : cases) {
    const LibcameraFormatInfo* info = FindLibcameraFormat(Of(c.libcamera));
    ASSERT_NE(info, nullptr) << c.libcamera.toString();
    EXPECT_EQ(info->delivers, c.iris) << c.libcamera.toString();
    EXPECT_EQ(info->conversion, c.conversion) << c.libcamera.toString();
    EXPECT_EQ(info->name, c.libcamera.toString());
  }
}

TEST(LibcameraFormats, DrmRgb888IsBlueGreenRedInMemory) {
  // DRM's RGB888 is a little-endian word with R on top: bytes B, G, R.
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::RGB888))->delivers, PixelFormat::kBgr8);
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::BGR888))->delivers, PixelFormat::kRgb8);
}

TEST(LibcameraFormats, PackedRawAndMultiPlanarFormatsAreNotTaken) {
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::SRGGB10_CSI2P)), nullptr);
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::R10_CSI2P)), nullptr);
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::NV12)), nullptr);
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::YUV420)), nullptr);
  EXPECT_EQ(FindLibcameraFormat(Of(libcamera::formats::SRGGB10)), nullptr);
}

TEST(LibcameraFormats, FourccMatchesLibcamerasEncoding) {
  EXPECT_EQ(Fourcc('Y', 'U', 'Y', 'V'), libcamera::formats::YUYV.fourcc());
  EXPECT_EQ(Fourcc('R', '8', ' ', ' '), libcamera::formats::R8.fourcc());
}

TEST(ChooseLibcameraFormat, WantedFormatPicksTheBestOfferedOneDeliveringIt) {
  const std::vector<LibcameraFormat> offered = {Of(libcamera::formats::NV12),
                                                Of(libcamera::formats::XRGB8888),
                                                Of(libcamera::formats::RGB888)};
  absl::StatusOr<const LibcameraFormatInfo*> chosen =
      ChooseLibcameraFormat(PixelFormat::kBgr8, offered, Of(libcamera::formats::NV12), "cam0");
  ASSERT_TRUE(chosen.ok()) << chosen.status();
  EXPECT_EQ((*chosen)->name, "RGB888");  // no copy beats dropping X
}

TEST(ChooseLibcameraFormat, UnsetFormatKeepsTheRolesDefaultWhenIrisTakesIt) {
  const std::vector<LibcameraFormat> offered = {Of(libcamera::formats::R8),
                                                Of(libcamera::formats::YUYV)};
  absl::StatusOr<const LibcameraFormatInfo*> chosen =
      ChooseLibcameraFormat(std::nullopt, offered, Of(libcamera::formats::YUYV), "cam0");
  ASSERT_TRUE(chosen.ok()) << chosen.status();
  EXPECT_EQ((*chosen)->name, "YUYV");
}

TEST(ChooseLibcameraFormat, UnsupportedDefaultGivesWayToTheBestOffered) {
  const std::vector<LibcameraFormat> offered = {
      Of(libcamera::formats::NV12), Of(libcamera::formats::YUYV), Of(libcamera::formats::R8)};
  absl::StatusOr<const LibcameraFormatInfo*> chosen =
      ChooseLibcameraFormat(std::nullopt, offered, Of(libcamera::formats::NV12), "cam0");
  ASSERT_TRUE(chosen.ok()) << chosen.status();
  EXPECT_EQ((*chosen)->name, "R8");  // grey first: what calibration wants
}

TEST(ChooseLibcameraFormat, MissingFormatIsInvalidArgumentNamingWhatIsOffered) {
  const std::vector<LibcameraFormat> offered = {Of(libcamera::formats::NV12),
                                                Of(libcamera::formats::YUYV)};
  absl::StatusOr<const LibcameraFormatInfo*> chosen =
      ChooseLibcameraFormat(PixelFormat::kMono16, offered, Of(libcamera::formats::NV12), "cam0");
  ASSERT_EQ(chosen.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(chosen.status().message().find("mono16"), std::string::npos) << chosen.status();
  EXPECT_NE(chosen.status().message().find("NV12 (not supported), YUYV (yuyv)"), std::string::npos)
      << chosen.status();
}

TEST(ChooseLibcameraFormat, NothingIrisTakesIsFailedPrecondition) {
  const std::vector<LibcameraFormat> offered = {Of(libcamera::formats::NV12),
                                                Of(libcamera::formats::SRGGB10_CSI2P)};
  absl::StatusOr<const LibcameraFormatInfo*> chosen =
      ChooseLibcameraFormat(std::nullopt, offered, Of(libcamera::formats::NV12), "cam0");
  EXPECT_EQ(chosen.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(chosen.status().message().find("modifier"), std::string::npos) << chosen.status();
}

TEST(DescribeAdjustment, NamesWhatValidateChangedAndNothingElse) {
  const LibcameraFormat yuyv = Of(libcamera::formats::YUYV);
  EXPECT_EQ(DescribeAdjustment({.format = PixelFormat::kYuyv, .width = 1280, .height = 960}, yuyv,
                               1280, 720),
            "size 1280x960 -> 1280x720");
  EXPECT_EQ(DescribeAdjustment({.format = PixelFormat::kMono8}, yuyv, 640, 480),
            "format mono8 -> YUYV");
  EXPECT_EQ(DescribeAdjustment({}, yuyv, 640, 480), "");  // nothing asked, nothing changed
}

TEST(LibcameraControls, AnalogueGainIsLinearAndGainDbIsLogarithmic) {
  EXPECT_NEAR(GainDbFromAnalogueGain(1), 0, 1e-12);
  EXPECT_NEAR(GainDbFromAnalogueGain(2), 6.0206, 1e-4);
  EXPECT_NEAR(AnalogueGainFromGainDb(20), 10, 1e-12);
  EXPECT_NEAR(AnalogueGainFromGainDb(GainDbFromAnalogueGain(7.5)), 7.5, 1e-12);
}

TEST(LibcameraControls, FrameRateIsTheInverseOfFrameDuration) {
  EXPECT_EQ(FrameDurationUsFromFps(30), 33333);
  EXPECT_EQ(FrameDurationUsFromFps(120), 8333);
  EXPECT_NEAR(FpsFromFrameDurationUs(33333), 30, 1e-3);
  EXPECT_EQ(FpsFromFrameDurationUs(0), 0);
}

}  // namespace
}  // namespace iris::drivers::libcam
