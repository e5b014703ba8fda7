#include "device.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <system_error>
#include <utility>

namespace iris::drivers::v4l2::internal {
namespace {

std::string_view ErrnoName(int err) {
  switch (err) {
    case EACCES:
      return "EACCES";
    case EPERM:
      return "EPERM";
    case EBUSY:
      return "EBUSY";
    case ENODEV:
      return "ENODEV";
    case ENXIO:
      return "ENXIO";
    case ENOENT:
      return "ENOENT";
    case EINVAL:
      return "EINVAL";
    case ENOTTY:
      return "ENOTTY";
    case ENOSPC:
      return "ENOSPC";
    case ENOMEM:
      return "ENOMEM";
    case EIO:
      return "EIO";
    case EAGAIN:
      return "EAGAIN";
    case EPIPE:
      return "EPIPE";
    case ERANGE:
      return "ERANGE";
    case EBADF:
      return "EBADF";
    default:
      return "";
  }
}

// Fixed-size, possibly unterminated, driver strings.
template <size_t N>
std::string DriverString(const __u8 (&text)[N]) {
  const char* begin = reinterpret_cast<const char*>(text);
  return std::string(begin, strnlen(begin, N));
}

}  // namespace

std::string ErrnoText(int err) {
  const std::string text = std::generic_category().message(err);
  const std::string_view name = ErrnoName(err);
  return name.empty() ? fmt::format("{} (errno {})", text, err)
                      : fmt::format("{} ({})", text, name);
}

absl::Status ErrnoStatus(int err, std::string_view what) {
  const std::string base = fmt::format("{}: {}", what, ErrnoText(err));
  switch (err) {
    case ENOENT:
      return absl::NotFoundError(base);
    case EACCES:
    case EPERM:
      return absl::PermissionDeniedError(fmt::format(
          "{}. Video devices belong to group 'video': install the udev rule "
          "deploy/udev/99-iris-cameras.rules (sudo cp deploy/udev/99-iris-cameras.rules "
          "/etc/udev/rules.d/ && sudo udevadm control --reload && sudo udevadm trigger) and add "
          "yourself to the group (sudo usermod -aG video $USER, then log in again)",
          base));
    case EBUSY:
      return absl::FailedPreconditionError(
          fmt::format("{}: the device is busy, another program (or another open Iris camera) is "
                      "streaming from it; close that first ('fuser -v /dev/videoN' tells which)",
                      base));
    case ENODEV:
    case ENXIO:
      return absl::UnavailableError(
          fmt::format("{}: the device is gone (unplugged or its driver unbound)", base));
    case ENOSPC:
      return absl::ResourceExhaustedError(fmt::format(
          "{}: not enough USB bandwidth for this stream; choose a smaller size, a lower frame "
          "rate or MJPEG, or move the camera to another USB controller",
          base));
    case ENOTTY:
      return absl::InvalidArgumentError(
          fmt::format("{}: the driver does not implement this V4L2 request", base));
    case EINVAL:
    case ERANGE:
      return absl::InvalidArgumentError(base);
    case ENOMEM:
      return absl::ResourceExhaustedError(base);
    default:
      return absl::InternalError(base);
  }
}

absl::StatusOr<std::shared_ptr<DeviceFd>> DeviceFd::Open(std::shared_ptr<V4l2Syscalls> syscalls,
                                                         const std::string& path) {
  int fd;
  do {
    fd = syscalls->Open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  } while (fd < 0 && errno == EINTR);
  if (fd < 0) {
    const int err = errno;
    return ErrnoStatus(err, fmt::format("opening V4L2 device {}", path));
  }
  return std::shared_ptr<DeviceFd>(new DeviceFd(std::move(syscalls), path, fd));
}

DeviceFd::~DeviceFd() { syscalls_->Close(fd_); }

int DeviceFd::Ioctl(unsigned long request, void* arg) const {
  while (true) {
    if (syscalls_->Ioctl(fd_, request, arg) == 0) return 0;
    if (errno != EINTR) return errno;
  }
}

absl::Status DeviceFd::IoctlError(int err, std::string_view request) const {
  return ErrnoStatus(err, fmt::format("{} on {}", request, path_));
}

absl::StatusOr<MappedBuffer> MappedBuffer::Map(std::shared_ptr<const DeviceFd> device,
                                               size_t length, uint32_t offset) {
  void* data =
      device->syscalls().Mmap(nullptr, length, PROT_READ, MAP_SHARED, device->fd(), off_t(offset));
  if (data == MAP_FAILED) {
    const int err = errno;
    return ErrnoStatus(err, fmt::format("mapping a {} byte buffer of {}", length, device->path()));
  }
  return MappedBuffer(std::move(device), static_cast<const uint8_t*>(data), length);
}

MappedBuffer::MappedBuffer(MappedBuffer&& other) noexcept
    : device_(std::move(other.device_)),
      data_(std::exchange(other.data_, nullptr)),
      length_(std::exchange(other.length_, 0)) {}

MappedBuffer::~MappedBuffer() {
  if (data_ != nullptr) device_->syscalls().Munmap(const_cast<uint8_t*>(data_), length_);
}

absl::StatusOr<Capabilities> QueryCapabilities(const DeviceFd& device) {
  v4l2_capability cap{};
  if (int err = device.Ioctl(VIDIOC_QUERYCAP, &cap); err != 0) {
    if (err == ENOTTY || err == EINVAL) {
      return absl::InvalidArgumentError(fmt::format("{} is not a V4L2 device (VIDIOC_QUERYCAP: {})",
                                                    device.path(), ErrnoText(err)));
    }
    return device.IoctlError(err, "VIDIOC_QUERYCAP");
  }
  Capabilities caps;
  caps.driver = DriverString(cap.driver);
  caps.card = DriverString(cap.card);
  caps.bus_info = DriverString(cap.bus_info);
  caps.node_caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  return caps;
}

bool IsStreamingCapture(const Capabilities& caps) {
  return (caps.node_caps & V4L2_CAP_VIDEO_CAPTURE) && (caps.node_caps & V4L2_CAP_STREAMING);
}

std::string DescribeNodeKind(uint32_t node_caps) {
  if (node_caps & V4L2_CAP_META_CAPTURE) return "a metadata capture node";
  if ((node_caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE) && !(node_caps & V4L2_CAP_VIDEO_CAPTURE)) {
    return "a multi-planar capture device, which Iris does not support yet";
  }
  if (node_caps & V4L2_CAP_VIDEO_CAPTURE) return "a capture device without streaming I/O";
  if (node_caps & (V4L2_CAP_VIDEO_OUTPUT | V4L2_CAP_VIDEO_OUTPUT_MPLANE)) {
    return "a video output device";
  }
  if (node_caps & (V4L2_CAP_VIDEO_M2M | V4L2_CAP_VIDEO_M2M_MPLANE)) {
    return "a memory-to-memory (codec) device";
  }
  return fmt::format("not a video capture device (capabilities 0x{:08x})", node_caps);
}

}  // namespace iris::drivers::v4l2::internal
