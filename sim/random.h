// Seedable random numbers that draw the same values on every platform
// (std::uniform_real_distribution and std::normal_distribution are
// implementation-defined), so a scene reproduces frame for frame.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

namespace iris::sim::internal {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Independent streams: the views and the noise of one seed must not share draws.
enum class Stream : uint64_t { kViews = 1, kNoise = 2, kLighting = 3, kRigCameraNoise = 4 };

inline uint64_t StreamSeed(uint64_t seed, Stream stream, uint64_t index, uint64_t sub = 0) {
  return SplitMix64(SplitMix64(SplitMix64(seed ^ (uint64_t(stream) << 56)) ^ index) ^ sub);
}

// For the few draws of a view.
class Random {
 public:
  explicit Random(uint64_t seed) : engine_(seed) {}

  double Uniform() { return double(engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }

 private:
  std::mt19937_64 engine_;
};

// Standard normal quantiles at the midpoints of 2^16 equal-probability bins:
// a Gaussian to within the 8-bit output's resolution (tails end at 4.3 sigma).
const float* NormalQuantiles();

// Per-pixel noise: four standard normal draws per 64-bit SplitMix64 output
// and a table lookup each, an order of magnitude cheaper than Box-Muller.
class FastNormal {
 public:
  explicit FastNormal(uint64_t seed) : state_(seed), table_(NormalQuantiles()) {}

  float Next() {
    if (left_ == 0) {
      bits_ = SplitMix64(state_);
      state_ += 0x9e3779b97f4a7c15ULL;
      left_ = 4;
    }
    const float value = table_[bits_ & 0xFFFF];
    bits_ >>= 16;
    --left_;
    return value;
  }

 private:
  uint64_t state_;
  const float* table_;
  uint64_t bits_ = 0;
  int left_ = 0;
};

}  // namespace iris::sim::internal
