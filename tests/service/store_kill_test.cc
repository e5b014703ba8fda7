// The store under kill -9: a writer process (store_commit_loop) commits
// calibrations in a loop and is SIGKILLed at a random moment, then started
// again, 100 times (see the README for the figures). After each kill every commit it acknowledged
// must load, byte for byte what was committed, the versions of each key must run 1..n without a
// gap, and no temporary file may outlive the next start.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "commit_loop_records.h"
#include "test_support.h"

namespace iris::store {
namespace {

namespace fs = std::filesystem;

bool IsTemporary(const fs::path& path) { return path.filename().string().starts_with(".v"); }

int TemporaryFiles(const std::string& root) {
  int count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(root))
    count += IsTemporary(entry.path());
  return count;
}

TEST(CalibrationStore, EveryAcknowledgedCommitSurvivesAHundredKills) {
  constexpr int kKills = 100;
  const std::vector<CalibrationKey>& keys = commit_loop::Keys();
  test_support::TempDir dir("store_kill");
  const std::string store = dir.path() + "/store";
  // Seeded: the same delays every run (where they land in a commit depends
  // on the machine's speed).
  std::mt19937 random(20261221);
  std::uniform_int_distribution<int> delay_us(0, 60000);
  std::map<size_t, int> acknowledged;  // key -> highest version acknowledged
  int acks = 0, unacknowledged = 0, rounds_with_temporary = 0;
  for (int kill = 0; kill < kKills; ++kill) {
    SCOPED_TRACE("kill " + std::to_string(kill));
    auto writer = test_support::ChildProcess::Start({STORE_COMMIT_LOOP_PATH, store});
    ASSERT_NE(writer, nullptr);
    const std::string opened = writer->ReadLine(std::chrono::seconds(20));
    ASSERT_TRUE(opened.starts_with("open ")) << "the writer said '" << opened << "'";
    // Even kills count from the start (they also hit the first commit of a
    // process, which fsyncs the folders), odd ones from the first commit
    // acknowledged, so that half the rounds commit whatever the machine's
    // speed.
    std::string first_ack;
    if (kill % 2 == 1) {
      first_ack = writer->ReadLine(std::chrono::seconds(20));
      ASSERT_TRUE(first_ack.starts_with("ack ")) << "the writer said '" << first_ack << "'";
    }
    std::this_thread::sleep_for(std::chrono::microseconds(delay_us(random)));
    ASSERT_EQ(writer->Stop(SIGKILL), 128 + SIGKILL) << "the writer stopped by itself";
    // Its pipe still holds what it said before it died; each line is one
    // write(2), so it is whole or absent.
    std::vector<std::string> lines;
    if (!first_ack.empty()) lines.push_back(first_ack);
    for (std::string line; !(line = writer->ReadLine(std::chrono::seconds(5))).empty();) {
      lines.push_back(line);
    }
    for (const std::string& line : lines) {
      std::istringstream in(line);
      std::string word;
      size_t key = 0;
      int version = 0;
      ASSERT_TRUE(in >> word >> key >> version && word == "ack" && key < keys.size()) << line;
      ASSERT_GT(version, acknowledged[key]) << "acknowledged twice: " << line;
      acknowledged[key] = version;
      ++acks;
    }
    rounds_with_temporary += TemporaryFiles(store) > 0;

    // The next start.
    std::vector<std::string> problems;
    auto reopened = CalibrationStore::Open(store, &problems);
    ASSERT_TRUE(reopened.ok()) << reopened.status();
    EXPECT_TRUE(problems.empty()) << problems.front();
    EXPECT_EQ(TemporaryFiles(store), 0) << "a temporary file survived the start";
    for (size_t key = 0; key < keys.size(); ++key) {
      const std::vector<StoredCalibration> history = (*reopened)->History(keys[key]);
      // Every acknowledged version, and at most the one being written when
      // the kill came.
      ASSERT_GE(int(history.size()), acknowledged[key]) << "lost a commit of key " << key;
      ASSERT_LE(int(history.size()), acknowledged[key] + 1);
      for (size_t i = 0; i < history.size(); ++i) {
        ASSERT_EQ(history[i].version, int(i) + 1) << "a gap in the history of key " << key;
        ASSERT_EQ(history[i].json_text, commit_loop::ExpectedJson(key, history[i].version))
            << history[i].file;
      }
      if (int(history.size()) > acknowledged[key]) {
        // Committed, killed before it said so: it is there, and the next
        // writer continues after it.
        ++unacknowledged;
        acknowledged[key] = int(history.size());
      }
    }
  }
  int stored = 0;
  for (const auto& [key, version] : acknowledged) stored += version;
  std::cout << "kill test: " << kKills << " kills, " << acks << " commits acknowledged, 0 lost, "
            << unacknowledged << " committed but killed before acknowledging (kept), " << stored
            << " versions stored; " << rounds_with_temporary
            << " kills left a temporary file, removed at the next start\n";
  RecordProperty("kills", kKills);
  RecordProperty("commits_acknowledged", acks);
  EXPECT_GE(acks, kKills / 2);
  EXPECT_GT(rounds_with_temporary, 0) << "no kill landed inside a write";
}

}  // namespace
}  // namespace iris::store
