// Private to the V4L2 backend: fourccs and what a device offers
// (VIDIOC_ENUM_FMT, VIDIOC_ENUM_FRAMESIZES, VIDIOC_ENUM_FRAMEINTERVALS).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "device.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers::v4l2::internal {

// The Iris format of a fourcc; nullopt for one Iris does not read.
std::optional<drivers::PixelFormat> PixelFormatOf(uint32_t fourcc);
// The fourccs of `format`, preferred first (MJPEG: MJPG, then JPEG).
std::vector<uint32_t> FourccsOf(drivers::PixelFormat format);
// "YUYV", "MJPG", "Y16 ".
std::string FourccText(uint32_t fourcc);

struct FrameSizeOffer {
  int width = 0;
  int height = 0;
  double min_fps = 0;  // 0 when the driver lists no intervals
  double max_fps = 0;
};

struct FormatOffer {
  uint32_t fourcc = 0;
  std::string description;                     // the driver's
  std::optional<drivers::PixelFormat> format;  // nullopt: Iris cannot read it
  // Discrete sizes as listed; a stepwise or continuous range as its smallest
  // and largest size.
  std::vector<FrameSizeOffer> sizes;
};

// Everything the capture queue offers. A driver that does not implement
// ENUM_FRAMESIZES or ENUM_FRAMEINTERVALS leaves `sizes` or the rates empty.
absl::StatusOr<std::vector<FormatOffer>> EnumerateFormats(const DeviceFd& device);

// The readable offers as CameraInfo formats.
std::vector<drivers::FormatDescriptor> Descriptors(const std::vector<FormatOffer>& offers);

// The rates (frames per second) of `fourcc` at width x height, from
// VIDIOC_ENUM_FRAMEINTERVALS: {min, max}; nullopt when it lists none.
std::optional<std::pair<double, double>> FrameRateRange(const DeviceFd& device, uint32_t fourcc,
                                                        int width, int height);

// "yuyv, mjpeg, GREY... and NV12 (not readable by Iris)".
std::string DescribeOffers(const std::vector<FormatOffer>& offers);

}  // namespace iris::drivers::v4l2::internal
