#include "iris/drivers/libcamera/libcamera_formats.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace iris::drivers::libcam {
namespace {

constexpr LibcameraFormatInfo kFormats[] = {
    {"R8", {Fourcc('R', '8', ' ', ' '), 0}, PixelFormat::kMono8, Conversion::kNone, 8, 1},
    {"RGB888", {Fourcc('R', 'G', '2', '4'), 0}, PixelFormat::kBgr8, Conversion::kNone, 8, 3},
    {"BGR888", {Fourcc('B', 'G', '2', '4'), 0}, PixelFormat::kRgb8, Conversion::kNone, 8, 3},
    {"YUYV", {Fourcc('Y', 'U', 'Y', 'V'), 0}, PixelFormat::kYuyv, Conversion::kNone, 8, 2},
    {"MJPEG", {Fourcc('M', 'J', 'P', 'G'), 0}, PixelFormat::kMjpeg, Conversion::kNone, 8, 0},
    {"SRGGB8", {Fourcc('R', 'G', 'G', 'B'), 0}, PixelFormat::kBayerRggb8, Conversion::kNone, 8, 1},
    {"SBGGR8", {Fourcc('B', 'A', '8', '1'), 0}, PixelFormat::kBayerBggr8, Conversion::kNone, 8, 1},
    {"SGRBG8", {Fourcc('G', 'R', 'B', 'G'), 0}, PixelFormat::kBayerGrbg8, Conversion::kNone, 8, 1},
    {"SGBRG8", {Fourcc('G', 'B', 'R', 'G'), 0}, PixelFormat::kBayerGbrg8, Conversion::kNone, 8, 1},
    {"XRGB8888", {Fourcc('X', 'R', '2', '4'), 0}, PixelFormat::kBgr8, Conversion::kDropX, 8, 4},
    {"XBGR8888", {Fourcc('X', 'B', '2', '4'), 0}, PixelFormat::kRgb8, Conversion::kDropX, 8, 4},
    {"R12", {Fourcc('R', '1', '2', ' '), 0}, PixelFormat::kMono16, Conversion::kRescale16, 12, 2},
    {"R10", {Fourcc('R', '1', '0', ' '), 0}, PixelFormat::kMono16, Conversion::kRescale16, 10, 2},
};

// "NV12", or "R10 mod 0x..." for a modified format.
std::string FormatName(LibcameraFormat format) {
  if (const LibcameraFormatInfo* known = FindLibcameraFormat(format)) {
    return std::string(known->name);
  }
  std::string name;
  for (int i = 0; i < 4; ++i) {
    const char c = char((format.fourcc >> (8 * i)) & 0xFF);
    if (c != ' ' && c != '\0') name.push_back(c >= 0x20 && c < 0x7F ? c : '?');
  }
  if (format.modifier != 0) name += fmt::format(" (modifier 0x{:X})", format.modifier);
  return name;
}

}  // namespace

std::span<const LibcameraFormatInfo> SupportedLibcameraFormats() { return kFormats; }

const LibcameraFormatInfo* FindLibcameraFormat(LibcameraFormat format) {
  for (const LibcameraFormatInfo& info : kFormats) {
    if (info.format == format) return &info;
  }
  return nullptr;
}

std::string DescribeOffered(std::span<const LibcameraFormat> offered) {
  std::string text;
  for (const LibcameraFormat& format : offered) {
    const LibcameraFormatInfo* known = FindLibcameraFormat(format);
    text += fmt::format("{}{} ({})", text.empty() ? "" : ", ", FormatName(format),
                        known != nullptr ? PixelFormatName(known->delivers) : "not supported");
  }
  return text.empty() ? "no formats" : text;
}

absl::StatusOr<const LibcameraFormatInfo*> ChooseLibcameraFormat(
    std::optional<PixelFormat> wanted, std::span<const LibcameraFormat> offered,
    LibcameraFormat current, std::string_view camera) {
  auto is_offered = [&offered](const LibcameraFormatInfo& info) {
    return std::find(offered.begin(), offered.end(), info.format) != offered.end();
  };
  if (wanted) {
    const LibcameraFormatInfo* current_info = FindLibcameraFormat(current);
    if (current_info != nullptr && current_info->delivers == *wanted && is_offered(*current_info)) {
      return current_info;
    }
    for (const LibcameraFormatInfo& info : kFormats) {
      if (info.delivers == *wanted && is_offered(info)) return &info;
    }
    return absl::InvalidArgumentError(fmt::format("camera {} cannot deliver {}; it offers {}",
                                                  camera, PixelFormatName(*wanted),
                                                  DescribeOffered(offered)));
  }
  if (const LibcameraFormatInfo* info = FindLibcameraFormat(current)) return info;
  for (const LibcameraFormatInfo& info : kFormats) {
    if (is_offered(info)) return &info;
  }
  return absl::FailedPreconditionError(fmt::format(
      "camera {} offers no pixel format Iris takes: {}", camera, DescribeOffered(offered)));
}

std::string DescribeAdjustment(const StreamConfig& requested, LibcameraFormat granted_format,
                               int granted_width, int granted_height) {
  std::string text;
  const bool width_changed = requested.width > 0 && requested.width != granted_width;
  const bool height_changed = requested.height > 0 && requested.height != granted_height;
  if (width_changed || height_changed) {
    text = fmt::format("size {}x{} -> {}x{}", requested.width > 0 ? requested.width : granted_width,
                       requested.height > 0 ? requested.height : granted_height, granted_width,
                       granted_height);
  }
  if (requested.format) {
    const LibcameraFormatInfo* granted = FindLibcameraFormat(granted_format);
    if (granted == nullptr || granted->delivers != *requested.format) {
      text += fmt::format("{}format {} -> {}", text.empty() ? "" : ", ",
                          PixelFormatName(*requested.format), FormatName(granted_format));
    }
  }
  return text;
}

double GainDbFromAnalogueGain(double gain) { return 20.0 * std::log10(std::max(gain, 1e-6)); }

double AnalogueGainFromGainDb(double gain_db) { return std::pow(10.0, gain_db / 20.0); }

int64_t FrameDurationUsFromFps(double fps) { return int64_t(std::llround(1e6 / fps)); }

double FpsFromFrameDurationUs(int64_t duration_us) {
  return duration_us > 0 ? 1e6 / double(duration_us) : 0;
}

}  // namespace iris::drivers::libcam
