// irisd under a Type=notify unit with WatchdogSec= (deploy/systemd/irisd.service):
// the test stands in for systemd, binding the unix datagram socket that
// NOTIFY_SOCKET names, and reads what irisd says on it.
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "test_support.h"

namespace iris::service {
namespace {

using std::chrono::milliseconds;
using test_support::IrisdProcess;
using test_support::TempDir;

constexpr const char* kCamera = "sim:checkerboard?width=320&height=240&fps=30&hold=1000000";

// systemd's end of the notification protocol: one datagram per sd_notify.
class NotifySocket {
 public:
  explicit NotifySocket(const std::string& path) : path_(path) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    std::strncpy(address.sun_path, path.c_str(), sizeof(address.sun_path) - 1);
    bound_ = bind(fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0;
  }
  ~NotifySocket() { close(fd_); }

  bool bound() const { return bound_; }
  const std::string& path() const { return path_; }

  // The next message, or nullopt when none came within `timeout`.
  std::optional<std::string> Receive(milliseconds timeout) {
    pollfd fd{fd_, POLLIN, 0};
    if (poll(&fd, 1, int(timeout.count())) != 1) return std::nullopt;
    char buffer[4096];
    const ssize_t size = recv(fd_, buffer, sizeof(buffer), 0);
    if (size < 0) return std::nullopt;
    return std::string(buffer, size_t(size));
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool bound_ = false;
};

// irisd started with the environment systemd gives a unit's main process;
// the test's own environment is left as it was (the child has its copy).
std::unique_ptr<IrisdProcess> StartSupervised(const TempDir& dir, const NotifySocket& socket,
                                              const char* watchdog_usec, const char* watchdog_pid) {
  setenv("NOTIFY_SOCKET", socket.path().c_str(), 1);
  if (watchdog_usec) setenv("WATCHDOG_USEC", watchdog_usec, 1);
  if (watchdog_pid) setenv("WATCHDOG_PID", watchdog_pid, 1);
  auto irisd = IrisdProcess::Start(IRISD_PATH, {"--camera", kCamera, "--store", dir.File("store")});
  unsetenv("NOTIFY_SOCKET");
  unsetenv("WATCHDOG_USEC");
  unsetenv("WATCHDOG_PID");
  return irisd;
}

// What irisd said after it exited, all of it already queued.
std::vector<std::string> Drain(NotifySocket* socket) {
  std::vector<std::string> messages;
  while (auto message = socket->Receive(milliseconds(0))) messages.push_back(*message);
  return messages;
}

TEST(SystemdNotify, SaysReadyThenPingsTheWatchdogThenStopping) {
  TempDir dir("irisd_notify");
  NotifySocket socket(dir.File("notify"));
  ASSERT_TRUE(socket.bound()) << std::strerror(errno);
  auto irisd = StartSupervised(dir, socket, "200000", nullptr);
  ASSERT_NE(irisd, nullptr);

  EXPECT_EQ(socket.Receive(milliseconds(10'000)), "READY=1");
  for (int ping = 0; ping < 3; ++ping) {
    EXPECT_EQ(socket.Receive(milliseconds(10'000)), "WATCHDOG=1") << "ping " << ping;
  }
  EXPECT_EQ(irisd->process().Stop(SIGTERM), 0);
  const std::vector<std::string> after = Drain(&socket);
  ASSERT_FALSE(after.empty());
  EXPECT_EQ(after.back(), "STOPPING=1");
  for (size_t i = 0; i + 1 < after.size(); ++i) EXPECT_EQ(after[i], "WATCHDOG=1");
}

// Without WatchdogSec=, or with the watchdog meant for another process
// (WATCHDOG_PID), irisd pings nothing.
TEST(SystemdNotify, PingsNoWatchdogThatIsNotItsOwn) {
  for (const char* watchdog_pid : {static_cast<const char*>(nullptr), "1"}) {
    TempDir dir("irisd_notify");
    NotifySocket socket(dir.File("notify"));
    ASSERT_TRUE(socket.bound()) << std::strerror(errno);
    auto irisd = StartSupervised(dir, socket, watchdog_pid ? "200000" : nullptr, watchdog_pid);
    ASSERT_NE(irisd, nullptr);
    EXPECT_EQ(socket.Receive(milliseconds(10'000)), "READY=1");
    // A second: five periods of the watchdog it was not given.
    EXPECT_EQ(socket.Receive(milliseconds(1'000)), std::nullopt);
    EXPECT_EQ(irisd->process().Stop(SIGTERM), 0);
    EXPECT_EQ(Drain(&socket), std::vector<std::string>{"STOPPING=1"});
  }
}

}  // namespace
}  // namespace iris::service
