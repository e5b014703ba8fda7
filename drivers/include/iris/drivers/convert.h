// Conversion of any PixelFormat to the two formats processing uses.
// (OpenCV does the work; its headers stay out of here.)
//
// Results are packed (stride = PackedStride) and keep the sequence and
// timestamps. A frame already packed in the wanted format is returned as is,
// sharing its pixels. YUYV is limited-range BT.601 (as OpenCV reads it), so
// its grey is Y stretched from 16..235 to 0..255, agreeing with ToBgr8.
#pragma once

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"

namespace iris::drivers {

// Grey, 8 bits. Mono16 keeps the high byte of the significant bits
// (`mono16_bits`, 16 unless the camera packs 10 or 12 bits low).
// InvalidArgument for a corrupt MJPEG or a buffer smaller than the size says.
absl::StatusOr<Frame> ToMono8(const Frame& frame, int mono16_bits = 16);
// Blue-green-red, 8 bits per channel; Bayer is demosaiced, MJPEG decoded.
absl::StatusOr<Frame> ToBgr8(const Frame& frame, int mono16_bits = 16);
// The inverse, for simulated cameras and tests: encodes a Mono8 or Bgr8 frame
// as `format` (Bayer keeps each site's colour; MJPEG at `jpeg_quality`).
absl::StatusOr<Frame> EncodeAs(const Frame& frame, PixelFormat format, int jpeg_quality = 95);

}  // namespace iris::drivers
