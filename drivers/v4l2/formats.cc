#include "formats.h"

#include <fmt/format.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <utility>

namespace iris::drivers::v4l2::internal {
namespace {

using drivers::PixelFormat;

struct FourccEntry {
  uint32_t fourcc;
  PixelFormat format;
};

// Preferred fourcc first where two mean the same to Iris.
constexpr std::array<FourccEntry, 11> kFourccs{{
    {V4L2_PIX_FMT_YUYV, PixelFormat::kYuyv},
    {V4L2_PIX_FMT_MJPEG, PixelFormat::kMjpeg},
    {V4L2_PIX_FMT_JPEG, PixelFormat::kMjpeg},
    {V4L2_PIX_FMT_GREY, PixelFormat::kMono8},
    {V4L2_PIX_FMT_Y16, PixelFormat::kMono16},
    {V4L2_PIX_FMT_RGB24, PixelFormat::kRgb8},
    {V4L2_PIX_FMT_BGR24, PixelFormat::kBgr8},
    {V4L2_PIX_FMT_SRGGB8, PixelFormat::kBayerRggb8},
    {V4L2_PIX_FMT_SBGGR8, PixelFormat::kBayerBggr8},
    {V4L2_PIX_FMT_SGRBG8, PixelFormat::kBayerGrbg8},
    {V4L2_PIX_FMT_SGBRG8, PixelFormat::kBayerGbrg8},
}};

double FpsOf(const v4l2_fract& interval) {
  if (interval.numerator == 0 || interval.denominator == 0) return 0;
  return double(interval.denominator) / double(interval.numerator);
}

std::vector<FrameSizeOffer> EnumerateSizes(const DeviceFd& device, uint32_t fourcc) {
  std::vector<FrameSizeOffer> sizes;
  for (uint32_t index = 0;; ++index) {
    v4l2_frmsizeenum size{};
    size.index = index;
    size.pixel_format = fourcc;
    if (device.Ioctl(VIDIOC_ENUM_FRAMESIZES, &size) != 0) break;
    if (size.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
      sizes.push_back({int(size.discrete.width), int(size.discrete.height)});
      continue;
    }
    // Stepwise and continuous come as one entry (index 0): the range's ends.
    sizes.push_back({int(size.stepwise.min_width), int(size.stepwise.min_height)});
    if (size.stepwise.max_width != size.stepwise.min_width ||
        size.stepwise.max_height != size.stepwise.min_height) {
      sizes.push_back({int(size.stepwise.max_width), int(size.stepwise.max_height)});
    }
    break;
  }
  return sizes;
}

}  // namespace

std::optional<PixelFormat> PixelFormatOf(uint32_t fourcc) {
  for (const FourccEntry& entry : kFourccs)
    if (entry.fourcc == fourcc) return entry.format;
  return std::nullopt;
}

std::vector<uint32_t> FourccsOf(PixelFormat format) {
  std::vector<uint32_t> fourccs;
  for (const FourccEntry& entry : kFourccs)
    if (entry.format == format) fourccs.push_back(entry.fourcc);
  return fourccs;
}

std::string FourccText(uint32_t fourcc) {
  std::string text;
  for (int i = 0; i < 4; ++i) {
    const char c = char((fourcc >> (8 * i)) & 0xff);
    text.push_back(c >= 0x20 && c < 0x7f ? c : '?');
  }
  return text;
}

std::optional<std::pair<double, double>> FrameRateRange(const DeviceFd& device, uint32_t fourcc,
                                                        int width, int height) {
  double min_fps = 0, max_fps = 0;
  for (uint32_t index = 0;; ++index) {
    v4l2_frmivalenum interval{};
    interval.index = index;
    interval.pixel_format = fourcc;
    interval.width = uint32_t(width);
    interval.height = uint32_t(height);
    if (device.Ioctl(VIDIOC_ENUM_FRAMEINTERVALS, &interval) != 0) break;
    double fastest, slowest;
    if (interval.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
      fastest = slowest = FpsOf(interval.discrete);
    } else {
      fastest = FpsOf(interval.stepwise.min);  // the shortest interval
      slowest = FpsOf(interval.stepwise.max);
    }
    if (fastest <= 0) continue;
    max_fps = std::max(max_fps, fastest);
    min_fps = min_fps == 0 ? slowest : std::min(min_fps, slowest);
    if (interval.type != V4L2_FRMIVAL_TYPE_DISCRETE) break;
  }
  if (max_fps <= 0) return std::nullopt;
  return std::make_pair(min_fps, max_fps);
}

absl::StatusOr<std::vector<FormatOffer>> EnumerateFormats(const DeviceFd& device) {
  std::vector<FormatOffer> offers;
  for (uint32_t index = 0;; ++index) {
    v4l2_fmtdesc desc{};
    desc.index = index;
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (int err = device.Ioctl(VIDIOC_ENUM_FMT, &desc); err != 0) {
      if (err == EINVAL) break;  // the end of the list
      return device.IoctlError(err, "VIDIOC_ENUM_FMT");
    }
    FormatOffer offer;
    offer.fourcc = desc.pixelformat;
    const char* text = reinterpret_cast<const char*>(desc.description);
    offer.description = std::string(text, strnlen(text, sizeof(desc.description)));
    offer.format = PixelFormatOf(desc.pixelformat);
    offer.sizes = EnumerateSizes(device, desc.pixelformat);
    for (FrameSizeOffer& size : offer.sizes) {
      if (auto rates = FrameRateRange(device, offer.fourcc, size.width, size.height)) {
        size.min_fps = rates->first;
        size.max_fps = rates->second;
      }
    }
    offers.push_back(std::move(offer));
  }
  return offers;
}

std::vector<drivers::FormatDescriptor> Descriptors(const std::vector<FormatOffer>& offers) {
  std::vector<drivers::FormatDescriptor> descriptors;
  for (const FormatOffer& offer : offers) {
    if (!offer.format) continue;
    for (const FrameSizeOffer& size : offer.sizes) {
      const bool seen = std::any_of(
          descriptors.begin(), descriptors.end(), [&](const drivers::FormatDescriptor& d) {
            return d.format == *offer.format && d.width == size.width && d.height == size.height;
          });
      if (!seen) descriptors.push_back({*offer.format, size.width, size.height, size.max_fps});
    }
  }
  return descriptors;
}

std::string DescribeOffers(const std::vector<FormatOffer>& offers) {
  std::string readable, unreadable;
  for (const FormatOffer& offer : offers) {
    std::string& list = offer.format ? readable : unreadable;
    const std::string name = offer.format
                                 ? fmt::format("{} ({})", drivers::PixelFormatName(*offer.format),
                                               FourccText(offer.fourcc))
                                 : FourccText(offer.fourcc);
    list += fmt::format("{}{}", list.empty() ? "" : ", ", name);
  }
  if (readable.empty() && unreadable.empty()) return "no formats";
  if (unreadable.empty()) return readable;
  return fmt::format("{}{}{} (which Iris cannot read)", readable.empty() ? "" : readable,
                     readable.empty() ? "" : " and ", unreadable);
}

}  // namespace iris::drivers::v4l2::internal
