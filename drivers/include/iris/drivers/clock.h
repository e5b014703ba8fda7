// The time a component paces and stamps itself by, given to it so that a
// test can drive it: the simulated camera's frame pacing and host
// timestamps, the grabber's rate estimate and reconnect waits.
//
// Production code uses MonotonicClock() (CLOCK_MONOTONIC); tests give a
// ManualClock and move it themselves, then assert on sequence numbers and
// device time rather than on how long something took.
//
// Example (a component with a mutex `mutex_` and a state to wait for):
//   std::unique_ptr<Clock::Waiter> waiter_ = clock->NewWaiter();
//   // the waiting thread:
//   std::unique_lock lock(mutex_);
//   while (!ready_ && clock->NowNs() < deadline_ns) waiter_->WaitUntil(lock, deadline_ns);
//   // another thread:
//   { std::lock_guard lock(mutex_); ready_ = true; }
//   waiter_->WakeAll();
#pragma once

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>

#include "absl/time/time.h"

namespace iris::drivers {

// Nanoseconds on CLOCK_MONOTONIC: the clock of Frame::host_timestamp_ns.
int64_t MonotonicNowNs();

// Thread-safe.
class Clock {
 public:
  // One place where threads sleep until a time on this clock, or until
  // another thread wakes them. Thread-safe; it must not outlive its clock.
  class Waiter {
   public:
    virtual ~Waiter() = default;
    // With `lock` held: releases it, blocks until the clock reaches
    // `deadline_ns`, WakeAll() is called, or spuriously, and takes `lock`
    // again. Callers loop on their own condition, as with a condition
    // variable.
    virtual void WaitUntil(std::unique_lock<std::mutex>& lock, int64_t deadline_ns) = 0;
    // Wakes every thread in WaitUntil. Change what they wait for under their
    // lock first; calling with or without that lock held is fine.
    virtual void WakeAll() = 0;
  };

  virtual ~Clock() = default;
  // Nanoseconds from an arbitrary epoch; never decreases.
  virtual int64_t NowNs() const = 0;
  virtual std::unique_ptr<Waiter> NewWaiter() = 0;

  // NowNs() + `duration`, saturating (an infinite duration gives INT64_MAX).
  int64_t DeadlineNs(absl::Duration duration) const;
};

// CLOCK_MONOTONIC (MonotonicNowNs); waits sleep on a condition variable.
// One shared instance.
std::shared_ptr<Clock> MonotonicClock();

// A clock that moves only when told, for tests. Starts at `start_ns`.
class ManualClock : public Clock {
 public:
  explicit ManualClock(int64_t start_ns = 0) : now_ns_(start_ns) {}

  int64_t NowNs() const override;
  std::unique_ptr<Waiter> NewWaiter() override;

  // Moves the clock forward (a negative duration is ignored) and wakes every
  // waiting thread, whose deadlines may have passed.
  void Advance(absl::Duration duration);
  // Threads blocked in a WaitUntil of this clock now: lets a test wait until
  // a component is asleep before it moves the clock.
  int Sleepers() const;

 private:
  class ManualWaiter;

  mutable std::mutex mutex_;
  std::condition_variable moved_;  // Advance and every WakeAll notify it
  int64_t now_ns_;
  int sleepers_ = 0;
};

}  // namespace iris::drivers
