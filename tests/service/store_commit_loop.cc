// The writer of store_kill_test: opens the store in argv[1] and commits
// calibrations to it round-robin over commit_loop::Keys() until it is
// killed. After each commit returns it writes "ack <key> <version>" to
// stdout with one write(2), so a line the test reads is a commit the store
// acknowledged. "open <versions loaded>" comes first.
#include <unistd.h>

#include <cstdio>
#include <string>

#include "commit_loop_records.h"

namespace {

void Say(const std::string& line) {
  const std::string text = line + "\n";
  if (write(STDOUT_FILENO, text.data(), text.size()) != ssize_t(text.size())) _exit(5);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace iris::store;
  if (argc != 2) {
    std::fprintf(stderr, "usage: store_commit_loop STORE\n");
    return 2;
  }
  auto store = CalibrationStore::Open(argv[1]);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", std::string(store.status().message()).c_str());
    return 3;
  }
  const std::vector<CalibrationKey>& keys = commit_loop::Keys();
  size_t total = 0;
  for (const CalibrationKey& key : keys) total += (*store)->History(key).size();
  Say("open " + std::to_string(total));
  for (size_t i = total;; ++i) {
    const size_t key = i % keys.size();
    const auto latest = (*store)->Latest(keys[key]);
    const int version = latest ? latest->version + 1 : 1;
    auto stored = (*store)->Add(keys[key], commit_loop::Record(key, version),
                                commit_loop::kCameraId, commit_loop::CreatedUnixNs(key, version));
    if (!stored.ok() || stored->version != version) {
      std::fprintf(
          stderr, "commit %zu v%d: %s\n", key, version,
          stored.ok() ? "another version" : std::string(stored.status().message()).c_str());
      return 4;
    }
    Say("ack " + std::to_string(key) + " " + std::to_string(version));
  }
}
