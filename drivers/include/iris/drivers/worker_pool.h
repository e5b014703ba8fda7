// Helper threads kept between calls, for work split into chunks (the rows of
// a frame): the renderer of the simulated camera and the undistortion share
// it, so neither starts a thread per frame.
//
// Contract:
//   - Run(helpers, chunks, chunk) calls chunk(c) exactly once for every c in
//     [0, chunks), on the caller and on up to `helpers` of the pool's threads,
//     and returns when every call has returned. Which thread runs which chunk
//     is not fixed: results must not depend on it (seed per row, not per
//     chunk).
//   - Chunks are claimed one at a time, in order, under a mutex: a helper the
//     scheduler wakes late only takes what is left, and the caller never
//     waits for a helper that has not started. Split the work into a few
//     chunks per thread so that a late thread costs little.
//   - One Run at a time uses the helpers. A Run that overlaps another (from
//     another thread, or from inside a chunk) runs all its chunks on its own
//     caller: it never blocks on the other and never deadlocks.
//   - Helper threads start on the first Run that wants them and live until
//     the pool is destroyed; the destructor joins them. Not movable.
//
// Example:
//   WorkerPool pool;  // a member, kept from frame to frame
//   pool.Run(/*helpers=*/1, /*chunks=*/rows, [&](int row) { RenderRow(row); });
//
// WARNING: a chunk must not throw (on a helper thread that ends the
// process) and must not destroy the pool it runs on.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace iris::drivers {

class WorkerPool {
 public:
  WorkerPool();
  ~WorkerPool();  // stops and joins the helper threads

  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // Calls chunk(c) once for every c in [0, chunks); see the contract above.
  // helpers <= 0 (or chunks <= 1) runs every chunk on the caller.
  void Run(int helpers, int chunks, const std::function<void(int)>& chunk);

  // Helper threads started so far (they are never stopped before the pool).
  int HelperThreads() const;

 private:
  void RunChunks(std::unique_lock<std::mutex>& lock);
  void Loop(int index);

  std::mutex run_mutex_;  // held by the Run that uses the helpers
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::vector<std::thread> threads_;
  const std::function<void(int)>* chunk_ = nullptr;
  int next_ = 0;
  int chunks_ = 0;
  int in_flight_ = 0;
  int active_helpers_ = 0;
  uint64_t generation_ = 0;
  bool stop_ = false;
};

}  // namespace iris::drivers
