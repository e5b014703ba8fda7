// What tests of the binaries share: a temporary folder, running a command
// line as a user would, and irisd started on a free loopback port.
//
// Example:
//   iris::test_support::TempDir store("irisd_store");
//   auto irisd = iris::test_support::IrisdProcess::Start(
//       IRISD_PATH, {"--camera", "sim:checkerboard", "--store", store.path()});
//   ASSERT_NE(irisd, nullptr);
//   auto result = iris::test_support::RunCommand(
//       fmt::format("{} cameras --server {}", IRIS_CLI_PATH, irisd->address()));
//   EXPECT_EQ(result.exit_code, 0) << result.output;
#pragma once

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace iris::test_support {

// The target.yaml of the simulated camera's checkerboard (sim:checkerboard's
// default: 9x6 inner corners, 30 mm squares).
inline constexpr char kSimCheckerboardYaml[] =
    "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.03\n"
    "colSpacingMeters: 0.03\n";

// Polls `condition` every `poll` until it holds or `timeout` passes; true
// when it held. For waiting on another thread's progress, not for timing it.
template <typename Condition>
bool Eventually(Condition condition, std::chrono::milliseconds timeout = std::chrono::seconds(10),
                std::chrono::milliseconds poll = std::chrono::milliseconds(1)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!condition()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(poll);
  }
  return true;
}

// A fresh folder under the system's temporary directory, removed with
// everything in it on destruction.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "iris_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  // The path of `name` inside the folder; with `text`, the file is written.
  std::string File(const std::string& name) const;
  std::string File(const std::string& name, const std::string& text) const;

 private:
  std::string path_;
};

struct CommandResult {
  int exit_code = -1;  // -1: did not run or did not exit normally
  std::string output;  // stdout and stderr, interleaved
};

// Runs `command_line` through /bin/sh, stderr joined to stdout.
CommandResult RunCommand(const std::string& command_line);

// A child process whose stdout the test reads line by line. Destruction
// sends SIGTERM and waits for it.
class ChildProcess {
 public:
  // nullptr if the process could not be started.
  static std::unique_ptr<ChildProcess> Start(const std::vector<std::string>& argv);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // The next line of its stdout without the newline; "" at end of file or
  // after `timeout`.
  std::string ReadLine(std::chrono::milliseconds timeout);
  // Sends `signal` and waits: the exit code, or 128 + the signal that ended it.
  int Stop(int signal);
  pid_t pid() const { return pid_; }

 private:
  ChildProcess(pid_t pid, int stdout_fd) : pid_(pid), stdout_(stdout_fd) {}

  pid_t pid_;
  int stdout_;
  bool stopped_ = false;
};

// irisd started with --listen 127.0.0.1:0 and `args`; the port it chose is
// on its first line, "irisd listening on ... (port N)".
class IrisdProcess {
 public:
  // nullptr, with a test failure saying what irisd printed, if it did not
  // start listening within 20 s.
  static std::unique_ptr<IrisdProcess> Start(const std::string& irisd_path,
                                             std::vector<std::string> args);

  int port() const { return port_; }
  std::string address() const;  // "127.0.0.1:PORT"
  const std::string& first_line() const { return first_line_; }
  ChildProcess& process() { return *process_; }

 private:
  explicit IrisdProcess(std::unique_ptr<ChildProcess> process) : process_(std::move(process)) {}

  std::unique_ptr<ChildProcess> process_;
  int port_ = 0;
  std::string first_line_;
};

}  // namespace iris::test_support
