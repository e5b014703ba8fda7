#include "systemd_notify.h"

#include <systemd/sd-daemon.h>

#include <cstdint>
#include <cstdlib>
#include <utility>

namespace iris::service {
namespace {

// Not started by systemd (or another service manager speaking its protocol).
bool Supervised() { return std::getenv("NOTIFY_SOCKET") != nullptr; }

}  // namespace

void SystemdNotifier::Ready() {
  if (!Supervised()) return;
  sd_notify(0, "READY=1");
  uint64_t watchdog_usec = 0;
  if (sd_watchdog_enabled(0, &watchdog_usec) <= 0 || watchdog_usec == 0) return;
  std::lock_guard lock(mutex_);
  if (stopping_) return;
  // Half the interval, as sd_watchdog_enabled(3) advises: one late ping is no restart.
  watchdog_ = std::thread(&SystemdNotifier::PingUntilStopping, this,
                          std::chrono::microseconds(watchdog_usec / 2));
}

void SystemdNotifier::Stopping() {
  std::thread watchdog;
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
    watchdog = std::move(watchdog_);
  }
  stopping_changed_.notify_all();
  if (watchdog.joinable()) watchdog.join();
  if (Supervised()) sd_notify(0, "STOPPING=1");
}

void SystemdNotifier::PingUntilStopping(std::chrono::microseconds period) {
  std::unique_lock lock(mutex_);
  while (!stopping_changed_.wait_for(lock, period, [this] { return stopping_; })) {
    sd_notify(0, "WATCHDOG=1");
  }
}

}  // namespace iris::service
