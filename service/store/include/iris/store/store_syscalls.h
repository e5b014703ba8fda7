// The system calls the calibration store writes with, behind one interface,
// so that a test can make any step of a commit fail (a full disk, an I/O
// error) and check that nothing half-written is left.
//
// Every call has the contract of its POSIX namesake: the same arguments,
// the same return value, and on failure -1 with the error in `errno`.
// Reading the store (CalibrationStore::Open) does not go through it.
//
// Implementations are thread-safe.
#pragma once

#include <sys/types.h>

#include <cstddef>
#include <memory>

namespace iris::store {

class StoreSyscalls {
 public:
  virtual ~StoreSyscalls() = default;

  virtual int MakeFolder(const char* path, mode_t mode) = 0;  // mkdir(2)
  // mkostemp(3) with O_CLOEXEC: creates and opens the file whose name is
  // `path_template` with its trailing "XXXXXX" replaced (in place).
  virtual int CreateTemp(char* path_template) = 0;
  virtual ssize_t Write(int fd, const void* data, size_t size) = 0;
  virtual int Chmod(int fd, mode_t mode) = 0;  // fchmod(2)
  virtual int Fsync(int fd) = 0;
  virtual int Close(int fd) = 0;
  // open(2) of a folder, read-only, to fsync it.
  virtual int OpenFolder(const char* path) = 0;
  // renameat2(2) with RENAME_NOREPLACE: EEXIST when `to` exists; EINVAL (or
  // ENOSYS) where the file system cannot do it.
  virtual int RenameNoReplace(const char* from, const char* to) = 0;
  virtual int Link(const char* from, const char* to) = 0;  // link(2)
  virtual int Unlink(const char* path) = 0;
};

// The kernel's calls. One shared instance.
std::shared_ptr<StoreSyscalls> KernelStoreSyscalls();

}  // namespace iris::store
