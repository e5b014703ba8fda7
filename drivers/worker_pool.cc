#include "iris/drivers/worker_pool.h"

namespace iris::drivers {

WorkerPool::WorkerPool() = default;

WorkerPool::~WorkerPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& thread : threads_) thread.join();
}

void WorkerPool::Run(int helpers, int chunks, const std::function<void(int)>& chunk) {
  std::unique_lock run_lock(run_mutex_, std::try_to_lock);
  if (helpers <= 0 || chunks <= 1 || !run_lock.owns_lock()) {
    for (int c = 0; c < chunks; ++c) chunk(c);
    return;
  }
  std::unique_lock lock(mutex_);
  while (int(threads_.size()) < helpers) {
    const int index = int(threads_.size());
    threads_.emplace_back([this, index] { Loop(index); });
  }
  chunk_ = &chunk;
  next_ = 0;
  chunks_ = chunks;
  active_helpers_ = helpers;
  ++generation_;
  lock.unlock();
  wake_.notify_all();
  lock.lock();
  RunChunks(lock);
  idle_.wait(lock, [&] { return in_flight_ == 0; });
  chunk_ = nullptr;
  chunks_ = 0;
}

int WorkerPool::HelperThreads() const {
  std::lock_guard lock(mutex_);
  return int(threads_.size());
}

void WorkerPool::RunChunks(std::unique_lock<std::mutex>& lock) {
  while (next_ < chunks_) {
    const int c = next_++;
    const std::function<void(int)>* chunk = chunk_;
    ++in_flight_;
    lock.unlock();
    (*chunk)(c);
    lock.lock();
    if (--in_flight_ == 0 && next_ >= chunks_) idle_.notify_all();
  }
}

void WorkerPool::Loop(int index) {
  uint64_t seen = 0;
  std::unique_lock lock(mutex_);
  for (;;) {
    wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
    if (stop_) return;
    seen = generation_;
    // A pool that once ran with more helpers keeps them; only the first
    // `active_helpers_` join in.
    if (index < active_helpers_) RunChunks(lock);
  }
}

}  // namespace iris::drivers
