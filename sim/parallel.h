// Splits rows over (at most) two threads; the renderer's only concurrency.
#pragma once

#include <algorithm>
#include <thread>

#include "iris/drivers/worker_pool.h"

namespace iris::sim::internal {

// The calling thread's pool: one helper thread, kept for as long as the
// caller lives, so that a frame starts no thread. Concurrent renders on other
// threads use pools of their own.
inline drivers::WorkerPool& ThisThreadsPool() {
  thread_local drivers::WorkerPool pool;
  return pool;
}

// Calls f(begin, end) over [0, n) in two contiguous halves, on the caller and
// the pool's helper (or the caller alone on one core or for under 64 rows).
// Results must not depend on the split (seed per row, not per chunk).
template <typename F>
void ParallelRows(int n, F&& f) {
  const int threads = std::clamp(int(std::thread::hardware_concurrency()), 1, 2);
  if (threads == 1 || n < 64) {
    f(0, n);
    return;
  }
  const int half = n / 2;
  ThisThreadsPool().Run(1, 2, [&](int c) {
    if (c == 0) {
      f(0, half);
    } else {
      f(half, n);
    }
  });
}

}  // namespace iris::sim::internal
