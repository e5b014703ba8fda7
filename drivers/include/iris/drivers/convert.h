// Conversion of any PixelFormat to the two formats processing uses.
// (OpenCV does the work; its headers stay out of here.)
//
// Results are packed (stride = PackedStride) and keep the sequence and
// timestamps. A frame already packed in the wanted format is returned as is,
// sharing its pixels. YUYV is limited-range BT.601 (as OpenCV reads it), so
// its grey is Y stretched from 16..235 to 0..255, agreeing with ToBgr8.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"

namespace iris::drivers {

// Grey, 8 bits. Mono16 keeps the high byte of the significant bits
// (`mono16_bits`, 16 unless the camera packs 10 or 12 bits low).
// InvalidArgument for a corrupt MJPEG, one that declares another size than
// the frame's (or above 50 MP), or a buffer smaller than the size says.
absl::StatusOr<Frame> ToMono8(const Frame& frame, int mono16_bits = 16);
// Blue-green-red, 8 bits per channel; Bayer is demosaiced, MJPEG decoded.
absl::StatusOr<Frame> ToBgr8(const Frame& frame, int mono16_bits = 16);
// The inverse, for simulated cameras and tests: encodes a Mono8 or Bgr8 frame
// as `format` (Bayer keeps each site's colour; MJPEG at `jpeg_quality`).
absl::StatusOr<Frame> EncodeAs(const Frame& frame, PixelFormat format, int jpeg_quality = 95);

// A Mono8 or Bgr8 frame scaled to `width` x `height` (packed, same format,
// same sequence and timestamps), each output pixel the mean of the source
// pixels it covers: made for shrinking. InvalidArgument for another format
// or a size below 1x1.
absl::StatusOr<Frame> Resize(const Frame& frame, int width, int height);
// A Mono8 or Bgr8 frame as a PNG file, at zlib `compression` 0 (none) to 9
// (1 gives most of the size gain for a fraction of the time of the higher
// levels). InvalidArgument for another format or level.
absl::StatusOr<std::vector<uint8_t>> EncodePng(const Frame& frame, int compression = 1);

}  // namespace iris::drivers
