// libcamera pixel formats and the Iris PixelFormat each delivers; stream
// configuration choices and control conversions. Pure functions, free of
// libcamera's headers: a format is its DRM fourcc and modifier, as
// libcamera::PixelFormat::fourcc() and modifier() give them.
//
//   R8 -> mono8              SRGGB8 -> bayer_rggb8    YUYV -> yuyv
//   R10, R12 -> mono16 (*)   SBGGR8 -> bayer_bggr8    MJPEG -> mjpeg
//   RGB888 -> bgr8           SGRBG8 -> bayer_grbg8
//   BGR888 -> rgb8           SGBRG8 -> bayer_gbrg8
//   XRGB8888 -> bgr8 (*)     XBGR8888 -> rgb8 (*)
// (*) converted on the way in (one copy): R10/R12 scaled to the full 16
// bits, the X byte dropped. The rest reach Iris without a copy.
//
// WARNING: libcamera names formats after DRM, whose RGB888 is a 24-bit
// little-endian word with R in the top byte: in memory B, G, R. So
// libcamera's RGB888 is Iris's bgr8, and BGR888 is rgb8.
//
// Not taken: NV12, YUV420 and other multi-planar formats, CSI-2 packed raw
// (a non-zero modifier) and 10/12-bit Bayer.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers::libcam {

// A DRM fourcc: the four characters, first in the low byte.
constexpr uint32_t Fourcc(char a, char b, char c, char d) {
  return uint32_t(uint8_t(a)) | uint32_t(uint8_t(b)) << 8 | uint32_t(uint8_t(c)) << 16 |
         uint32_t(uint8_t(d)) << 24;
}

struct LibcameraFormat {
  uint32_t fourcc = 0;
  uint64_t modifier = 0;
  bool operator==(const LibcameraFormat&) const = default;
};

enum class Conversion {
  kNone,       // the buffer is the frame
  kRescale16,  // 16-bit words with `significant_bits` low bits, scaled to 16
  kDropX,      // 4 bytes per pixel, the 4th dropped
};

struct LibcameraFormatInfo {
  std::string_view name;  // libcamera's name, e.g. "RGB888"
  LibcameraFormat format;
  PixelFormat delivers = PixelFormat::kMono8;
  Conversion conversion = Conversion::kNone;
  int significant_bits = 8;  // kRescale16 only
  int bytes_per_pixel = 1;   // in the libcamera buffer (0 for MJPEG)
};

// Every format Iris takes, best first when the choice is free (grey before
// colour before Bayer; conversions last).
std::span<const LibcameraFormatInfo> SupportedLibcameraFormats();
const LibcameraFormatInfo* FindLibcameraFormat(LibcameraFormat format);

// The format to configure. With `wanted`, the best offered format that
// delivers it (InvalidArgument naming `wanted` and what is offered when
// none does); without, `current` (the role's default) when Iris takes it,
// else the best offered one (FailedPrecondition when Iris takes none).
// `describe` names a libcamera format for messages (its toString()).
absl::StatusOr<const LibcameraFormatInfo*> ChooseLibcameraFormat(
    std::optional<PixelFormat> wanted, std::span<const LibcameraFormat> offered,
    LibcameraFormat current, std::string_view camera);

// "R8, YUYV, NV12 (not supported)" for messages.
std::string DescribeOffered(std::span<const LibcameraFormat> offered);

// What validate() changed: "size 1280x960 -> 1280x720, format R8 -> YUYV";
// empty when nothing the caller asked for changed (0 sizes and an unset
// format ask for nothing).
std::string DescribeAdjustment(const StreamConfig& requested, LibcameraFormat granted_format,
                               int granted_width, int granted_height);

// AnalogueGain is a linear factor; Iris speaks dB.
double GainDbFromAnalogueGain(double gain);
double AnalogueGainFromGainDb(double gain_db);
// FrameDurationLimits are microseconds per frame.
int64_t FrameDurationUsFromFps(double fps);
double FpsFromFrameDurationUs(int64_t duration_us);

}  // namespace iris::drivers::libcam
