// Splits rows over (at most) two threads; the renderer's only concurrency.
#pragma once

#include <algorithm>
#include <thread>

namespace iris::sim::internal {

// Calls f(begin, end) over [0, n) in contiguous chunks, one per thread.
// Results must not depend on the split (seed per row, not per chunk).
template <typename F>
void ParallelRows(int n, F&& f) {
  const int threads = std::clamp(int(std::thread::hardware_concurrency()), 1, 2);
  if (threads == 1 || n < 64) {
    f(0, n);
    return;
  }
  const int half = n / 2;
  std::thread second([&] { f(half, n); });
  f(0, half);
  second.join();
}

}  // namespace iris::sim::internal
