#include "iris/store/calibration_store.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string_view>

namespace iris::store {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int kVersionDigits = 6;

// File names keep only bytes that are safe everywhere; the rest is %XX, so
// distinct serials never share a folder.
std::string EscapeSerial(const std::string& serial) {
  std::string out;
  for (const char c : serial) {
    const auto byte = static_cast<unsigned char>(c);
    if (std::isalnum(byte) || c == '_' || c == '-' || (c == '.' && !out.empty())) {
      out += c;
    } else {
      out += fmt::format("%{:02X}", byte);
    }
  }
  return out;
}

// The folder of a serial: its escaped form, or, when that is longer than a
// file name may be, the escaped form's start, '~' (which escaping never
// writes) and the serial's SHA-256, so that long serials stay apart too.
std::string SerialFolderName(const std::string& serial) {
  constexpr size_t kMaxFolderName = 128, kKeptPrefix = 64;
  std::string escaped = EscapeSerial(serial);
  if (escaped.size() <= kMaxFolderName) return escaped;
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int digest_size = 0;
  EVP_Digest(serial.data(), serial.size(), digest, &digest_size, EVP_sha256(), nullptr);
  escaped.resize(kKeptPrefix);
  escaped += '~';
  for (unsigned int i = 0; i < digest_size; ++i) escaped += fmt::format("{:02x}", digest[i]);
  return escaped;
}

// Stores written before long serials were hashed hold them under the
// escaped name: both are the serial's.
bool InItsSerialsFolder(const std::string& serial, const std::string& folder) {
  return folder == SerialFolderName(serial) || folder == EscapeSerial(serial);
}

std::string VersionFileName(int version) {
  return fmt::format("v{:0{}d}.json", version, kVersionDigits);
}

// The version of "v000012.json", or nullopt for any other name.
std::optional<int> ParseVersionFileName(const std::string& name) {
  if (name.size() < 7 || name[0] != 'v' || !name.ends_with(".json")) return std::nullopt;
  const std::string digits = name.substr(1, name.size() - 6);
  int version = 0;
  const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), version);
  if (error != std::errc() || end != digits.data() + digits.size() || version < 1) {
    return std::nullopt;
  }
  return version;
}

// "1280x960" -> (1280, 960).
std::optional<std::pair<int, int>> ParseSizeFolderName(const std::string& name) {
  int width = 0, height = 0;
  char x = 0, extra = 0;
  if (std::sscanf(name.c_str(), "%d%c%d%c", &width, &x, &height, &extra) != 3 || x != 'x' ||
      width <= 0 || height <= 0) {
    return std::nullopt;
  }
  return std::make_pair(width, height);
}

bool IsTempFile(const std::string& name) {
  return name.starts_with(".v") && name.find(".tmp.") != std::string::npos;
}

std::string IsoTime(int64_t unix_ns) {
  const std::time_t seconds = std::time_t(unix_ns / 1000000000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

int64_t UnixNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// A failed step of a commit, naming the step, the path and the system's
// reason: ResourceExhausted for a full disk or quota (freeing space is what
// fixes it), Internal for the rest (an I/O error, a read-only file system).
absl::Status WriteError(std::string_view step, const fs::path& path, int error) {
  std::string message = fmt::format("cannot {} {}: {}", step, path.string(), std::strerror(error));
  if (error == ENOSPC || error == EDQUOT) return absl::ResourceExhaustedError(std::move(message));
  return absl::InternalError(std::move(message));
}

absl::Status SyncFolder(StoreSyscalls& sys, const fs::path& folder) {
  const int fd = sys.OpenFolder(folder.c_str());
  if (fd < 0) return WriteError("open the folder", folder, errno);
  const bool synced = sys.Fsync(fd) == 0;
  const int fsync_errno = errno;
  sys.Close(fd);
  return synced ? absl::OkStatus() : WriteError("fsync the folder", folder, fsync_errno);
}

// mkdir, then an fsync of the parent so that the new entry survives a power
// cut: always when this call made the folder, and for an existing one unless
// `parent_synced` (a previous process may have made it and died before its
// fsync).
absl::Status MakeDurableFolder(StoreSyscalls& sys, const fs::path& folder, bool parent_synced) {
  if (sys.MakeFolder(folder.c_str(), 0755) == 0) return SyncFolder(sys, folder.parent_path());
  const int mkdir_errno = errno;
  if (mkdir_errno != EEXIST || !fs::is_directory(folder)) {
    return WriteError("create the folder", folder, mkdir_errno);
  }
  return parent_synced ? absl::OkStatus() : SyncFolder(sys, folder.parent_path());
}

// Writes `contents` as `folder`/`name`, which must not exist: a temporary
// file, fsync, an atomic rename that refuses to replace anything, then an
// fsync of the folder. On any failure the temporary file is removed and so
// is the new name, so that the folder holds what it held before; only when
// that last removal fails too is `*left_behind` set (the complete file stays
// under its name).
absl::Status WriteNewFile(StoreSyscalls& sys, const fs::path& folder, const std::string& name,
                          const std::string& contents, bool* left_behind) {
  *left_behind = false;
  const fs::path destination = folder / name;
  std::string temp_path = (folder / fmt::format(".{}.tmp.XXXXXX", name)).string();
  const int fd = sys.CreateTemp(temp_path.data());
  if (fd < 0) return WriteError("create a temporary file in", folder, errno);
  auto discard = [&](std::string_view step, int error, bool close_fd) {
    if (close_fd) sys.Close(fd);
    sys.Unlink(temp_path.c_str());
    return WriteError(step, temp_path, error);
  };
  for (size_t done = 0; done < contents.size();) {
    const ssize_t n = sys.Write(fd, contents.data() + done, contents.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return discard("write", n < 0 ? errno : EIO, true);
    done += size_t(n);
  }
  // mkstemp makes the file private; a calibration is for everyone to read.
  if (sys.Chmod(fd, 0644) != 0) return discard("set the permissions of", errno, true);
  if (sys.Fsync(fd) != 0) return discard("fsync", errno, true);
  // NFS and some FUSE file systems report write errors only at close.
  if (sys.Close(fd) != 0) return discard("close", errno, false);

  bool renamed = sys.RenameNoReplace(temp_path.c_str(), destination.c_str()) == 0;
  int rename_errno = errno;
  if (!renamed && (rename_errno == EINVAL || rename_errno == ENOSYS)) {
    // File systems without RENAME_NOREPLACE: a hard link fails the same way
    // on an existing name; a crash before the unlink leaves only a temporary
    // file beside the version, which Open removes.
    renamed = sys.Link(temp_path.c_str(), destination.c_str()) == 0;
    rename_errno = errno;
    if (renamed) sys.Unlink(temp_path.c_str());
  }
  if (!renamed) {
    sys.Unlink(temp_path.c_str());
    if (rename_errno == EEXIST) {
      return absl::AlreadyExistsError(fmt::format(
          "{} already exists: another process writes to this store", destination.string()));
    }
    return WriteError("rename a temporary file to", destination, rename_errno);
  }
  if (absl::Status synced = SyncFolder(sys, folder); !synced.ok()) {
    // The name may not be on disk: take the version back rather than
    // acknowledge what a power cut could lose.
    if (sys.Unlink(destination.c_str()) != 0) {
      *left_behind = true;
      return absl::Status(synced.code(),
                          fmt::format("{}; {} could not be removed either and may be loaded as a "
                                      "version at the next start",
                                      std::string(synced.message()), destination.string()));
    }
    SyncFolder(sys, folder).IgnoreError();
    return synced;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadWholeFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(fmt::format("cannot read {}", path.string()));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::InternalError(fmt::format("cannot read {}", path.string()));
  return text.str();
}

absl::Status Bad(std::string message) { return absl::InvalidArgumentError(std::move(message)); }

class KernelSyscalls : public StoreSyscalls {
 public:
  int MakeFolder(const char* path, mode_t mode) override { return ::mkdir(path, mode); }
  int CreateTemp(char* path_template) override { return ::mkostemp(path_template, O_CLOEXEC); }
  ssize_t Write(int fd, const void* data, size_t size) override { return ::write(fd, data, size); }
  int Chmod(int fd, mode_t mode) override { return ::fchmod(fd, mode); }
  int Fsync(int fd) override { return ::fsync(fd); }
  int Close(int fd) override { return ::close(fd); }
  int OpenFolder(const char* path) override {
    return ::open(path, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  }
  int RenameNoReplace(const char* from, const char* to) override {
    return ::renameat2(AT_FDCWD, from, AT_FDCWD, to, RENAME_NOREPLACE);
  }
  int Link(const char* from, const char* to) override { return ::link(from, to); }
  int Unlink(const char* path) override { return ::unlink(path); }
};

}  // namespace

std::shared_ptr<StoreSyscalls> KernelStoreSyscalls() {
  static const std::shared_ptr<StoreSyscalls> kernel = std::make_shared<KernelSyscalls>();
  return kernel;
}

std::string KeyName(const CalibrationKey& key) {
  return fmt::format("{} {}x{}", key.serial, key.width, key.height);
}

std::string StoredCalibrationToJson(const CalibrationKey& key, int version, int64_t created_unix_ns,
                                    const std::string& camera_id,
                                    const calib::CalibrationRecord& record) {
  json root = json::parse(calib::ToJson(record));
  root["serial"] = key.serial;
  root["version"] = version;
  root["created_unix_ns"] = created_unix_ns;
  root["created"] = IsoTime(created_unix_ns);
  root["camera_id"] = camera_id;
  return root.dump(2) + "\n";
}

absl::StatusOr<StoredCalibration> ParseStoredCalibration(const std::string& json_text) {
  absl::StatusOr<calib::CalibrationRecord> record = calib::ParseJson(json_text);
  if (!record.ok()) return record.status();
  const json root = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded() || !root.is_object()) return Bad("not a JSON object");
  StoredCalibration stored;
  stored.record = *std::move(record);
  stored.key.width = stored.record.camera.width;
  stored.key.height = stored.record.camera.height;
  const auto serial = root.find("serial");
  if (serial == root.end() || !serial->is_string() || serial->get<std::string>().empty()) {
    return Bad("'serial' must be a non-empty string");
  }
  stored.key.serial = serial->get<std::string>();
  const auto version = root.find("version");
  if (version == root.end() || !version->is_number_integer() || version->get<int>() < 1) {
    return Bad("'version' must be an integer >= 1");
  }
  stored.version = version->get<int>();
  const auto created = root.find("created_unix_ns");
  if (created == root.end() || !created->is_number_integer()) {
    return Bad("'created_unix_ns' must be an integer");
  }
  stored.created_unix_ns = created->get<int64_t>();
  if (const auto id = root.find("camera_id"); id != root.end() && id->is_string()) {
    stored.camera_id = id->get<std::string>();
  }
  if (const auto validity = root.find("validity"); validity != root.end()) {
    if (!validity->is_object()) return Bad("'validity' must be an object");
    if (const auto hull = validity->find("hull"); hull != validity->end()) {
      if (!hull->is_array()) return Bad("'validity.hull' must be an array of [x, y]");
      for (const json& point : *hull) {
        if (!point.is_array() || point.size() != 2 || !point[0].is_number() ||
            !point[1].is_number()) {
          return Bad("'validity.hull' must be an array of [x, y]");
        }
        stored.supported_region.emplace_back(point[0].get<double>(), point[1].get<double>());
      }
    }
    if (const auto area = validity->find("area_fraction");
        area != validity->end() && area->is_number()) {
      stored.supported_fraction = area->get<double>();
    }
  }
  stored.json_text = json_text;
  return stored;
}

absl::StatusOr<std::unique_ptr<CalibrationStore>> CalibrationStore::Open(
    const std::string& folder, std::vector<std::string>* problems,
    std::shared_ptr<StoreSyscalls> syscalls) {
  auto report = [&](std::string problem) {
    if (problems != nullptr) problems->push_back(std::move(problem));
  };
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec || !fs::is_directory(folder)) {
    return absl::InternalError(fmt::format("cannot create the store folder {}: {}", folder,
                                           ec ? ec.message() : "not a folder"));
  }
  auto store = std::unique_ptr<CalibrationStore>(new CalibrationStore(
      folder, syscalls != nullptr ? std::move(syscalls) : KernelStoreSyscalls()));
  const fs::path root(folder);
  for (const fs::directory_entry& serial_dir : fs::directory_iterator(root, ec)) {
    if (!serial_dir.is_directory()) continue;
    for (const fs::directory_entry& size_dir : fs::directory_iterator(serial_dir.path(), ec)) {
      if (!size_dir.is_directory()) continue;
      const std::string relative_size =
          (serial_dir.path().filename() / size_dir.path().filename()).string();
      const auto size = ParseSizeFolderName(size_dir.path().filename().string());
      if (!size) {
        report(fmt::format("{}: not a <width>x<height> folder; skipped", relative_size));
        continue;
      }
      for (const fs::directory_entry& file : fs::directory_iterator(size_dir.path(), ec)) {
        const std::string name = file.path().filename().string();
        const std::string relative = fmt::format("{}/{}", relative_size, name);
        if (IsTempFile(name)) {
          // An interrupted write: never a calibration.
          std::error_code remove_error;
          if (!fs::remove(file.path(), remove_error) && remove_error) {
            report(fmt::format("{}: an interrupted write that cannot be removed: {}", relative,
                               remove_error.message()));
          }
          continue;
        }
        const std::optional<int> version = ParseVersionFileName(name);
        if (!version || !file.is_regular_file()) continue;
        absl::StatusOr<std::string> text = ReadWholeFile(file.path());
        absl::StatusOr<StoredCalibration> stored =
            text.ok() ? ParseStoredCalibration(*text) : text.status();
        if (stored.ok() &&
            (stored->version != *version || stored->key.width != size->first ||
             stored->key.height != size->second ||
             !InItsSerialsFolder(stored->key.serial, serial_dir.path().filename().string()))) {
          stored = Bad(fmt::format("it says {} version {}, which belongs elsewhere",
                                   KeyName(stored->key), stored->version));
        }
        if (!stored.ok()) {
          report(fmt::format("{}: {}; skipped", relative, std::string(stored.status().message())));
          // Its number stays taken, so that a later version cannot clash with it.
          const CalibrationKey key{
              stored.ok() ? stored->key.serial : serial_dir.path().filename().string(), size->first,
              size->second};
          int& last = store->last_version_[key];
          last = std::max(last, *version);
          continue;
        }
        stored->file = relative;
        int& last = store->last_version_[stored->key];
        last = std::max(last, *version);
        store->calibrations_[stored->key].push_back(*std::move(stored));
      }
    }
  }
  if (ec) {
    return absl::InternalError(
        fmt::format("cannot read the store folder {}: {}", folder, ec.message()));
  }
  for (auto& [key, versions] : store->calibrations_) {
    std::sort(versions.begin(), versions.end(),
              [](const auto& a, const auto& b) { return a.version < b.version; });
  }
  return store;
}

absl::StatusOr<StoredCalibration> CalibrationStore::Add(const CalibrationKey& key,
                                                        const calib::CalibrationRecord& record,
                                                        const std::string& camera_id,
                                                        int64_t created_unix_ns) {
  if (key.serial.empty()) {
    return Bad("a calibration needs the camera's serial number to be stored");
  }
  if (key.serial.size() > kMaxSerialBytes) {
    return Bad(fmt::format("the serial number is {} bytes long; serials are at most {}",
                           key.serial.size(), kMaxSerialBytes));
  }
  if (record.camera.width != key.width || record.camera.height != key.height) {
    return Bad(fmt::format("the calibration is for {}x{} images, not {}x{}", record.camera.width,
                           record.camera.height, key.width, key.height));
  }
  if (created_unix_ns == 0) created_unix_ns = UnixNowNs();
  calib::CalibrationRecord copy = record;
  if (copy.calibration_time.empty()) copy.calibration_time = IsoTime(created_unix_ns);

  const std::string folder = SerialFolderName(key.serial);
  const std::string escaped = EscapeSerial(key.serial);
  std::lock_guard lock(mutex_);
  // A skipped (corrupt) file for this serial is counted under its folder's
  // name, hashed or (in an older store) escaped.
  int last = 0;
  for (const auto& [seen, version] : last_version_) {
    if ((seen.serial == key.serial || seen.serial == folder || seen.serial == escaped) &&
        seen.width == key.width && seen.height == key.height) {
      last = std::max(last, version);
    }
  }
  const int version = last + 1;
  const fs::path serial_dir = fs::path(folder_) / folder;
  const fs::path size_dir = serial_dir / fmt::format("{}x{}", key.width, key.height);
  for (const fs::path& made : {serial_dir, size_dir}) {
    const bool parent_synced = synced_folders_.contains(made.string());
    if (auto s = MakeDurableFolder(*syscalls_, made, parent_synced); !s.ok()) return s;
    synced_folders_.insert(made.string());
  }
  const std::string text = StoredCalibrationToJson(key, version, created_unix_ns, camera_id, copy);
  absl::StatusOr<StoredCalibration> stored = ParseStoredCalibration(text);
  if (!stored.ok()) {
    return absl::InternalError(fmt::format("the calibration does not survive a round trip: {}",
                                           std::string(stored.status().message())));
  }
  bool left_behind = false;
  if (auto s = WriteNewFile(*syscalls_, size_dir, VersionFileName(version), text, &left_behind);
      !s.ok()) {
    // A file that may come back at the next start keeps its number taken.
    if (left_behind) last_version_[key] = version;
    return s;
  }
  stored->file = (fs::path(folder) / size_dir.filename() / VersionFileName(version)).string();
  last_version_[key] = version;
  calibrations_[key].push_back(*stored);
  return stored;
}

std::optional<StoredCalibration> CalibrationStore::Latest(const CalibrationKey& key) const {
  std::lock_guard lock(mutex_);
  const auto it = calibrations_.find(key);
  if (it == calibrations_.end() || it->second.empty()) return std::nullopt;
  return it->second.back();
}

std::vector<StoredCalibration> CalibrationStore::History(const CalibrationKey& key) const {
  std::lock_guard lock(mutex_);
  const auto it = calibrations_.find(key);
  if (it == calibrations_.end()) return {};
  return it->second;
}

std::vector<CalibrationKey> CalibrationStore::Keys() const {
  std::lock_guard lock(mutex_);
  std::vector<CalibrationKey> keys;
  for (const auto& [key, versions] : calibrations_) {
    if (!versions.empty()) keys.push_back(key);
  }
  return keys;
}

}  // namespace iris::store
