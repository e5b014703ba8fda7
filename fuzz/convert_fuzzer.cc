// Pixel-format conversions (drivers/convert.h) on frames as a driver might
// hand them over: any format, size, stride and byte count, from the input.
// A frame whose bytes do not cover its size must be InvalidArgument, never
// read past.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>

#include "iris/drivers/convert.h"
#include "iris/drivers/frame.h"

namespace {

// The header of each input: format, width, height, stride (little-endian),
// Mono16's significant bits; the pixels follow.
constexpr size_t kHeader = 8;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace iris::drivers;
  if (size < kHeader) return 0;
  constexpr size_t kNumFormats = sizeof(kAllPixelFormats) / sizeof(kAllPixelFormats[0]);
  Frame frame;
  frame.format = kAllPixelFormats[data[0] % kNumFormats];
  // Up to 1023 x 1023: large enough for every code path, small enough to be fast.
  frame.width = (data[1] | (data[2] << 8)) % 1024;
  frame.height = (data[3] | (data[4] << 8)) % 1024;
  const int packed = PackedStride(frame.format, frame.width);
  // Mostly the packed stride, sometimes padded, sometimes too short.
  const int stride_choice = data[5] % 4;
  frame.stride = stride_choice == 0   ? packed
                 : stride_choice == 1 ? packed + data[5] / 4
                 : stride_choice == 2 ? packed - data[5] / 4
                                      : 0;
  const int mono16_bits = 8 + data[6] % 9;  // 8..16
  const uint8_t operations = data[7];
  // The pixels in a buffer of exactly their size, so that ASan sees any read
  // beyond it.
  frame.size_bytes = size - kHeader;
  auto pixels = std::shared_ptr<uint8_t[]>(new uint8_t[frame.size_bytes]);
  if (frame.size_bytes > 0) std::memcpy(pixels.get(), data + kHeader, frame.size_bytes);
  frame.data = std::shared_ptr<const uint8_t>(pixels, pixels.get());

  auto mono = ToMono8(frame, mono16_bits);
  if (mono.ok() && (operations & 1)) {
    (void)Resize(*mono, 1 + mono->width / 3, 1 + mono->height / 2);
  }
  if (operations & 2) {
    auto bgr = ToBgr8(frame, mono16_bits);
    if (bgr.ok() && (operations & 4))
      (void)EncodeAs(*bgr, kAllPixelFormats[(operations >> 3) % 10]);
  }
  return 0;
}
