// The image decoder alone, as AddImage and iris calibrate use it: the header
// read by libpng or libjpeg, the pixel cap, then the grey decode. Without
// the detection add_image_fuzzer runs, it takes thousands of inputs a
// second, so it reaches the decoder's corners sooner.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "iris/image/decode.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> bytes(data, size);
  // 4 MP: bounded memory per input (a larger declared size is refused
  // before any pixel buffer is allocated, which is what is being tested).
  const iris::image::DecodeLimits limits{.max_pixels = 4'000'000};
  auto header = iris::image::ReadImageHeader(bytes);
  auto grey = iris::image::DecodeGrey(bytes, limits);
  // A decoded image has the size its header declared, and every pixel.
  if (grey.ok()) {
    if (!header.ok() || header->width != grey->width || header->height != grey->height ||
        grey->pixels.size() != size_t(grey->width) * size_t(grey->height)) {
      std::abort();
    }
  }
  return 0;
}
