#include "iris/drivers/convert.h"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "iris/image/decode.h"

namespace iris::drivers {
namespace {

// cv::Mat element type of a packed format's pixels; -1 for MJPEG.
int MatType(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8:
    case PixelFormat::kBayerRggb8:
    case PixelFormat::kBayerBggr8:
    case PixelFormat::kBayerGrbg8:
    case PixelFormat::kBayerGbrg8:
      return CV_8UC1;
    case PixelFormat::kMono16:
      return CV_16UC1;
    case PixelFormat::kRgb8:
    case PixelFormat::kBgr8:
      return CV_8UC3;
    case PixelFormat::kYuyv:
      return CV_8UC2;
    case PixelFormat::kMjpeg:
      return -1;
  }
  return -1;
}

bool IsBayer(PixelFormat format) {
  return format == PixelFormat::kBayerRggb8 || format == PixelFormat::kBayerBggr8 ||
         format == PixelFormat::kBayerGrbg8 || format == PixelFormat::kBayerGbrg8;
}

struct BayerLayout {
  int to_bgr;  // cv::cvtColor codes
  int to_gray;
  // BGR channel (0 blue, 1 green, 2 red) of the site at (y % 2, x % 2).
  int channel[2][2];
};

// OpenCV names a Bayer code by the pattern of the second row from its second
// column, so the sensor's RGGB is OpenCV's "BG". convert_test checks this.
BayerLayout LayoutOf(PixelFormat format) {
  switch (format) {
    case PixelFormat::kBayerBggr8:
      return {cv::COLOR_BayerRG2BGR, cv::COLOR_BayerRG2GRAY, {{0, 1}, {1, 2}}};
    case PixelFormat::kBayerGrbg8:
      return {cv::COLOR_BayerGB2BGR, cv::COLOR_BayerGB2GRAY, {{1, 2}, {0, 1}}};
    case PixelFormat::kBayerGbrg8:
      return {cv::COLOR_BayerGR2BGR, cv::COLOR_BayerGR2GRAY, {{1, 0}, {2, 1}}};
    case PixelFormat::kBayerRggb8:
    default:
      return {cv::COLOR_BayerBG2BGR, cv::COLOR_BayerBG2GRAY, {{2, 1}, {1, 0}}};
  }
}

std::string Describe(const Frame& frame) {
  return fmt::format("{}x{} {} frame (sequence {})", frame.width, frame.height,
                     PixelFormatName(frame.format), frame.sequence);
}

// Checks that the frame's buffer holds what its size, format and stride say.
// The last row may lack its padding.
absl::Status CheckLayout(const Frame& frame) {
  if (frame.data == nullptr || frame.size_bytes == 0) {
    return absl::InvalidArgumentError(fmt::format("{} has no pixel data", Describe(frame)));
  }
  if (frame.format == PixelFormat::kMjpeg) return absl::OkStatus();
  if (frame.width <= 0 || frame.height <= 0) {
    return absl::InvalidArgumentError(fmt::format("{}: size must be positive", Describe(frame)));
  }
  const size_t packed = size_t(PackedStride(frame.format, frame.width));
  if (frame.stride < 0 || size_t(frame.stride) < packed) {
    return absl::InvalidArgumentError(fmt::format("{}: stride {} is less than a row of {} bytes",
                                                  Describe(frame), frame.stride, packed));
  }
  const size_t needed = size_t(frame.stride) * size_t(frame.height - 1) + packed;
  if (frame.size_bytes < needed) {
    return absl::InvalidArgumentError(
        fmt::format("{} with stride {} needs at least {} bytes, got {}", Describe(frame),
                    frame.stride, needed, frame.size_bytes));
  }
  if (frame.format == PixelFormat::kYuyv && frame.width % 2 != 0) {
    return absl::InvalidArgumentError(
        fmt::format("{}: YUYV needs an even width (pixels come in pairs)", Describe(frame)));
  }
  if (frame.format == PixelFormat::kMono16 && frame.stride % 2 != 0) {
    return absl::InvalidArgumentError(fmt::format("{}: a 16-bit frame needs an even stride, got {}",
                                                  Describe(frame), frame.stride));
  }
  if (IsBayer(frame.format) && (frame.width < 2 || frame.height < 2)) {
    return absl::InvalidArgumentError(
        fmt::format("{}: a Bayer mosaic needs at least 2x2 pixels", Describe(frame)));
  }
  return absl::OkStatus();
}

// A read-only header over the frame's pixels; no copy. Call after CheckLayout.
cv::Mat View(const Frame& frame) {
  // cv::Mat has no const flavour; nothing here writes through it.
  return cv::Mat(frame.height, frame.width, MatType(frame.format),
                 const_cast<uint8_t*>(frame.data.get()), size_t(frame.stride));
}

// A fresh packed frame of `format` with the metadata of `like`, and a
// writable header over its pixels.
struct Output {
  Frame frame;
  cv::Mat mat;
};

Output NewPacked(const Frame& like, PixelFormat format) {
  Output out;
  out.frame.width = like.width;
  out.frame.height = like.height;
  out.frame.format = format;
  out.frame.stride = PackedStride(format, like.width);
  out.frame.size_bytes = size_t(out.frame.stride) * size_t(like.height);
  out.frame.sequence = like.sequence;
  out.frame.device_timestamp_ns = like.device_timestamp_ns;
  out.frame.host_timestamp_ns = like.host_timestamp_ns;
  std::shared_ptr<uint8_t> pixels(new uint8_t[out.frame.size_bytes],
                                  std::default_delete<uint8_t[]>());
  out.mat =
      cv::Mat(like.height, like.width, MatType(format), pixels.get(), size_t(out.frame.stride));
  out.frame.data = std::move(pixels);
  return out;
}

// The same pixels as a packed frame: shares them when already packed.
Frame Packed(const Frame& frame) {
  if (frame.stride == PackedStride(frame.format, frame.width)) {
    Frame same = frame;
    same.size_bytes = size_t(frame.stride) * size_t(frame.height);
    return same;
  }
  Output out = NewPacked(frame, frame.format);
  View(frame).copyTo(out.mat);
  return std::move(out.frame);
}

// Runs a cv::cvtColor into a fresh packed frame of `format`.
Frame Convert(const Frame& frame, PixelFormat format, int code) {
  Output out = NewPacked(frame, format);
  cv::cvtColor(View(frame), out.mat, code);
  assert(out.mat.data == out.frame.data.get());  // converted in place, not reallocated
  return std::move(out.frame);
}

absl::StatusOr<Frame> DecodeJpeg(const Frame& frame, PixelFormat format) {
  // cv::imdecode picks its decoder by the first bytes, so without this an
  // "MJPEG" frame could reach OpenCV's JPEG 2000, TIFF, ... decoders
  // (convert_fuzzer did): a JPEG starts with SOI and a marker.
  if (frame.size_bytes < 3 || frame.data.get()[0] != 0xFF || frame.data.get()[1] != 0xD8 ||
      frame.data.get()[2] != 0xFF) {
    return absl::InvalidArgumentError(fmt::format(
        "{}: {} bytes are not a JPEG image (no SOI marker)", Describe(frame), frame.size_bytes));
  }
  // The size the JPEG declares, checked before OpenCV allocates for it: a
  // corrupt frame can declare 63864 x 11011 (convert_fuzzer found one).
  auto header = image::ReadImageHeader({frame.data.get(), frame.size_bytes});
  if (!header.ok()) {
    return absl::InvalidArgumentError(fmt::format("{}: {} bytes are not a JPEG image: {}",
                                                  Describe(frame), frame.size_bytes,
                                                  std::string(header.status().message())));
  }
  if (frame.width > 0 && frame.height > 0 &&
      (header->width != frame.width || header->height != frame.height)) {
    return absl::InvalidArgumentError(fmt::format("{}: the JPEG image inside is {}x{}",
                                                  Describe(frame), header->width, header->height));
  }
  if (header->Pixels() > image::kDefaultMaxPixels) {
    return absl::InvalidArgumentError(
        fmt::format("{}: the JPEG image inside is {}x{}, above {} pixels", Describe(frame),
                    header->width, header->height, image::kDefaultMaxPixels));
  }
  const cv::Mat encoded(1, int(frame.size_bytes), CV_8UC1, const_cast<uint8_t*>(frame.data.get()));
  const int flags = (format == PixelFormat::kMono8 ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR) |
                    cv::IMREAD_IGNORE_ORIENTATION;
  cv::Mat image;
  try {
    image = cv::imdecode(encoded, flags);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("{}: {} bytes are not a JPEG image: {}",
                                                  Describe(frame), frame.size_bytes, e.what()));
  }
  if (image.empty()) {
    return absl::InvalidArgumentError(fmt::format("{}: {} bytes do not decode as a JPEG image",
                                                  Describe(frame), frame.size_bytes));
  }
  if (frame.width > 0 && frame.height > 0 &&
      (image.cols != frame.width || image.rows != frame.height)) {
    return absl::InvalidArgumentError(
        fmt::format("{}: the JPEG image inside is {}x{}", Describe(frame), image.cols, image.rows));
  }
  if (!image.isContinuous()) image = image.clone();
  Frame out;
  out.width = image.cols;
  out.height = image.rows;
  out.format = format;
  out.stride = PackedStride(format, image.cols);
  out.size_bytes = size_t(out.stride) * size_t(image.rows);
  out.sequence = frame.sequence;
  out.device_timestamp_ns = frame.device_timestamp_ns;
  out.host_timestamp_ns = frame.host_timestamp_ns;
  // The frame keeps the decoded cv::Mat alive instead of copying it.
  const uint8_t* pixels = image.data;
  out.data = std::shared_ptr<const uint8_t>(
      pixels, [image = std::move(image)](const uint8_t*) mutable { image.release(); });
  return out;
}

absl::Status CheckMono16Bits(int mono16_bits) {
  if (mono16_bits >= 8 && mono16_bits <= 16) return absl::OkStatus();
  return absl::InvalidArgumentError(fmt::format(
      "mono16_bits = {}: expected the number of significant bits, 8 to 16", mono16_bits));
}

// Keeps the high byte of the `bits` significant low bits; brighter values
// (noise above the range) saturate.
Frame Mono16ToMono8(const Frame& frame, int bits) {
  Output out = NewPacked(frame, PixelFormat::kMono8);
  const int shift = bits - 8;
  for (int y = 0; y < frame.height; ++y) {
    const uint8_t* in = frame.Row(y);
    uint8_t* row = out.mat.ptr<uint8_t>(y);
    for (int x = 0; x < frame.width; ++x) {
      const unsigned value = unsigned(in[2 * x]) | (unsigned(in[2 * x + 1]) << 8);
      row[x] = uint8_t(std::min(value >> shift, 255u));
    }
  }
  return std::move(out.frame);
}

// OpenCV's YUYV to BGR assumes limited-range BT.601 (Y in 16..235), while its
// YUYV to grey passes Y through. Stretching Y to 0..255 keeps ToMono8 in
// agreement with ToBgr8 (and round trips through EncodeAs).
Frame YuyvToMono8(const Frame& frame) {
  Output out = NewPacked(frame, PixelFormat::kMono8);
  cv::cvtColor(View(frame), out.mat, cv::COLOR_YUV2GRAY_YUYV);
  cv::Mat stretch(1, 256, CV_8UC1);
  for (int y = 0; y < 256; ++y) {
    stretch.at<uint8_t>(y) = cv::saturate_cast<uint8_t>(std::lround((y - 16) * 255.0 / 219.0));
  }
  cv::LUT(out.mat, stretch, out.mat);
  return std::move(out.frame);
}

absl::StatusOr<Frame> ToMono8Impl(const Frame& frame, int mono16_bits) {
  if (absl::Status status = CheckMono16Bits(mono16_bits); !status.ok()) return status;
  if (absl::Status status = CheckLayout(frame); !status.ok()) return status;
  switch (frame.format) {
    case PixelFormat::kMono8:
      return Packed(frame);
    case PixelFormat::kMono16:
      return Mono16ToMono8(frame, mono16_bits);
    case PixelFormat::kRgb8:
      return Convert(frame, PixelFormat::kMono8, cv::COLOR_RGB2GRAY);
    case PixelFormat::kBgr8:
      return Convert(frame, PixelFormat::kMono8, cv::COLOR_BGR2GRAY);
    case PixelFormat::kYuyv:
      return YuyvToMono8(frame);
    case PixelFormat::kMjpeg:
      return DecodeJpeg(frame, PixelFormat::kMono8);
    case PixelFormat::kBayerRggb8:
    case PixelFormat::kBayerBggr8:
    case PixelFormat::kBayerGrbg8:
    case PixelFormat::kBayerGbrg8:
      return Convert(frame, PixelFormat::kMono8, LayoutOf(frame.format).to_gray);
  }
  return absl::InvalidArgumentError(fmt::format("{}: unknown pixel format", Describe(frame)));
}

absl::StatusOr<Frame> ToBgr8Impl(const Frame& frame, int mono16_bits) {
  if (absl::Status status = CheckMono16Bits(mono16_bits); !status.ok()) return status;
  if (absl::Status status = CheckLayout(frame); !status.ok()) return status;
  switch (frame.format) {
    case PixelFormat::kMono8:
      return Convert(frame, PixelFormat::kBgr8, cv::COLOR_GRAY2BGR);
    case PixelFormat::kMono16:
      return Convert(Mono16ToMono8(frame, mono16_bits), PixelFormat::kBgr8, cv::COLOR_GRAY2BGR);
    case PixelFormat::kRgb8:
      return Convert(frame, PixelFormat::kBgr8, cv::COLOR_RGB2BGR);
    case PixelFormat::kBgr8:
      return Packed(frame);
    case PixelFormat::kYuyv:
      return Convert(frame, PixelFormat::kBgr8, cv::COLOR_YUV2BGR_YUYV);
    case PixelFormat::kMjpeg:
      return DecodeJpeg(frame, PixelFormat::kBgr8);
    case PixelFormat::kBayerRggb8:
    case PixelFormat::kBayerBggr8:
    case PixelFormat::kBayerGrbg8:
    case PixelFormat::kBayerGbrg8:
      return Convert(frame, PixelFormat::kBgr8, LayoutOf(frame.format).to_bgr);
  }
  return absl::InvalidArgumentError(fmt::format("{}: unknown pixel format", Describe(frame)));
}

// Blue, green, red of pixel `x` in a row of a Mono8 or Bgr8 frame.
struct Bgr {
  int b, g, r;
};

Bgr PixelAt(const uint8_t* row, int x, bool mono) {
  if (mono) return {row[x], row[x], row[x]};
  return {row[3 * x], row[3 * x + 1], row[3 * x + 2]};
}

// Limited-range BT.601, the inverse of OpenCV's COLOR_YUV2BGR_YUYV; each pair
// of pixels shares the chroma of its mean colour.
Frame EncodeYuyv(const Frame& frame, bool mono) {
  Output out = NewPacked(frame, PixelFormat::kYuyv);
  const auto luma = [](const Bgr& p) {
    return cv::saturate_cast<uint8_t>(16.0 + 0.256788 * p.r + 0.504129 * p.g + 0.097906 * p.b);
  };
  for (int y = 0; y < frame.height; ++y) {
    const uint8_t* in = frame.Row(y);
    uint8_t* row = out.mat.ptr<uint8_t>(y);
    for (int x = 0; x < frame.width; x += 2) {
      const Bgr left = PixelAt(in, x, mono);
      const Bgr right = PixelAt(in, x + 1, mono);
      const double r = 0.5 * (left.r + right.r);
      const double g = 0.5 * (left.g + right.g);
      const double b = 0.5 * (left.b + right.b);
      row[2 * x] = luma(left);
      row[2 * x + 1] =
          cv::saturate_cast<uint8_t>(128.0 - 0.148223 * r - 0.290993 * g + 0.439216 * b);
      row[2 * x + 2] = luma(right);
      row[2 * x + 3] =
          cv::saturate_cast<uint8_t>(128.0 + 0.439216 * r - 0.367788 * g - 0.071427 * b);
    }
  }
  return std::move(out.frame);
}

Frame EncodeBayer(const Frame& frame, bool mono, PixelFormat format) {
  Output out = NewPacked(frame, format);
  const BayerLayout layout = LayoutOf(format);
  for (int y = 0; y < frame.height; ++y) {
    const uint8_t* in = frame.Row(y);
    uint8_t* row = out.mat.ptr<uint8_t>(y);
    for (int x = 0; x < frame.width; ++x) {
      row[x] = mono ? in[x] : in[3 * x + layout.channel[y % 2][x % 2]];
    }
  }
  return std::move(out.frame);
}

Frame EncodeMono16(const Frame& mono8) {
  Output out = NewPacked(mono8, PixelFormat::kMono16);
  for (int y = 0; y < mono8.height; ++y) {
    const uint8_t* in = mono8.Row(y);
    uint8_t* row = out.mat.ptr<uint8_t>(y);
    for (int x = 0; x < mono8.width; ++x) {
      row[2 * x] = 0;  // little-endian value << 8
      row[2 * x + 1] = in[x];
    }
  }
  return std::move(out.frame);
}

absl::StatusOr<Frame> EncodeJpeg(const Frame& frame, int jpeg_quality) {
  auto encoded = std::make_shared<std::vector<uint8_t>>();
  const std::vector<int> params = {cv::IMWRITE_JPEG_QUALITY, jpeg_quality};
  if (!cv::imencode(".jpg", View(frame), *encoded, params) || encoded->empty()) {
    return absl::InternalError(fmt::format("{}: JPEG encoding failed", Describe(frame)));
  }
  Frame out;
  out.width = frame.width;
  out.height = frame.height;
  out.format = PixelFormat::kMjpeg;
  out.stride = 0;
  out.size_bytes = encoded->size();
  out.sequence = frame.sequence;
  out.device_timestamp_ns = frame.device_timestamp_ns;
  out.host_timestamp_ns = frame.host_timestamp_ns;
  const uint8_t* bytes = encoded->data();
  out.data = std::shared_ptr<const uint8_t>(std::move(encoded), bytes);
  return out;
}

absl::StatusOr<Frame> EncodeAsImpl(const Frame& frame, PixelFormat format, int jpeg_quality) {
  if (frame.format != PixelFormat::kMono8 && frame.format != PixelFormat::kBgr8) {
    return absl::InvalidArgumentError(
        fmt::format("{}: EncodeAs takes a mono8 or bgr8 frame", Describe(frame)));
  }
  if (absl::Status status = CheckLayout(frame); !status.ok()) return status;
  if (format == PixelFormat::kYuyv && frame.width % 2 != 0) {
    return absl::InvalidArgumentError(
        fmt::format("{}: YUYV needs an even width (pixels come in pairs)", Describe(frame)));
  }
  if (IsBayer(format) && (frame.width < 2 || frame.height < 2)) {
    return absl::InvalidArgumentError(
        fmt::format("{}: a Bayer mosaic needs at least 2x2 pixels", Describe(frame)));
  }
  if (format == PixelFormat::kMjpeg && (jpeg_quality < 0 || jpeg_quality > 100)) {
    return absl::InvalidArgumentError(
        fmt::format("jpeg_quality = {}: expected 0 to 100", jpeg_quality));
  }
  const bool mono = frame.format == PixelFormat::kMono8;
  switch (format) {
    case PixelFormat::kMono8:
      return mono ? Packed(frame) : Convert(frame, PixelFormat::kMono8, cv::COLOR_BGR2GRAY);
    case PixelFormat::kMono16:
      return EncodeMono16(mono ? frame : Convert(frame, PixelFormat::kMono8, cv::COLOR_BGR2GRAY));
    case PixelFormat::kRgb8:
      return Convert(frame, PixelFormat::kRgb8, mono ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
    case PixelFormat::kBgr8:
      return mono ? Convert(frame, PixelFormat::kBgr8, cv::COLOR_GRAY2BGR) : Packed(frame);
    case PixelFormat::kYuyv:
      return EncodeYuyv(frame, mono);
    case PixelFormat::kMjpeg:
      return EncodeJpeg(frame, jpeg_quality);
    case PixelFormat::kBayerRggb8:
    case PixelFormat::kBayerBggr8:
    case PixelFormat::kBayerGrbg8:
    case PixelFormat::kBayerGbrg8:
      return EncodeBayer(frame, mono, format);
  }
  return absl::InvalidArgumentError(
      fmt::format("cannot encode as unknown pixel format {}", int(format)));
}

absl::Status CheckMono8OrBgr8(const Frame& frame, std::string_view function) {
  if (frame.format != PixelFormat::kMono8 && frame.format != PixelFormat::kBgr8) {
    return absl::InvalidArgumentError(
        fmt::format("{}: {} takes a mono8 or bgr8 frame", Describe(frame), function));
  }
  return CheckLayout(frame);
}

absl::StatusOr<Frame> ResizeImpl(const Frame& frame, int width, int height) {
  if (absl::Status status = CheckMono8OrBgr8(frame, "Resize"); !status.ok()) return status;
  if (width < 1 || height < 1) {
    return absl::InvalidArgumentError(
        fmt::format("{}: cannot resize to {}x{}", Describe(frame), width, height));
  }
  Frame like = frame;  // the metadata, at the new size
  like.width = width;
  like.height = height;
  Output out = NewPacked(like, frame.format);
  // INTER_AREA averages the source pixels each output pixel covers.
  cv::resize(View(frame), out.mat, out.mat.size(), 0, 0, cv::INTER_AREA);
  assert(out.mat.data == out.frame.data.get());  // resized in place, not reallocated
  return std::move(out.frame);
}

absl::StatusOr<std::vector<uint8_t>> EncodePngImpl(const Frame& frame, int compression) {
  if (absl::Status status = CheckMono8OrBgr8(frame, "EncodePng"); !status.ok()) return status;
  if (compression < 0 || compression > 9) {
    return absl::InvalidArgumentError(
        fmt::format("PNG compression = {}: expected 0 to 9", compression));
  }
  std::vector<uint8_t> file;
  if (!cv::imencode(".png", View(frame), file, {cv::IMWRITE_PNG_COMPRESSION, compression}) ||
      file.empty()) {
    return absl::InternalError(fmt::format("{}: PNG encoding failed", Describe(frame)));
  }
  return file;
}

// OpenCV reports failed assertions by throwing; none may leave this module.
template <typename F>
auto CatchOpenCv(const Frame& frame, F&& work) -> decltype(work()) {
  try {
    return work();
  } catch (const cv::Exception& e) {
    return absl::InternalError(fmt::format("{}: OpenCV failed: {}", Describe(frame), e.what()));
  }
}

}  // namespace

absl::StatusOr<Frame> ToMono8(const Frame& frame, int mono16_bits) {
  return CatchOpenCv(frame, [&] { return ToMono8Impl(frame, mono16_bits); });
}

absl::StatusOr<Frame> ToBgr8(const Frame& frame, int mono16_bits) {
  return CatchOpenCv(frame, [&] { return ToBgr8Impl(frame, mono16_bits); });
}

absl::StatusOr<Frame> EncodeAs(const Frame& frame, PixelFormat format, int jpeg_quality) {
  return CatchOpenCv(frame, [&] { return EncodeAsImpl(frame, format, jpeg_quality); });
}

absl::StatusOr<Frame> Resize(const Frame& frame, int width, int height) {
  return CatchOpenCv(frame, [&] { return ResizeImpl(frame, width, height); });
}

absl::StatusOr<std::vector<uint8_t>> EncodePng(const Frame& frame, int compression) {
  return CatchOpenCv(frame, [&] { return EncodePngImpl(frame, compression); });
}

}  // namespace iris::drivers
