// The system calls the V4L2 backend makes, behind one interface.
//
// The backend reaches the kernel only through V4l2Syscalls, so the same
// adapter code runs against the kernel (KernelV4l2Syscalls) and against a
// userspace emulation of a V4L2 device (iris/drivers/v4l2/testing/emulated_v4l2.h),
// as Chromium's capture code does with its V4L2CaptureDevice.
//
// Every call has the contract of its POSIX namesake: the same arguments,
// the same return value, and on failure -1 (MAP_FAILED for Mmap) with the
// error in `errno`. Ioctl takes the V4L2 requests of <linux/videodev2.h>.
// The one call that is not a system call, ListDeviceNodes, stands for the
// directory listing discovery needs.
//
// Implementations are thread-safe: controls are set from any thread and
// buffers are requeued from whichever thread releases the last frame.
#pragma once

#include <poll.h>
#include <sys/types.h>

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace iris::drivers::v4l2 {

class V4l2Syscalls {
 public:
  virtual ~V4l2Syscalls() = default;

  virtual int Open(const char* path, int flags) = 0;
  virtual int Close(int fd) = 0;
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(void* addr, size_t length, int prot, int flags, int fd, off_t offset) = 0;
  virtual int Munmap(void* addr, size_t length) = 0;
  virtual int Poll(pollfd* fds, nfds_t nfds, int timeout_ms) = 0;

  // The V4L2 device nodes to probe, sorted by number ("/dev/video0",
  // "/dev/video1", ...). Empty, not an error, when there are none.
  virtual std::vector<std::string> ListDeviceNodes() = 0;
};

// The kernel: open(2), ioctl(2), mmap(2), ... and /dev/video*.
std::shared_ptr<V4l2Syscalls> KernelV4l2Syscalls();

}  // namespace iris::drivers::v4l2
