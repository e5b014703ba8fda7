#include "frame_encoding.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "iris/drivers/convert.h"
#include "proto_convert.h"

namespace iris::service {
namespace {

bool IsGrey(drivers::PixelFormat format) {
  return format == drivers::PixelFormat::kMono8 || format == drivers::PixelFormat::kMono16;
}

}  // namespace

absl::StatusOr<FrameSpec> ParseFrameOptions(const v1::FrameOptions& options) {
  FrameSpec spec;
  spec.undistort = options.undistort();
  if (!(options.balance() >= 0 && options.balance() <= 1)) {
    return absl::InvalidArgumentError(
        fmt::format("balance = {}: expected 0 (crop to valid pixels) .. 1 (keep every pixel)",
                    options.balance()));
  }
  spec.balance = options.balance();
  switch (options.encoding()) {
    case v1::ENCODING_UNSPECIFIED:
    case v1::ENCODING_RAW:
      spec.encoding = v1::ENCODING_RAW;
      break;
    case v1::ENCODING_PNG:
    case v1::ENCODING_JPEG:
      spec.encoding = options.encoding();
      break;
    default:
      return absl::InvalidArgumentError(
          fmt::format("encoding = {}: expected ENCODING_RAW, ENCODING_PNG or ENCODING_JPEG",
                      int(options.encoding())));
  }
  if (options.jpeg_quality() != 0) {
    if (options.jpeg_quality() < 1 || options.jpeg_quality() > 100) {
      return absl::InvalidArgumentError(fmt::format(
          "jpeg_quality = {}: expected 1..100 (or 0 for the default, 90)", options.jpeg_quality()));
    }
    spec.jpeg_quality = options.jpeg_quality();
  }
  if (options.scale() != 0) {
    if (!(options.scale() > 0 && options.scale() <= 1)) {
      return absl::InvalidArgumentError(fmt::format(
          "scale = {}: expected 0 < scale <= 1 (a fraction of the camera's size; 0 means 1)",
          options.scale()));
    }
    spec.scale = options.scale();
  }
  switch (options.pixel_format()) {
    case v1::PIXEL_FORMAT_UNSPECIFIED:
      break;
    case v1::PIXEL_FORMAT_MONO8:
    case v1::PIXEL_FORMAT_BGR8:
      spec.format = FromProto(options.pixel_format());
      break;
    default:
      return absl::InvalidArgumentError(
          fmt::format("pixel_format = {}: frames can be converted to PIXEL_FORMAT_MONO8 or "
                      "PIXEL_FORMAT_BGR8 only (or leave it unspecified for the camera's own)",
                      v1::PixelFormat_Name(options.pixel_format()).empty()
                          ? std::to_string(int(options.pixel_format()))
                          : v1::PixelFormat_Name(options.pixel_format())));
  }
  return spec;
}

std::array<int, 2> OutputSize(const FrameSpec& spec, int width, int height) {
  if (spec.scale == 1) return {width, height};
  return {std::max(1, int(std::lround(width * spec.scale))),
          std::max(1, int(std::lround(height * spec.scale)))};
}

drivers::PixelFormat ProcessingFormat(const FrameSpec& spec, drivers::PixelFormat camera_format) {
  if (spec.format) return *spec.format;
  return IsGrey(camera_format) ? drivers::PixelFormat::kMono8 : drivers::PixelFormat::kBgr8;
}

absl::StatusOr<drivers::Frame> PrepareFrame(const drivers::Frame& frame, const FrameSpec& spec) {
  const std::array<int, 2> size = OutputSize(spec, frame.width, frame.height);
  const bool resize = size[0] != frame.width || size[1] != frame.height;
  // RAW as the camera gives it: its own bytes, no copy.
  if (spec.encoding == v1::ENCODING_RAW && !spec.format && !resize) return frame;

  const drivers::PixelFormat format = ProcessingFormat(spec, frame.format);
  absl::StatusOr<drivers::Frame> converted =
      format == drivers::PixelFormat::kMono8 ? drivers::ToMono8(frame) : drivers::ToBgr8(frame);
  if (!converted.ok() || !resize) return converted;
  return drivers::Resize(*converted, size[0], size[1]);
}

absl::Status EncodeFrame(const drivers::Frame& frame, const FrameSpec& spec, v1::Frame* out) {
  out->set_sequence(frame.sequence);
  out->set_device_timestamp_ns(frame.device_timestamp_ns);
  out->set_host_timestamp_ns(frame.host_timestamp_ns);
  out->set_width(frame.width);
  out->set_height(frame.height);
  out->set_pixel_format(ToProto(frame.format));
  out->set_encoding(spec.encoding);
  if (spec.encoding == v1::ENCODING_RAW) {
    out->set_stride(frame.stride);
    out->set_data(frame.data.get(), frame.size_bytes);
    return absl::OkStatus();
  }
  out->set_stride(0);
  if (frame.format != drivers::PixelFormat::kMono8 && frame.format != drivers::PixelFormat::kBgr8) {
    return absl::InternalError(
        fmt::format("cannot encode a {} frame; prepare it first", PixelFormatName(frame.format)));
  }
  // PNG level 1: most of the size gain at a fraction of the time of the default.
  if (spec.encoding == v1::ENCODING_PNG) {
    absl::StatusOr<std::vector<uint8_t>> file = drivers::EncodePng(frame, 1);
    if (!file.ok()) return file.status();
    out->set_data(file->data(), file->size());
    return absl::OkStatus();
  }
  absl::StatusOr<drivers::Frame> jpeg =
      drivers::EncodeAs(frame, drivers::PixelFormat::kMjpeg, spec.jpeg_quality);
  if (!jpeg.ok()) return jpeg.status();
  out->set_data(jpeg->data.get(), jpeg->size_bytes);
  return absl::OkStatus();
}

}  // namespace iris::service
