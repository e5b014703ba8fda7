// The calibration store: keys, history, the file layout, and that a failed
// write leaves it as it was (kill -9 is store_kill_test).
#include "iris/store/calibration_store.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>

#include "iris/store/store_syscalls.h"
#include "test_support.h"

namespace iris::store {
namespace {

namespace fs = std::filesystem;

using test_support::TempDir;

calib::CalibrationRecord Record(double fx, int width = 640, int height = 480) {
  calib::CalibrationRecord record;
  const std::vector<double> distortion = {-0.1, 0.02, 0.001, -0.0005, 0.0};
  record.camera = *geometry::Camera::Create(geometry::ModelId::kRadTan5, width, height, fx,
                                            fx * 1.001, width / 2.0, height / 2.0, distortion);
  record.param_std = {0.5, 0.5, 0.3, 0.3, 0.001, 0.002, 0.0001, 0.0001, 0.0};
  record.rms_px = 0.12;
  record.camera_name = "test";
  record.views.push_back({"view 1", 0.1, 54, 0, false, ""});
  record.warnings.push_back({"few_views", "only 1 view"});
  return record;
}

TEST(CalibrationStore, KeepsHistoryPerSerialAndResolution) {
  TempDir dir;
  auto store = CalibrationStore::Open(dir.path());
  ASSERT_TRUE(store.ok()) << store.status();
  const CalibrationKey a{"SN-A", 640, 480};
  const CalibrationKey a_large{"SN-A", 1280, 960};
  const CalibrationKey b{"SN-B", 640, 480};
  EXPECT_FALSE((*store)->Latest(a).has_value());

  auto v1 = (*store)->Add(a, Record(500), "cam0");
  ASSERT_TRUE(v1.ok()) << v1.status();
  auto v2 = (*store)->Add(a, Record(501), "cam0");
  ASSERT_TRUE(v2.ok()) << v2.status();
  ASSERT_TRUE((*store)->Add(a_large, Record(1000, 1280, 960), "cam0").ok());
  ASSERT_TRUE((*store)->Add(b, Record(700), "cam1").ok());

  EXPECT_EQ(v1->version, 1);
  EXPECT_EQ(v2->version, 2);
  EXPECT_EQ(v2->file, "SN-A/640x480/v000002.json");
  ASSERT_TRUE((*store)->Latest(a).has_value());
  EXPECT_DOUBLE_EQ((*store)->Latest(a)->record.camera.params[0], 501);
  EXPECT_EQ((*store)->History(a).size(), 2u);
  EXPECT_EQ((*store)->History(a_large).size(), 1u);
  EXPECT_EQ((*store)->Latest(a_large)->version, 1);
  EXPECT_EQ((*store)->Keys(), (std::vector<CalibrationKey>{a, a_large, b}));  // serial, then size

  // Reopened: the same, with every field that was written.
  auto reopened = CalibrationStore::Open(dir.path());
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  const std::vector<StoredCalibration> history = (*reopened)->History(a);
  ASSERT_EQ(history.size(), 2u);
  EXPECT_EQ(history[0].version, 1);
  EXPECT_EQ(history[1].version, 2);
  EXPECT_DOUBLE_EQ(history[0].record.camera.params[0], 500);
  EXPECT_DOUBLE_EQ(history[1].record.camera.params[1], 501 * 1.001);
  EXPECT_EQ(history[1].camera_id, "cam0");
  EXPECT_EQ(history[1].created_unix_ns, v2->created_unix_ns);
  EXPECT_EQ(history[1].record.param_std, Record(501).param_std);
  ASSERT_EQ(history[1].record.warnings.size(), 1u);
  EXPECT_EQ(history[1].record.warnings[0].code, "few_views");
  // A new version after reopening continues the numbering.
  auto v3 = (*reopened)->Add(a, Record(502), "cam0");
  ASSERT_TRUE(v3.ok()) << v3.status();
  EXPECT_EQ(v3->version, 3);
}

TEST(CalibrationStore, FilesAreTheExportJsonWithStoreFields) {
  TempDir dir;
  auto store = CalibrationStore::Open(dir.path());
  ASSERT_TRUE(store.ok());
  auto stored = (*store)->Add({"SN 1/2", 640, 480}, Record(500), "cam0", 1700000000000000000);
  ASSERT_TRUE(stored.ok()) << stored.status();
  // The serial is escaped for the file system; the file holds the real one.
  const fs::path file = fs::path(dir.path()) / "SN%201%2F2" / "640x480" / "v000001.json";
  ASSERT_TRUE(fs::exists(file)) << stored->file;
  std::ifstream in(file);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\"serial\": \"SN 1/2\""), std::string::npos) << text;
  EXPECT_NE(text.find("\"created\": \"2023-11-14T22:13:20Z\""), std::string::npos) << text;
  EXPECT_NE(text.find("\"model\": \"radtan5\""), std::string::npos) << text;
  // The calib export reads it as its own JSON.
  auto record = calib::ParseJson(text);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_DOUBLE_EQ(record->camera.params[0], 500);
  EXPECT_EQ(stored->json_text, text);
}

TEST(CalibrationStore, RejectsWhatCannotBeStored) {
  TempDir dir;
  auto store = CalibrationStore::Open(dir.path());
  ASSERT_TRUE(store.ok());
  EXPECT_EQ((*store)->Add({"", 640, 480}, Record(500), "").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*store)->Add({"SN", 1280, 960}, Record(500), "").status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status too_long =
      (*store)->Add({std::string(kMaxSerialBytes + 1, 'S'), 640, 480}, Record(500), "").status();
  EXPECT_EQ(too_long.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(too_long.message().find("serials are at most 1024"), std::string::npos) << too_long;
  EXPECT_TRUE((*store)->Keys().empty());
}

TEST(CalibrationStore, KeepsALongSerialApartUnderAShortFolderName) {
  TempDir dir;
  // 300 bytes: escaped, too long for a file name. Two that differ only at
  // the end must not share a folder.
  const std::string serial_a = std::string(299, 'A') + "1";
  const std::string serial_b = std::string(299, 'A') + "2";
  {
    auto store = CalibrationStore::Open(dir.path());
    ASSERT_TRUE(store.ok());
    auto a = (*store)->Add({serial_a, 640, 480}, Record(500), "");
    ASSERT_TRUE(a.ok()) << a.status();
    auto b = (*store)->Add({serial_b, 640, 480}, Record(501), "");
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ(b->version, 1);
  }
  std::set<std::string> folders;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir.path())) {
    if (!entry.is_directory()) continue;
    folders.insert(entry.path().filename().string());
    EXPECT_LE(entry.path().filename().string().size(), 255u);
  }
  EXPECT_EQ(folders.size(), 2u);
  std::vector<std::string> problems;
  auto reopened = CalibrationStore::Open(dir.path(), &problems);
  ASSERT_TRUE(reopened.ok());
  EXPECT_TRUE(problems.empty()) << problems.front();
  const auto history = (*reopened)->History({serial_b, 640, 480});
  ASSERT_EQ(history.size(), 1u);
  EXPECT_DOUBLE_EQ(history.front().record.camera.params[0], 501);
}

TEST(CalibrationStore, SkipsCorruptFilesAndNeverReusesTheirVersion) {
  TempDir dir;
  {
    auto store = CalibrationStore::Open(dir.path());
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->Add({"SN", 640, 480}, Record(500), "").ok());
    ASSERT_TRUE((*store)->Add({"SN", 640, 480}, Record(501), "").ok());
  }
  const fs::path folder = fs::path(dir.path()) / "SN" / "640x480";
  std::ofstream(folder / "v000002.json") << "{\"model\": \"radtan5\", \"width\": 6";  // cut short
  std::ofstream(folder / "v000007.json") << "not json";
  std::ofstream(folder / ".v000008.json.tmp.abc123") << "{";  // an interrupted write
  std::ofstream(folder / "notes.txt") << "ignored";

  std::vector<std::string> problems;
  auto store = CalibrationStore::Open(dir.path(), &problems);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(problems.size(), 2u);
  for (const auto& problem : problems) EXPECT_NE(problem.find("skipped"), std::string::npos);
  EXPECT_FALSE(fs::exists(folder / ".v000008.json.tmp.abc123"));
  EXPECT_TRUE(fs::exists(folder / "notes.txt"));
  const auto history = (*store)->History({"SN", 640, 480});
  ASSERT_EQ(history.size(), 1u);
  EXPECT_EQ(history[0].version, 1);
  auto next = (*store)->Add({"SN", 640, 480}, Record(502), "");
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_EQ(next->version, 8);
}

TEST(CalibrationStore, CreatesAMissingFolder) {
  TempDir dir;
  const std::string nested = dir.path() + "/a/b/store";
  auto store = CalibrationStore::Open(nested);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_TRUE(fs::is_directory(nested));
}

// The kernel's calls with one step made to fail, the `nth` time it is
// called, with `error`. A failing write first writes half of what it was
// given (a partial file). `rename_unsupported` makes every rename EINVAL, as
// on file systems without RENAME_NOREPLACE, so that the store links instead.
enum class Step {
  kMakeFolder,
  kCreateTemp,
  kWrite,
  kChmod,
  kFsyncFile,
  kClose,
  kRename,
  kLink,
  kOpenFolder,
  kFsyncFolder,
};
constexpr Step kSteps[] = {Step::kMakeFolder, Step::kCreateTemp, Step::kWrite,  Step::kChmod,
                           Step::kFsyncFile,  Step::kClose,      Step::kRename, Step::kLink,
                           Step::kOpenFolder, Step::kFsyncFolder};

std::string StepName(Step step) {
  constexpr const char* kNames[] = {"mkdir", "mkostemp", "write", "fchmod",      "fsync file",
                                    "close", "rename",   "link",  "open folder", "fsync folder"};
  return kNames[int(step)];
}

class FaultySyscalls : public StoreSyscalls {
 public:
  void Arm(Step step, int error, int nth) {
    std::lock_guard lock(mutex_);
    step_ = step;
    error_ = error;
    calls_left_ = nth;
    hits_ = 0;
  }
  void Disarm() { Arm(Step::kMakeFolder, 0, 0); }
  int hits() const {
    std::lock_guard lock(mutex_);
    return hits_;
  }
  bool rename_unsupported = false;

  int MakeFolder(const char* path, mode_t mode) override {
    return Fails(Step::kMakeFolder) ? -1 : kernel_->MakeFolder(path, mode);
  }
  int CreateTemp(char* path_template) override {
    return Fails(Step::kCreateTemp) ? -1 : kernel_->CreateTemp(path_template);
  }
  ssize_t Write(int fd, const void* data, size_t size) override {
    {
      std::lock_guard lock(mutex_);
      if (step_ == Step::kWrite && calls_left_ == 1 && !half_written_ && size > 1) {
        half_written_ = true;
        return kernel_->Write(fd, data, size / 2);
      }
    }
    return Fails(Step::kWrite) ? -1 : kernel_->Write(fd, data, size);
  }
  int Chmod(int fd, mode_t mode) override {
    return Fails(Step::kChmod) ? -1 : kernel_->Chmod(fd, mode);
  }
  int Fsync(int fd) override {
    bool folder = false;
    {
      std::lock_guard lock(mutex_);
      folder = folder_fds_.contains(fd);
    }
    return Fails(folder ? Step::kFsyncFolder : Step::kFsyncFile) ? -1 : kernel_->Fsync(fd);
  }
  int Close(int fd) override {
    bool folder = false;
    {
      std::lock_guard lock(mutex_);
      folder = folder_fds_.erase(fd) > 0;
    }
    if (!folder && Fails(Step::kClose)) {
      kernel_->Close(fd);  // close(2) frees the descriptor even when it fails
      return -1;
    }
    return kernel_->Close(fd);
  }
  int OpenFolder(const char* path) override {
    if (Fails(Step::kOpenFolder)) return -1;
    const int fd = kernel_->OpenFolder(path);
    std::lock_guard lock(mutex_);
    if (fd >= 0) folder_fds_.insert(fd);
    return fd;
  }
  int RenameNoReplace(const char* from, const char* to) override {
    if (Fails(Step::kRename)) return -1;
    if (rename_unsupported) {
      errno = EINVAL;
      return -1;
    }
    return kernel_->RenameNoReplace(from, to);
  }
  int Link(const char* from, const char* to) override {
    return Fails(Step::kLink) ? -1 : kernel_->Link(from, to);
  }
  int Unlink(const char* path) override { return kernel_->Unlink(path); }

 private:
  bool Fails(Step step) {
    std::lock_guard lock(mutex_);
    if (calls_left_ == 0 || step != step_ || --calls_left_ > 0) return false;
    ++hits_;
    half_written_ = false;
    errno = error_;
    return true;
  }

  const std::shared_ptr<StoreSyscalls> kernel_ = KernelStoreSyscalls();
  mutable std::mutex mutex_;
  Step step_ = Step::kMakeFolder;
  int error_ = 0;
  int calls_left_ = 0;  // 0: disarmed
  int hits_ = 0;
  bool half_written_ = false;
  std::set<int> folder_fds_;
};

// Every file under `root` (temporary ones included), relative path ->
// contents.
std::map<std::string, std::string> FilesUnder(const std::string& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    files[fs::relative(entry.path(), root).string()] =
        std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  return files;
}

// Each step of a commit fails in turn, every time it is called in that
// commit, with a full disk and with an I/O error: to a key with versions
// (in the process that made its folders, and after a restart) and to a new
// serial (whose folders the commit makes). Each failure is an error naming
// the reason, with the store's code for it; the store and the disk keep
// exactly what they had; and the same commit succeeds once the fault is gone.
TEST(CalibrationStore, AFailedWriteLeavesTheStoreAsItWasAndTheNextCommitSucceeds) {
  const CalibrationKey existing{"SN-FAULT", 640, 480};
  const CalibrationKey fresh{"SN-NEW", 640, 480};
  int cases = 0;
  for (const Step step : kSteps) {
    for (const int error : {ENOSPC, EIO}) {
      for (const std::string target : {"existing", "existing, restarted", "new serial"}) {
        // The nth call of the step in this commit; past the last one the
        // commit succeeds without meeting the fault.
        for (int nth = 1;; ++nth) {
          SCOPED_TRACE(fmt::format("{} fails with {} on call {}, commit to the {} key",
                                   StepName(step), std::strerror(error), nth, target));
          TempDir dir;
          auto syscalls = std::make_shared<FaultySyscalls>();
          syscalls->rename_unsupported = step == Step::kLink;
          auto store = CalibrationStore::Open(dir.path(), nullptr, syscalls);
          ASSERT_TRUE(store.ok()) << store.status();
          ASSERT_TRUE((*store)->Add(existing, Record(500), "cam0").ok());
          if (target == "existing, restarted") {
            store = CalibrationStore::Open(dir.path(), nullptr, syscalls);
            ASSERT_TRUE(store.ok()) << store.status();
          }
          const CalibrationKey key = target == "new serial" ? fresh : existing;
          const int next_version = target == "new serial" ? 1 : 2;
          const auto files_before = FilesUnder(dir.path());
          const std::string first_text = (*store)->Latest(existing)->json_text;

          syscalls->Arm(step, error, nth);
          const absl::StatusOr<StoredCalibration> failed = (*store)->Add(key, Record(501), "cam0");
          if (syscalls->hits() == 0) {
            // No nth call: the commit went through, by link where rename is
            // unsupported.
            ASSERT_TRUE(failed.ok()) << failed.status();
            EXPECT_EQ(failed->version, next_version);
            EXPECT_GT(nth, 1) << "the step is never called";
            break;
          }
          ++cases;
          ASSERT_FALSE(failed.ok());
          EXPECT_EQ(failed.status().code(), error == ENOSPC ? absl::StatusCode::kResourceExhausted
                                                            : absl::StatusCode::kInternal)
              << failed.status();
          EXPECT_NE(failed.status().message().find(std::strerror(error)), std::string::npos)
              << failed.status();
          EXPECT_NE(failed.status().message().find(dir.path()), std::string::npos)
              << failed.status();
          // Nothing half-written: the same files, no temporary one, the same
          // history in memory and after a restart.
          EXPECT_EQ(FilesUnder(dir.path()), files_before);
          EXPECT_EQ((*store)->History(key).size(), size_t(next_version - 1));
          std::vector<std::string> problems;
          auto reopened = CalibrationStore::Open(dir.path(), &problems);
          ASSERT_TRUE(reopened.ok()) << reopened.status();
          EXPECT_TRUE(problems.empty()) << problems.front();
          EXPECT_EQ((*reopened)->Keys(), std::vector<CalibrationKey>{existing});
          ASSERT_EQ((*reopened)->History(existing).size(), 1u);
          EXPECT_EQ((*reopened)->History(existing)[0].json_text, first_text);

          syscalls->Disarm();
          const absl::StatusOr<StoredCalibration> retried = (*store)->Add(key, Record(501), "cam0");
          ASSERT_TRUE(retried.ok()) << retried.status();
          EXPECT_EQ(retried->version, next_version);
          auto after = CalibrationStore::Open(dir.path());
          ASSERT_TRUE(after.ok());
          ASSERT_TRUE((*after)->Latest(key).has_value());
          EXPECT_EQ((*after)->Latest(key)->json_text, retried->json_text);
        }
      }
    }
  }
  std::cout << "fault test: " << cases << " failed commits, each left the store as it was\n";
}

}  // namespace
}  // namespace iris::store
