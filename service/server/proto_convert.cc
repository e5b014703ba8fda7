#include "proto_convert.h"

#include <utility>

namespace iris::service {
namespace {

using drivers::PixelFormat;

constexpr std::pair<PixelFormat, v1::PixelFormat> kPixelFormats[] = {
    {PixelFormat::kMono8, v1::PIXEL_FORMAT_MONO8},
    {PixelFormat::kMono16, v1::PIXEL_FORMAT_MONO16},
    {PixelFormat::kRgb8, v1::PIXEL_FORMAT_RGB8},
    {PixelFormat::kBgr8, v1::PIXEL_FORMAT_BGR8},
    {PixelFormat::kYuyv, v1::PIXEL_FORMAT_YUYV},
    {PixelFormat::kMjpeg, v1::PIXEL_FORMAT_MJPEG},
    {PixelFormat::kBayerRggb8, v1::PIXEL_FORMAT_BAYER_RGGB8},
    {PixelFormat::kBayerBggr8, v1::PIXEL_FORMAT_BAYER_BGGR8},
    {PixelFormat::kBayerGrbg8, v1::PIXEL_FORMAT_BAYER_GRBG8},
    {PixelFormat::kBayerGbrg8, v1::PIXEL_FORMAT_BAYER_GBRG8},
};

}  // namespace

v1::PixelFormat ToProto(drivers::PixelFormat format) {
  for (const auto& [ours, theirs] : kPixelFormats)
    if (ours == format) return theirs;
  return v1::PIXEL_FORMAT_UNSPECIFIED;
}

std::optional<drivers::PixelFormat> FromProto(v1::PixelFormat format) {
  for (const auto& [ours, theirs] : kPixelFormats)
    if (theirs == format) return ours;
  return std::nullopt;
}

v1::VideoFormat ToProto(const drivers::FormatDescriptor& format) {
  v1::VideoFormat out;
  out.set_pixel_format(ToProto(format.format));
  out.set_width(format.width);
  out.set_height(format.height);
  out.set_max_fps(format.max_fps);
  return out;
}

v1::Control ToProto(const drivers::ControlInfo& info, double value) {
  v1::Control out;
  out.set_name(info.name);
  out.set_value(value);
  out.set_min(info.min);
  out.set_max(info.max);
  out.set_step(info.step);
  out.set_default_value(info.default_value);
  out.set_unit(info.unit);
  return out;
}

}  // namespace iris::service
