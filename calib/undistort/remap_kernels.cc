#include "remap_kernels.h"

#include <cstring>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define IRIS_REMAP_X86 1
#endif

namespace iris::calib::internal {
namespace {

constexpr int kOne = 1 << kFractionBits;              // 32: weight of a whole tap
constexpr int kRound = 1 << (2 * kFractionBits - 1);  // 512: half of the 1024 total

// An output row crosses source rows diagonally, which the hardware
// prefetchers do not follow: fetch the taps `kAhead` pixels on, both rows.
// (bench/undistort_bench.cc shows the gain: BM_IrisUndistort on 1080p BGR8.)
constexpr int kAhead = 96;

inline void PrefetchTaps(const uint8_t* src, size_t stride, uint32_t entry, int channels) {
  const uint8_t* top = src + size_t(entry & kOffsetMask) * size_t(channels);
  __builtin_prefetch(top);
  __builtin_prefetch(top + stride);
}

// h = a (32 - f) + b f, then v = h0 (32 - fy) + h1 fy: exactly OpenCV's
// sum of w_ij p_ij with its weights divided by 32, rounded the same way.
template <int kChannels>
void RemapScalar(const uint8_t* src, size_t stride, const uint32_t* entries, int count,
                 uint8_t* out) {
  for (int i = 0; i < count; ++i) {
    if (i % 8 == 0 && i + kAhead < count) PrefetchTaps(src, stride, entries[i + kAhead], kChannels);
    const uint32_t entry = entries[i];
    const uint8_t* top = src + size_t(entry & kOffsetMask) * kChannels;
    const uint8_t* bottom = top + stride;
    const int fx = int(entry >> kOffsetBits) & (kOne - 1);
    const int fy = int(entry >> (kOffsetBits + kFractionBits));
    for (int c = 0; c < kChannels; ++c) {
      const int h0 = top[c] * kOne + (top[c + kChannels] - top[c]) * fx;
      const int h1 = bottom[c] * kOne + (bottom[c + kChannels] - bottom[c]) * fx;
      out[c] = uint8_t((h0 * kOne + (h1 - h0) * fy + kRound) >> (2 * kFractionBits));
    }
    out += kChannels;
  }
}

#ifdef IRIS_REMAP_X86

// Both kernels load whole words at the top-left taps of the two rows, so
// one load brings the left and right taps; pmaddubsw then blends them with
// per-pixel bytes (32 - fx, fx) and pmaddwd blends the rows with words
// (32 - fy, fy). 32 + 255 f packs the byte pair, 32 + 65535 f the word pair.

#define IRIS_AVX2 __attribute__((target("avx2")))

IRIS_AVX2 inline __m256i BlendMono8x8(const int* top, const int* bottom, const uint32_t* entries) {
  const __m256i entry = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(entries));
  const __m256i offset = _mm256_and_si256(entry, _mm256_set1_epi32(int(kOffsetMask)));
  const __m256i top4 = _mm256_i32gather_epi32(top, offset, 1);
  const __m256i bottom4 = _mm256_i32gather_epi32(bottom, offset, 1);
  const __m256i one = _mm256_set1_epi32(kOne);
  const __m256i fx = _mm256_and_si256(_mm256_srli_epi32(entry, kOffsetBits), _mm256_set1_epi32(31));
  const __m256i fy = _mm256_srli_epi32(entry, kOffsetBits + kFractionBits);
  const __m256i wx = _mm256_add_epi32(_mm256_sub_epi32(_mm256_slli_epi32(fx, 8), fx), one);
  const __m256i wy = _mm256_add_epi32(_mm256_sub_epi32(_mm256_slli_epi32(fy, 16), fy), one);
  // The gathered bytes 2 and 3 meet zero weights: each dword holds h alone.
  const __m256i h0 = _mm256_maddubs_epi16(top4, wx);
  const __m256i h1 = _mm256_maddubs_epi16(bottom4, wx);
  const __m256i v = _mm256_madd_epi16(_mm256_or_si256(h0, _mm256_slli_epi32(h1, 16)), wy);
  return _mm256_srli_epi32(_mm256_add_epi32(v, _mm256_set1_epi32(kRound)), 2 * kFractionBits);
}

IRIS_AVX2 void RemapMono8Avx2(const uint8_t* src, size_t stride, const uint32_t* entries, int count,
                              uint8_t* out) {
  const int* top = reinterpret_cast<const int*>(src);
  const int* bottom = reinterpret_cast<const int*>(src + stride);
  // After two in-lane packs the dwords hold pixels 0-3, 8-11, 16-19, 24-27,
  // 4-7, ...: put them back in order.
  const __m256i order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
  int i = 0;
  for (; i + 32 <= count; i += 32) {
    if (i + 32 + kAhead <= count) {
      PrefetchTaps(src, stride, entries[i + kAhead], 1);
      PrefetchTaps(src, stride, entries[i + kAhead + 31], 1);
    }
    const __m256i v0 = BlendMono8x8(top, bottom, entries + i);
    const __m256i v1 = BlendMono8x8(top, bottom, entries + i + 8);
    const __m256i v2 = BlendMono8x8(top, bottom, entries + i + 16);
    const __m256i v3 = BlendMono8x8(top, bottom, entries + i + 24);
    const __m256i bytes =
        _mm256_packus_epi16(_mm256_packus_epi32(v0, v1), _mm256_packus_epi32(v2, v3));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i),
                        _mm256_permutevar8x32_epi32(bytes, order));
  }
  for (; i + 8 <= count; i += 8) {
    const __m256i v = BlendMono8x8(top, bottom, entries + i);
    const __m256i words = _mm256_packus_epi32(v, v);
    const __m256i bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(words, words), order);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(out + i), _mm256_castsi256_si128(bytes));
  }
  RemapScalar<1>(src, stride, entries + i, count - i, out + i);
}

// Four BGR pixels: words (B, G, R, 0) per pixel, pixels 0 1 | 2 3 per lane.
// Plain 8-byte loads rather than a qword gather: faster on Zen 5
// (1.99 vs 2.29 cycles per pixel) and not at the mercy of gather microcode.
IRIS_AVX2 inline __m256i BlendBgr8x4(const uint8_t* src, size_t stride, const uint32_t* entries) {
  long long top[4], bottom[4];
  for (int k = 0; k < 4; ++k) {
    const uint8_t* tap = src + size_t(entries[k] & kOffsetMask) * 3;
    std::memcpy(&top[k], tap, 8);
    std::memcpy(&bottom[k], tap + stride, 8);
  }
  // B0 G0 R0 B1 G1 R1 . . -> B0 B1 G0 G1 R0 R1 0 0
  const __m256i pairs = _mm256_setr_epi8(0, 3, 1, 4, 2, 5, -1, -1, 8, 11, 9, 12, 10, 13, -1, -1, 0,
                                         3, 1, 4, 2, 5, -1, -1, 8, 11, 9, 12, 10, 13, -1, -1);
  const __m256i top2 =
      _mm256_shuffle_epi8(_mm256_setr_epi64x(top[0], top[1], top[2], top[3]), pairs);
  const __m256i bottom2 =
      _mm256_shuffle_epi8(_mm256_setr_epi64x(bottom[0], bottom[1], bottom[2], bottom[3]), pairs);
  const __m128i entry = _mm_loadu_si128(reinterpret_cast<const __m128i*>(entries));
  const __m128i one = _mm_set1_epi32(kOne);
  const __m128i fx = _mm_and_si128(_mm_srli_epi32(entry, kOffsetBits), _mm_set1_epi32(31));
  const __m128i fy = _mm_srli_epi32(entry, kOffsetBits + kFractionBits);
  const __m128i wx = _mm_add_epi32(_mm_sub_epi32(_mm_slli_epi32(fx, 8), fx), one);
  const __m128i wy = _mm_add_epi32(_mm_sub_epi32(_mm_slli_epi32(fy, 16), fy), one);
  // One qword per pixel with its byte pair in every word.
  const __m256i wx4 = _mm256_shuffle_epi8(
      _mm256_cvtepu32_epi64(wx), _mm256_setr_epi8(0, 1, 0, 1, 0, 1, 0, 1, 8, 9, 8, 9, 8, 9, 8, 9, 0,
                                                  1, 0, 1, 0, 1, 0, 1, 8, 9, 8, 9, 8, 9, 8, 9));
  const __m256i h0 = _mm256_maddubs_epi16(top2, wx4);  // h0B h0G h0R 0 per pixel
  const __m256i h1 = _mm256_maddubs_epi16(bottom2, wx4);
  // Per lane: low = its first pixel, high = its second (h0c h1c per channel).
  const __m256i wy256 = _mm256_castsi128_si256(wy);
  const __m256i wy_low =
      _mm256_permutevar8x32_epi32(wy256, _mm256_setr_epi32(0, 0, 0, 0, 2, 2, 2, 2));
  const __m256i wy_high =
      _mm256_permutevar8x32_epi32(wy256, _mm256_setr_epi32(1, 1, 1, 1, 3, 3, 3, 3));
  const __m256i round = _mm256_set1_epi32(kRound);
  const __m256i v_low = _mm256_srli_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpacklo_epi16(h0, h1), wy_low), round),
      2 * kFractionBits);
  const __m256i v_high = _mm256_srli_epi32(
      _mm256_add_epi32(_mm256_madd_epi16(_mm256_unpackhi_epi16(h0, h1), wy_high), round),
      2 * kFractionBits);
  return _mm256_packus_epi32(v_low, v_high);
}

IRIS_AVX2 void RemapBgr8Avx2(const uint8_t* src, size_t stride, const uint32_t* entries, int count,
                             uint8_t* out) {
  // Pixels as dwords (B G R 0): 0 1 4 5 | 2 3 6 7 after the pack.
  const __m256i order = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
  const __m256i drop_zero =
      _mm256_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8,
                       9, 10, 12, 13, 14, -1, -1, -1, -1);
  const __m256i join = _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 7, 7);
  int i = 0;
  for (; i + 8 <= count; i += 8) {
    if (i + 8 + kAhead <= count) PrefetchTaps(src, stride, entries[i + kAhead + 7], 3);
    const __m256i a = BlendBgr8x4(src, stride, entries + i);
    const __m256i b = BlendBgr8x4(src, stride, entries + i + 4);
    __m256i bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(a, b), order);
    bytes = _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(bytes, drop_zero), join);
    uint8_t* dst = out + 3 * i;
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst), _mm256_castsi256_si128(bytes));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(dst + 16), _mm256_extracti128_si256(bytes, 1));
  }
  RemapScalar<3>(src, stride, entries + i, count - i, out + 3 * i);
}

#undef IRIS_AVX2

#endif  // IRIS_REMAP_X86

}  // namespace

RemapKernels ScalarKernels() { return {&RemapScalar<1>, &RemapScalar<3>}; }

RemapKernels BestKernels() {
#if defined(__AVX2__)
  return {&RemapMono8Avx2, &RemapBgr8Avx2};  // built for AVX2 machines only
#elif defined(IRIS_REMAP_X86)
  // Default flags target any x86-64: ask the CPU once.
  static const bool avx2 = __builtin_cpu_supports("avx2");
  if (avx2) return {&RemapMono8Avx2, &RemapBgr8Avx2};
  return ScalarKernels();
#else
  return ScalarKernels();
#endif
}

}  // namespace iris::calib::internal
