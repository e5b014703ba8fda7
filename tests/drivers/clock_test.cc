#include "iris/drivers/clock.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "test_support.h"

namespace iris::drivers {
namespace {

using test_support::Eventually;

// A thread that waits on `clock` until `deadline_ns` or until Release().
class Sleeper {
 public:
  Sleeper(Clock& clock, int64_t deadline_ns)
      : clock_(clock), waiter_(clock.NewWaiter()), thread_([this, deadline_ns] {
          std::unique_lock lock(mutex_);
          while (!released_ && clock_.NowNs() < deadline_ns) waiter_->WaitUntil(lock, deadline_ns);
          woke_at_ns_ = clock_.NowNs();
          done_ = true;
        }) {}
  ~Sleeper() {
    Release();
    thread_.join();
  }
  void Release() {
    {
      std::lock_guard lock(mutex_);
      released_ = true;
    }
    waiter_->WakeAll();
  }
  bool done() const {
    std::lock_guard lock(mutex_);
    return done_;
  }
  int64_t woke_at_ns() const {
    std::lock_guard lock(mutex_);
    return woke_at_ns_;
  }

 private:
  Clock& clock_;
  const std::unique_ptr<Clock::Waiter> waiter_;
  mutable std::mutex mutex_;
  bool released_ = false;
  bool done_ = false;
  int64_t woke_at_ns_ = -1;
  std::thread thread_;
};

TEST(ManualClock, MovesOnlyWhenAdvanced) {
  ManualClock clock(1000);
  EXPECT_EQ(clock.NowNs(), 1000);
  clock.Advance(absl::Microseconds(3));
  EXPECT_EQ(clock.NowNs(), 4000);
  clock.Advance(absl::Seconds(-1));
  EXPECT_EQ(clock.NowNs(), 4000) << "a clock never goes back";
}

TEST(ManualClock, ASleeperWakesWhenTheClockReachesItsDeadline) {
  ManualClock clock;
  Sleeper sleeper(clock, 100'000'000);
  ASSERT_TRUE(Eventually([&] { return clock.Sleepers() == 1; }));
  clock.Advance(absl::Milliseconds(60));
  // Woken to look at the clock, it finds 60 ms and sleeps again.
  ASSERT_TRUE(Eventually([&] { return clock.Sleepers() == 1; }));
  EXPECT_FALSE(sleeper.done());
  clock.Advance(absl::Milliseconds(40));
  ASSERT_TRUE(Eventually([&] { return sleeper.done(); }));
  EXPECT_EQ(sleeper.woke_at_ns(), 100'000'000);
  EXPECT_EQ(clock.Sleepers(), 0);
}

TEST(ManualClock, WakeAllEndsASleepBeforeItsDeadline) {
  ManualClock clock;
  Sleeper sleeper(clock, std::numeric_limits<int64_t>::max());
  ASSERT_TRUE(Eventually([&] { return clock.Sleepers() == 1; }));
  sleeper.Release();
  ASSERT_TRUE(Eventually([&] { return sleeper.done(); }));
  EXPECT_EQ(sleeper.woke_at_ns(), 0) << "the clock did not move";
}

TEST(ManualClock, WaitUntilAPassedDeadlineReturnsAtOnce) {
  ManualClock clock(500);
  std::mutex mutex;
  std::unique_lock lock(mutex);
  clock.NewWaiter()->WaitUntil(lock, 500);
  EXPECT_TRUE(lock.owns_lock());
  EXPECT_EQ(clock.Sleepers(), 0);
}

TEST(Clock, DeadlineSaturatesAndNeverLiesInThePast) {
  ManualClock clock(7);
  EXPECT_EQ(clock.DeadlineNs(absl::Nanoseconds(5)), 12);
  EXPECT_EQ(clock.DeadlineNs(absl::ZeroDuration()), 7);
  EXPECT_EQ(clock.DeadlineNs(absl::Seconds(-3)), 7);
  EXPECT_EQ(clock.DeadlineNs(absl::InfiniteDuration()), std::numeric_limits<int64_t>::max());
}

TEST(MonotonicClock, ReadsCLOCK_MONOTONIC) {
  const std::shared_ptr<Clock> clock = MonotonicClock();
  EXPECT_EQ(clock, MonotonicClock()) << "one shared instance";
  const int64_t before = MonotonicNowNs();
  const int64_t now = clock->NowNs();
  EXPECT_LE(before, now);
  EXPECT_LE(now, MonotonicNowNs());
}

TEST(MonotonicClock, WakeAllEndsASleepBeforeItsDeadline) {
  const std::shared_ptr<Clock> clock = MonotonicClock();
  // An hour away: only WakeAll can end it before the test's time limit.
  Sleeper sleeper(*clock, clock->DeadlineNs(absl::Hours(1)));
  absl::SleepFor(absl::Milliseconds(20));  // most likely asleep by then
  sleeper.Release();
  ASSERT_TRUE(Eventually([&] { return sleeper.done(); }));
}

}  // namespace
}  // namespace iris::drivers
