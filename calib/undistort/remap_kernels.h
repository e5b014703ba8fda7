// The inner loops of UndistortMap::Apply: bilinear sampling of a run of
// consecutive output pixels whose 2x2 source taps all lie inside the image.
#pragma once

#include <cstddef>
#include <cstdint>

namespace iris::calib::internal {

// One interior output pixel: the source pixel index (y0 * width + x0 of the
// top-left tap) relative to its run's base, and the fractions of the position
// in 1/32 px. Weights are OpenCV's: w00 = (32-fx)(32-fy), ..., w11 = fx fy,
// summing to 1024.
inline constexpr int kFractionBits = 5;
inline constexpr int kOffsetBits = 32 - 2 * kFractionBits;
inline constexpr uint32_t kOffsetMask = (uint32_t(1) << kOffsetBits) - 1;
// The kernels read up to this many pixels past the bottom-right tap (whole
// words); interior pixels leave that much room before the end of the image.
inline constexpr int kReadSlackPixels = 8;

constexpr uint32_t PackEntry(uint32_t offset, int fx, int fy) {
  return offset | uint32_t(fx) << kOffsetBits | uint32_t(fy) << (kOffsetBits + kFractionBits);
}

// Writes `count` output pixels to `out` (count * bytes_per_pixel bytes).
// `src` points at the run's base pixel in a packed source of `stride` bytes
// per row.
using RemapRunFn = void (*)(const uint8_t* src, size_t stride, const uint32_t* entries, int count,
                            uint8_t* out);

struct RemapKernels {
  RemapRunFn mono8;
  RemapRunFn bgr8;
};

// Portable C++.
RemapKernels ScalarKernels();
// The fastest this CPU runs (AVX2 when it has it), chosen once at run time.
RemapKernels BestKernels();

}  // namespace iris::calib::internal
