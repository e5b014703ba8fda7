// Private to the V4L2 backend: an open device node and its mapped buffers,
// both RAII over the V4l2Syscalls seam, and errno turned into statuses.
#pragma once

#include <linux/videodev2.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "iris/drivers/v4l2/v4l2_syscalls.h"

namespace iris::drivers::v4l2::internal {

// "Permission denied (EACCES)".
std::string ErrnoText(int err);

// A status for `err` from `what` ("opening /dev/video0", "VIDIOC_S_FMT on
// /dev/video0"), with the code of backend's contract (v4l2_backend.h) and
// what a person can do about it.
absl::Status ErrnoStatus(int err, std::string_view what);

// One open device node; closes it when destroyed. Shared by a camera and
// its buffers (so by frames): the node stays open while any of them lives,
// as the kernel would keep it for a mapping anyway.
class DeviceFd {
 public:
  // O_RDWR | O_NONBLOCK | O_CLOEXEC. Errors per ErrnoStatus.
  static absl::StatusOr<std::shared_ptr<DeviceFd>> Open(std::shared_ptr<V4l2Syscalls> syscalls,
                                                        const std::string& path);
  ~DeviceFd();
  DeviceFd(const DeviceFd&) = delete;
  DeviceFd& operator=(const DeviceFd&) = delete;

  // 0, or the errno; retried on EINTR.
  int Ioctl(unsigned long request, void* arg) const;
  // ErrnoStatus for a failed Ioctl, naming the request and the node.
  absl::Status IoctlError(int err, std::string_view request) const;

  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  V4l2Syscalls& syscalls() const { return *syscalls_; }

 private:
  DeviceFd(std::shared_ptr<V4l2Syscalls> syscalls, std::string path, int fd)
      : syscalls_(std::move(syscalls)), path_(std::move(path)), fd_(fd) {}

  const std::shared_ptr<V4l2Syscalls> syscalls_;
  const std::string path_;
  const int fd_;
};

// One driver buffer mapped read-only; unmapped when destroyed. Holds the
// device so that the node outlives the mapping.
class MappedBuffer {
 public:
  // mmap(PROT_READ, MAP_SHARED) of `length` bytes at the driver's `offset`.
  static absl::StatusOr<MappedBuffer> Map(std::shared_ptr<const DeviceFd> device, size_t length,
                                          uint32_t offset);
  MappedBuffer(MappedBuffer&& other) noexcept;
  MappedBuffer& operator=(MappedBuffer&&) = delete;
  MappedBuffer(const MappedBuffer&) = delete;
  ~MappedBuffer();

  const uint8_t* data() const { return data_; }
  size_t length() const { return length_; }

 private:
  MappedBuffer(std::shared_ptr<const DeviceFd> device, const uint8_t* data, size_t length)
      : device_(std::move(device)), data_(data), length_(length) {}

  std::shared_ptr<const DeviceFd> device_;
  const uint8_t* data_;
  size_t length_;
};

// VIDIOC_QUERYCAP. The capabilities of this node (device_caps when the
// driver sets V4L2_CAP_DEVICE_CAPS: `capabilities` is the whole device's,
// metadata node included).
struct Capabilities {
  std::string driver;
  std::string card;
  std::string bus_info;
  uint32_t node_caps = 0;
};
absl::StatusOr<Capabilities> QueryCapabilities(const DeviceFd& device);

// True for a node Iris can stream from: video capture with streaming I/O.
bool IsStreamingCapture(const Capabilities& caps);
// Why a node is not one, for messages: "a metadata capture node".
std::string DescribeNodeKind(uint32_t node_caps);

}  // namespace iris::drivers::v4l2::internal
