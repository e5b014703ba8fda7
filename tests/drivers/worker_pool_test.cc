#include "iris/drivers/worker_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

namespace iris::drivers {
namespace {

// Long enough never to fire on a loaded machine; it only turns a hang into a
// failure.
constexpr auto kHangBound = std::chrono::seconds(60);

std::vector<int> CallsPerChunk(WorkerPool& pool, int helpers, int chunks) {
  std::vector<std::atomic<int>> calls(static_cast<size_t>(chunks));
  pool.Run(helpers, chunks, [&](int c) { ++calls[size_t(c)]; });
  std::vector<int> counts;
  for (const auto& n : calls) counts.push_back(n.load());
  return counts;
}

TEST(WorkerPool, RunsEveryChunkExactlyOnce) {
  WorkerPool pool;
  for (int helpers : {0, 1, 3}) {
    for (int chunks : {0, 1, 2, 7, 64}) {
      EXPECT_EQ(CallsPerChunk(pool, helpers, chunks), std::vector<int>(size_t(chunks), 1))
          << helpers << " helpers, " << chunks << " chunks";
    }
  }
}

TEST(WorkerPool, KeepsItsThreadsFromRunToRun) {
  WorkerPool pool;
  EXPECT_EQ(pool.HelperThreads(), 0);
  for (int run = 0; run < 200; ++run) {
    ASSERT_EQ(CallsPerChunk(pool, 2, 16), std::vector<int>(16, 1)) << "run " << run;
  }
  EXPECT_EQ(pool.HelperThreads(), 2);
  // Fewer helpers later: the pool keeps what it started.
  EXPECT_EQ(CallsPerChunk(pool, 1, 16), std::vector<int>(16, 1));
  EXPECT_EQ(pool.HelperThreads(), 2);
}

TEST(WorkerPool, WithoutHelpersEveryChunkRunsOnTheCaller) {
  WorkerPool pool;
  std::set<std::thread::id> threads;
  pool.Run(0, 8, [&](int) { threads.insert(std::this_thread::get_id()); });
  EXPECT_EQ(threads, std::set<std::thread::id>{std::this_thread::get_id()});
  EXPECT_EQ(pool.HelperThreads(), 0);
}

TEST(WorkerPool, AHelperRunsChunksBesideTheCaller) {
  // Two chunks that each wait for the other to have started: they can only
  // both finish when two threads run them at once.
  WorkerPool pool;
  std::mutex mutex;
  std::condition_variable changed;
  int started = 0;
  bool both_ran_at_once = true;
  pool.Run(1, 2, [&](int) {
    std::unique_lock lock(mutex);
    ++started;
    changed.notify_all();
    if (!changed.wait_for(lock, kHangBound, [&] { return started == 2; })) {
      both_ran_at_once = false;
    }
  });
  EXPECT_TRUE(both_ran_at_once);
}

TEST(WorkerPool, AnOverlappingRunRunsAloneOnItsCaller) {
  WorkerPool pool;
  std::mutex mutex;
  std::condition_variable changed;
  bool first_running = false;
  bool second_done = false;
  std::thread first([&] {
    pool.Run(1, 2, [&](int c) {
      if (c != 0) return;
      std::unique_lock lock(mutex);
      first_running = true;
      changed.notify_all();
      changed.wait_for(lock, kHangBound, [&] { return second_done; });
    });
  });
  {
    std::unique_lock lock(mutex);
    ASSERT_TRUE(changed.wait_for(lock, kHangBound, [&] { return first_running; }));
  }
  std::set<std::thread::id> threads;
  int calls = 0;
  pool.Run(1, 6, [&](int) {
    threads.insert(std::this_thread::get_id());
    ++calls;
  });
  {
    std::lock_guard lock(mutex);
    second_done = true;
  }
  changed.notify_all();
  first.join();
  EXPECT_EQ(calls, 6);
  EXPECT_EQ(threads, std::set<std::thread::id>{std::this_thread::get_id()});
}

TEST(WorkerPool, ARunFromInsideAChunkRunsInline) {
  WorkerPool pool;
  std::atomic<int> inner_calls{0};
  pool.Run(1, 4, [&](int) { pool.Run(1, 3, [&](int) { ++inner_calls; }); });
  EXPECT_EQ(inner_calls.load(), 12);
}

}  // namespace
}  // namespace iris::drivers
