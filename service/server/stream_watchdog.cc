#include "stream_watchdog.h"

#include <algorithm>
#include <utility>

namespace iris::service {

StreamWatchdog::StreamWatchdog(std::shared_ptr<drivers::Clock> clock, absl::Duration idle_timeout)
    : clock_(clock ? std::move(clock) : drivers::MonotonicClock()),
      idle_timeout_(idle_timeout),
      waiter_(clock_->NewWaiter()) {
  if (idle_timeout_ > absl::ZeroDuration()) thread_ = std::thread([this] { Run(); });
}

StreamWatchdog::~StreamWatchdog() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  waiter_->WakeAll();
  if (thread_.joinable()) thread_.join();
}

std::unique_ptr<StreamWatchdog::Watch> StreamWatchdog::Add(grpc::ServerContext* context) {
  std::lock_guard lock(mutex_);
  entries_.push_front(Entry{.context = context});
  return std::unique_ptr<Watch>(new Watch(this, entries_.begin()));
}

StreamWatchdog::Watch::~Watch() {
  std::lock_guard lock(watchdog_->mutex_);
  watchdog_->entries_.erase(entry_);
}

void StreamWatchdog::Watch::BeginWrite() {
  {
    std::lock_guard lock(watchdog_->mutex_);
    entry_->writing_since_ns = watchdog_->clock_->NowNs();
  }
  watchdog_->waiter_->WakeAll();  // a new deadline, maybe the earliest
}

void StreamWatchdog::Watch::EndWrite() {
  std::lock_guard lock(watchdog_->mutex_);
  entry_->writing_since_ns = -1;
}

bool StreamWatchdog::Watch::TimedOut() const {
  std::lock_guard lock(watchdog_->mutex_);
  return entry_->timed_out;
}

void StreamWatchdog::Run() {
  const int64_t timeout_ns = absl::ToInt64Nanoseconds(idle_timeout_);
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    const int64_t now = clock_->NowNs();
    int64_t next_ns = INT64_MAX;
    for (Entry& entry : entries_) {
      if (entry.writing_since_ns < 0 || entry.timed_out) continue;
      const int64_t due_ns = entry.writing_since_ns + timeout_ns;
      if (due_ns <= now) {
        // Under the lock: the call (and its context) lasts while its Watch does.
        entry.timed_out = true;
        entry.context->TryCancel();
      } else {
        next_ns = std::min(next_ns, due_ns);
      }
    }
    waiter_->WaitUntil(lock, next_ns);
  }
}

}  // namespace iris::service
