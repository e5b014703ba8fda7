#include "frame_encoding.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "iris/drivers/convert.h"
#include "proto_convert.h"

namespace iris::service {
namespace {

bool IsGrey(drivers::PixelFormat format) {
  return format == drivers::PixelFormat::kMono8 || format == drivers::PixelFormat::kMono16;
}

// A view of a packed Mono8 or Bgr8 frame's pixels (read-only in practice).
cv::Mat MatOf(const drivers::Frame& frame) {
  const int type = frame.format == drivers::PixelFormat::kBgr8 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(frame.height, frame.width, type, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride));
}

// OpenCV reports failures by exceptions; they stop here.
template <typename F>
absl::Status CatchOpenCv(std::string_view what, F&& work) {
  try {
    return work();
  } catch (const cv::Exception& e) {
    return absl::InternalError(fmt::format("{}: {}", what, e.what()));
  }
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

  const int channels = format == drivers::PixelFormat::kBgr8 ? 3 : 1;
  const int stride = size[0] * channels;
  std::shared_ptr<uint8_t> pixels(new uint8_t[size_t(stride) * size_t(size[1])],
                                  std::default_delete<uint8_t[]>());
  absl::Status status = CatchOpenCv("scaling a frame", [&] {
    cv::Mat out(size[1], size[0], channels == 3 ? CV_8UC3 : CV_8UC1, pixels.get(), size_t(stride));
    // INTER_AREA averages the source pixels each output pixel covers.
    cv::resize(MatOf(*converted), out, out.size(), 0, 0, cv::INTER_AREA);
    return absl::OkStatus();
  });
  if (!status.ok()) return status;
  drivers::Frame scaled = *converted;
  scaled.width = size[0];
  scaled.height = size[1];
  scaled.stride = stride;
  scaled.size_bytes = size_t(stride) * size_t(size[1]);
  scaled.data = std::move(pixels);
  return scaled;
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
  return CatchOpenCv("encoding a frame", [&] {
    std::vector<uint8_t> file;
    bool ok = false;
    if (spec.encoding == v1::ENCODING_PNG) {
      // Level 1: most of the size gain at a fraction of the time of the default.
      ok = cv::imencode(".png", MatOf(frame), file, {cv::IMWRITE_PNG_COMPRESSION, 1});
    } else {
      ok = cv::imencode(".jpg", MatOf(frame), file, {cv::IMWRITE_JPEG_QUALITY, spec.jpeg_quality});
    }
    if (!ok) return absl::InternalError("OpenCV could not encode the frame");
    out->set_data(file.data(), file.size());
    return absl::OkStatus();
  });
}

}  // namespace iris::service
