// irisd's side of a Type=notify systemd unit with WatchdogSec=
// (deploy/systemd/irisd.service), through libsystemd's sd_notify.
//
// Ready() says READY=1 once irisd serves and, when the unit has a watchdog
// (WATCHDOG_USEC, and WATCHDOG_PID naming this process if set), starts a
// thread that says WATCHDOG=1 every half interval; Stopping() says
// STOPPING=1 and ends that thread. Outside systemd (NOTIFY_SOCKET unset)
// both do nothing. A failed send is ignored: the service keeps serving.
//
//   SystemdNotifier systemd;
//   systemd.Ready();     // after the server listens
//   ...                  // SIGTERM
//   systemd.Stopping();  // before the server shuts down
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace iris::service {

class SystemdNotifier {
 public:
  SystemdNotifier() = default;
  ~SystemdNotifier() { Stopping(); }
  SystemdNotifier(const SystemdNotifier&) = delete;
  SystemdNotifier& operator=(const SystemdNotifier&) = delete;

  // Call once; nothing after Stopping().
  void Ready();
  // Idempotent, from any thread; the destructor calls it.
  void Stopping();

 private:
  void PingUntilStopping(std::chrono::microseconds period);

  std::mutex mutex_;
  std::condition_variable stopping_changed_;
  bool stopping_ = false;
  std::thread watchdog_;
};

}  // namespace iris::service
