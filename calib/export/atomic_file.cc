#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "iris/calib/export.h"

namespace iris::calib {
namespace {

// Closes the descriptor and, unless released, removes the temporary file.
class TempFile {
 public:
  TempFile(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  ~TempFile() {
    if (fd_ >= 0) close(fd_);
    if (!path_.empty()) unlink(path_.c_str());
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  // Closes the file; false (errno set) when close reports an error.
  bool Close() {
    const int fd = fd_;
    fd_ = -1;
    return close(fd) == 0;
  }
  void Release() { path_.clear(); }

 private:
  int fd_;
  std::string path_;
};

absl::Status Failure(const std::string& path, std::string_view what) {
  return absl::InternalError(
      fmt::format("cannot write {}: {}: {}", path, what, std::strerror(errno)));
}

}  // namespace

absl::Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  namespace fs = std::filesystem;
  const fs::path destination(path);
  if (destination.filename().empty()) {
    return absl::InvalidArgumentError(fmt::format("cannot write '{}': not a file name", path));
  }
  const fs::path folder = destination.has_parent_path() ? destination.parent_path() : ".";
  // In the destination's folder, so that the rename stays on one file system.
  std::string temp_path =
      (folder / fmt::format(".{}.tmp.XXXXXX", destination.filename().string())).string();
  const int fd = mkstemp(temp_path.data());
  if (fd < 0) {
    return absl::Status(errno == ENOENT ? absl::StatusCode::kNotFound : absl::StatusCode::kInternal,
                        fmt::format("cannot write {}: cannot create a file in {}: {}", path,
                                    folder.string(), std::strerror(errno)));
  }
  TempFile temp(fd, temp_path);
  for (size_t written = 0; written < contents.size();) {
    const ssize_t n = write(temp.fd(), contents.data() + written, contents.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return Failure(path, "write");
    written += size_t(n);
  }
  // mkstemp makes the file private (0600); a calibration is for everyone to read.
  if (fchmod(temp.fd(), 0644) != 0) return Failure(path, "chmod");
  if (fsync(temp.fd()) != 0) return Failure(path, "fsync");
  if (!temp.Close()) return Failure(path, "close");
  if (rename(temp.path().c_str(), path.c_str()) != 0) return Failure(path, "rename");
  temp.Release();
  // Make the rename itself durable.
  if (const int dir = open(folder.c_str(), O_RDONLY | O_DIRECTORY); dir >= 0) {
    fsync(dir);
    close(dir);
  }
  return absl::OkStatus();
}

}  // namespace iris::calib
