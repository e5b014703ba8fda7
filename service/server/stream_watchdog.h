// Ends frame streams whose client takes no frame: a Write that has blocked
// (the client's receive window full) for `idle_timeout` gets its call
// cancelled, which frees the stream's slot and its thread.
//
// Time is the watchdog's Clock (the monotonic one in irisd), so a wall clock
// that jumps neither ends streams early nor keeps them forever.
//
// Thread-safe. Every Watch must end before the watchdog.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <thread>

#include "absl/time/time.h"
#include "grpcpp/server_context.h"
#include "iris/drivers/clock.h"

namespace iris::service {

class StreamWatchdog {
 public:
  struct Entry {
    grpc::ServerContext* context = nullptr;
    int64_t writing_since_ns = -1;  // -1: not in a Write
    bool timed_out = false;
  };

  // One stream's registration; unregisters when destroyed.
  class Watch {
   public:
    ~Watch();
    // Around each Write of the stream.
    void BeginWrite();
    void EndWrite();
    // Whether the watchdog cancelled the call.
    bool TimedOut() const;

   private:
    friend class StreamWatchdog;
    Watch(StreamWatchdog* watchdog, std::list<Entry>::iterator entry)
        : watchdog_(watchdog), entry_(entry) {}
    StreamWatchdog* watchdog_;
    std::list<Entry>::iterator entry_;
  };

  // idle_timeout <= 0: streams are never ended for it (and no thread runs).
  StreamWatchdog(std::shared_ptr<drivers::Clock> clock, absl::Duration idle_timeout);
  ~StreamWatchdog();

  std::unique_ptr<Watch> Add(grpc::ServerContext* context);
  absl::Duration idle_timeout() const { return idle_timeout_; }

 private:
  void Run();

  const std::shared_ptr<drivers::Clock> clock_;
  const absl::Duration idle_timeout_;
  const std::unique_ptr<drivers::Clock::Waiter> waiter_;
  mutable std::mutex mutex_;
  std::list<Entry> entries_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace iris::service
