#include "test_support.h"

#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>

namespace iris::test_support {

namespace fs = std::filesystem;

TempDir::TempDir(const std::string& prefix) {
  std::string pattern = (fs::temp_directory_path() / (prefix + "_XXXXXX")).string();
  if (mkdtemp(pattern.data()) == nullptr) {
    ADD_FAILURE() << "cannot create a temporary folder " << pattern;
  }
  path_ = pattern;
}

TempDir::~TempDir() {
  std::error_code ignored;
  fs::remove_all(path_, ignored);
}

std::string TempDir::File(const std::string& name) const {
  return (fs::path(path_) / name).string();
}

std::string TempDir::File(const std::string& name, const std::string& text) const {
  const std::string path = File(name);
  std::ofstream(path) << text;
  return path;
}

CommandResult RunCommand(const std::string& command_line) {
  CommandResult result;
  FILE* pipe = popen((command_line + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return result;
  std::array<char, 4096> chunk;
  size_t n;
  while ((n = fread(chunk.data(), 1, chunk.size(), pipe)) > 0) {
    result.output.append(chunk.data(), n);
  }
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

std::unique_ptr<ChildProcess> ChildProcess::Start(const std::vector<std::string>& argv) {
  if (argv.empty()) return nullptr;
  int out[2];
  if (pipe(out) != 0) return nullptr;
  // Built before fork: the child may only call async-signal-safe functions.
  std::vector<std::string> args = argv;
  std::vector<char*> c_argv;
  for (auto& arg : args) c_argv.push_back(arg.data());
  c_argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    close(out[0]);
    close(out[1]);
    return nullptr;
  }
  if (pid == 0) {
    dup2(out[1], STDOUT_FILENO);
    close(out[0]);
    close(out[1]);
    execv(c_argv[0], c_argv.data());
    _exit(127);
  }
  close(out[1]);
  return std::unique_ptr<ChildProcess>(new ChildProcess(pid, out[0]));
}

ChildProcess::~ChildProcess() {
  Stop(SIGTERM);
  close(stdout_);
}

std::string ChildProcess::ReadLine(std::chrono::milliseconds timeout) {
  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd fd{stdout_, POLLIN, 0};
    if (poll(&fd, 1, 100) <= 0) continue;
    char c;
    if (read(stdout_, &c, 1) != 1 || c == '\n') break;
    line.push_back(c);
  }
  return line;
}

int ChildProcess::Stop(int signal) {
  if (stopped_) return -1;
  stopped_ = true;
  kill(pid_, signal);
  int status = 0;
  if (waitpid(pid_, &status, 0) != pid_) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::unique_ptr<IrisdProcess> IrisdProcess::Start(const std::string& irisd_path,
                                                  std::vector<std::string> args) {
  args.insert(args.begin(), {irisd_path, "--listen", "127.0.0.1:0"});
  auto process = ChildProcess::Start(args);
  if (process == nullptr) {
    ADD_FAILURE() << "cannot start " << irisd_path;
    return nullptr;
  }
  auto irisd = std::unique_ptr<IrisdProcess>(new IrisdProcess(std::move(process)));
  irisd->first_line_ = irisd->process_->ReadLine(std::chrono::seconds(20));
  std::smatch match;
  if (!std::regex_search(irisd->first_line_, match, std::regex(R"(\(port (\d+)\))"))) {
    ADD_FAILURE() << "irisd said: '" << irisd->first_line_ << "'";
    return nullptr;
  }
  irisd->port_ = std::stoi(match[1]);
  return irisd;
}

std::string IrisdProcess::address() const { return "127.0.0.1:" + std::to_string(port_); }

}  // namespace iris::test_support
