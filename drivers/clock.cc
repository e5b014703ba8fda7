#include "iris/drivers/clock.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <limits>

namespace iris::drivers {
namespace {

// The longest single sleep: callers loop anyway, and a longer wait_for could
// overflow the condition variable's own clock arithmetic.
constexpr int64_t kMaxSleepNs = int64_t(3600) * 1'000'000'000;

class MonotonicWaiter : public Clock::Waiter {
 public:
  void WaitUntil(std::unique_lock<std::mutex>& lock, int64_t deadline_ns) override {
    const int64_t wait_ns = deadline_ns - MonotonicNowNs();
    if (wait_ns <= 0) return;
    wake_.wait_for(lock, std::chrono::nanoseconds(std::min(wait_ns, kMaxSleepNs)));
  }
  void WakeAll() override { wake_.notify_all(); }

 private:
  std::condition_variable wake_;
};

class MonotonicClockImpl : public Clock {
 public:
  int64_t NowNs() const override { return MonotonicNowNs(); }
  std::unique_ptr<Waiter> NewWaiter() override { return std::make_unique<MonotonicWaiter>(); }
};

}  // namespace

int64_t MonotonicNowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int64_t Clock::DeadlineNs(absl::Duration duration) const {
  const int64_t now = NowNs();
  if (duration <= absl::ZeroDuration()) return now;
  const int64_t limit = std::numeric_limits<int64_t>::max() - now;
  if (duration >= absl::Nanoseconds(limit)) return std::numeric_limits<int64_t>::max();
  return now + absl::ToInt64Nanoseconds(duration);
}

std::shared_ptr<Clock> MonotonicClock() {
  static const std::shared_ptr<Clock> clock = std::make_shared<MonotonicClockImpl>();
  return clock;
}

// Sleeps on the clock's own condition variable, under the clock's mutex, so
// that neither an Advance nor a WakeAll can slip in between the deadline check
// and the sleep. The caller's lock is always taken before the clock's.
class ManualClock::ManualWaiter : public Clock::Waiter {
 public:
  explicit ManualWaiter(ManualClock* clock) : clock_(clock) {}

  void WaitUntil(std::unique_lock<std::mutex>& lock, int64_t deadline_ns) override {
    std::unique_lock clock_lock(clock_->mutex_);
    if (clock_->now_ns_ >= deadline_ns) return;
    lock.unlock();
    ++clock_->sleepers_;
    clock_->moved_.wait(clock_lock);
    --clock_->sleepers_;
    clock_lock.unlock();
    lock.lock();
  }

  void WakeAll() override {
    { std::lock_guard clock_lock(clock_->mutex_); }
    clock_->moved_.notify_all();
  }

 private:
  ManualClock* const clock_;
};

int64_t ManualClock::NowNs() const {
  std::lock_guard lock(mutex_);
  return now_ns_;
}

std::unique_ptr<Clock::Waiter> ManualClock::NewWaiter() {
  return std::make_unique<ManualWaiter>(this);
}

void ManualClock::Advance(absl::Duration duration) {
  {
    std::lock_guard lock(mutex_);
    if (duration > absl::ZeroDuration()) now_ns_ += absl::ToInt64Nanoseconds(duration);
  }
  moved_.notify_all();
}

int ManualClock::Sleepers() const {
  std::lock_guard lock(mutex_);
  return sleepers_;
}

}  // namespace iris::drivers
