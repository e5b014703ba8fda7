// Decoding PNG and JPEG images to 8-bit grey, with the declared size checked
// before anything is allocated for the pixels: the one decoder of uploaded
// images (AddImage) and of image folders (`iris calibrate`).
//
// The header is read by the format's own library (libpng's png_read_info,
// libjpeg's jpeg_read_header), so the size checked is the size that will be
// decoded. Pixels are taken as stored: EXIF orientation is not applied (a
// calibration describes the sensor's rows and columns).
//
// Example:
//   absl::StatusOr<ImageHeader> header = ReadImageHeader(bytes);
//   if (!header.ok()) return header.status();       // not PNG/JPEG, corrupt
//   DecodeLimits limits{.max_pixels = 20'000'000, .cancelled = [&] { return stop; }};
//   absl::StatusOr<GreyImageBuffer> grey = DecodeGrey(bytes, limits);
//
// Thread-safe: no shared state (MemoryBudget is thread-safe).
#pragma once

#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace iris::image {

enum class ImageFormat { kPng, kJpeg };
std::string_view FormatName(ImageFormat format);  // "PNG", "JPEG"

// Images larger than this are refused unless a caller raises the cap: 50 MP
// is above the sensors calibrated in practice (8.3 MP 4K, 20-25 MP machine
// vision, 45-50 MP full frame) and bounds one decode to 50 MB of grey.
inline constexpr int64_t kDefaultMaxPixels = 50'000'000;

struct ImageHeader {
  ImageFormat format = ImageFormat::kPng;
  // As the library read them: each below 2^31, so Pixels() cannot overflow.
  int64_t width = 0;
  int64_t height = 0;
  int64_t Pixels() const { return width * height; }
};

// The format (from the signature) and the declared size, from the library's
// own header read. Nothing of the image data is decoded. InvalidArgument for
// bytes that are neither PNG nor JPEG, and for a header the library rejects
// or that is cut short (with the library's message).
absl::StatusOr<ImageHeader> ReadImageHeader(std::span<const uint8_t> bytes);

struct DecodeLimits {
  // width x height above this is ResourceExhausted before any pixel buffer
  // is allocated.
  int64_t max_pixels = kDefaultMaxPixels;
  // Polled between rows (and, for JPEG, during the input passes of a
  // progressive file): once it returns true the decode stops with Cancelled
  // within a few rows. Empty: never cancelled.
  std::function<bool()> cancelled;
};

// 8-bit grey pixels, row-major, stride = width.
struct GreyImageBuffer {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;
};

// Decodes PNG (any bit depth and colour type; colour converted with
// 0.299 R + 0.587 G + 0.114 B, alpha dropped, 16 bits cut to 8, as OpenCV
// reads grey) or JPEG (grey, YCbCr or RGB; its luminance).
//
// Errors:
// - InvalidArgument: not PNG/JPEG; a corrupt or truncated file (libpng's
//   errors, libjpeg's errors and its corrupt-data warnings such as "Premature
//   end of JPEG file"); a CMYK JPEG. The message names the format and says
//   what the library found.
// - ResourceExhausted: the declared size exceeds limits.max_pixels.
// - Cancelled: limits.cancelled returned true.
absl::StatusOr<GreyImageBuffer> DecodeGrey(std::span<const uint8_t> bytes,
                                           const DecodeLimits& limits = {});

// Bytes of memory shared by concurrent decodes (and what follows them), so
// that many callers at once cannot take more than the machine has.
// Thread-safe; must outlive its leases.
class MemoryBudget {
 public:
  explicit MemoryBudget(int64_t capacity_bytes) : capacity_(capacity_bytes) {}

  // Holds its bytes until destroyed. Move-only.
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& other) noexcept;
    Lease& operator=(Lease&& other) noexcept;
    ~Lease();
    int64_t bytes() const { return bytes_; }

   private:
    friend class MemoryBudget;
    Lease(MemoryBudget* budget, int64_t bytes) : budget_(budget), bytes_(bytes) {}
    MemoryBudget* budget_ = nullptr;
    int64_t bytes_ = 0;
  };

  // ResourceExhausted at once (saying what is in use) when `bytes` do not
  // fit beside the leases held now; it never waits.
  absl::StatusOr<Lease> Reserve(int64_t bytes);

  int64_t capacity() const { return capacity_; }
  int64_t in_use() const;

 private:
  void Release(int64_t bytes);

  const int64_t capacity_;
  mutable std::mutex mutex_;
  int64_t in_use_ = 0;
};

}  // namespace iris::image
