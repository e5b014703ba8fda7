// The persistent store of camera calibrations: for each camera serial and
// image size, every committed calibration in order (version 1, 2, ...),
// the newest being the camera's current one.
//
// Layout on disk, one human-readable JSON file per version:
//   <folder>/<serial>/<width>x<height>/v000001.json
// The file is the JSON the calib export writes (calib::ToJson: model, fx fy
// cx cy, distortion, std, rms_px, views, warnings, coverage, validity) plus
// "serial", "version", "created_unix_ns", "created" (ISO 8601 UTC) and
// "camera_id". The serial is escaped for the file system (bytes other than
// A-Z a-z 0-9 . _ - become %XX); the file's "serial" is the real one.
//
// Durability: a version is written to a temporary file in its folder,
// fsynced, then linked to its final name without replacing anything (a
// version is never overwritten), and the folder is fsynced; a folder made
// for a new serial or size is fsynced into its parent. A commit returns
// only once all of that is done. A process
// killed at any moment leaves every committed version whole; what it was
// writing is either complete or a leftover temporary file (".v*.tmp.*"),
// which Open removes. Open skips files it cannot parse (reported in
// `problems`), and never reuses their version numbers.
//
// Thread-safe. One process should own a folder at a time; a second writer
// does not corrupt anything but fails with AlreadyExists on a version clash.
//
// Example:
//   std::vector<std::string> problems;
//   auto store = CalibrationStore::Open("/var/lib/iris", &problems);
//   for (const auto& problem : problems) LOG(WARNING) << problem;
//   auto stored = (*store)->Add({"SN123", 1280, 960}, record, "cam0");
//   std::optional<StoredCalibration> current = (*store)->Latest({"SN123", 1280, 960});
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/export.h"
#include "iris/store/store_syscalls.h"

namespace iris::store {

// Serials longer than this are refused (InvalidArgument). A serial's folder
// is its escaped form, or a hash of it when that would be too long a name.
inline constexpr size_t kMaxSerialBytes = 1024;

struct CalibrationKey {
  std::string serial;
  int width = 0;
  int height = 0;

  auto operator<=>(const CalibrationKey&) const = default;
};

// "SN123 1280x960": for messages.
std::string KeyName(const CalibrationKey& key);

struct StoredCalibration {
  CalibrationKey key;
  int version = 0;  // 1, 2, ... per key
  int64_t created_unix_ns = 0;
  std::string camera_id;  // the irisd camera it was made with ("" if none)
  // The camera, std, RMS, per-view figures and warnings. Its `quality` is
  // not restored (see supported_region and json_text).
  calib::CalibrationRecord record;
  // Convex hull of the corners the solver used, pixels, and its fraction of
  // the image area (empty / 0 when the record had no quality report).
  std::vector<Eigen::Vector2d> supported_region;
  double supported_fraction = 0;
  std::string file;       // where it is, relative to the store folder
  std::string json_text;  // the file's contents
};

class CalibrationStore {
 public:
  // Opens `folder`, creating it if missing, and loads every calibration in
  // it. Leftover temporary files are removed; unreadable or inconsistent
  // files are skipped, each with a line in `problems` (may be null) naming
  // the file and what is wrong. Errors: the folder cannot be created or read.
  // Commits write through `syscalls` (null: the kernel's).
  static absl::StatusOr<std::unique_ptr<CalibrationStore>> Open(
      const std::string& folder, std::vector<std::string>* problems = nullptr,
      std::shared_ptr<StoreSyscalls> syscalls = nullptr);

  // Commits `record` (its camera must have key.width x key.height) as the
  // next version of `key`, durably, and returns it. `created_unix_ns` 0 means
  // now. Errors: InvalidArgument for an empty or too long serial or a size
  // mismatch. When a step of the write fails: ResourceExhausted for a full
  // disk or quota (ENOSPC, EDQUOT), AlreadyExists when another process took
  // the version, Internal for the rest (EIO, ...); the message names the
  // step, the file and the system's reason. Nothing is added then, in memory
  // or on disk, and the next commit takes the same version number (see
  // WARNING).
  //
  // WARNING: when the folder's fsync fails after the rename and removing the
  // new file fails too, the complete file stays and is loaded at the next
  // start; its number is not reused.
  absl::StatusOr<StoredCalibration> Add(const CalibrationKey& key,
                                        const calib::CalibrationRecord& record,
                                        const std::string& camera_id, int64_t created_unix_ns = 0);

  // The newest version of `key`.
  std::optional<StoredCalibration> Latest(const CalibrationKey& key) const;
  // Every version of `key`, oldest first (empty when none).
  std::vector<StoredCalibration> History(const CalibrationKey& key) const;
  // Keys with at least one version, in order.
  std::vector<CalibrationKey> Keys() const;

  const std::string& folder() const { return folder_; }

 private:
  CalibrationStore(std::string folder, std::shared_ptr<StoreSyscalls> syscalls)
      : folder_(std::move(folder)), syscalls_(std::move(syscalls)) {}

  const std::string folder_;
  const std::shared_ptr<StoreSyscalls> syscalls_;
  mutable std::mutex mutex_;
  // Folders whose entry in their parent this process has fsynced.
  std::set<std::string> synced_folders_;
  std::map<CalibrationKey, std::vector<StoredCalibration>> calibrations_;
  // Highest version number seen per key, parseable or not: never reused.
  std::map<CalibrationKey, int> last_version_;
};

// The JSON text stored for a calibration, and back (for tools and tests).
std::string StoredCalibrationToJson(const CalibrationKey& key, int version, int64_t created_unix_ns,
                                    const std::string& camera_id,
                                    const calib::CalibrationRecord& record);
// InvalidArgument naming what is missing or malformed.
absl::StatusOr<StoredCalibration> ParseStoredCalibration(const std::string& json_text);

}  // namespace iris::store
