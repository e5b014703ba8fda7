#include "compat.h"

#include <fmt/format.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <map>

namespace iris::drivers::libcam::compat {

std::unique_ptr<libcamera::CameraConfiguration> GenerateConfiguration(libcamera::Camera& camera,
                                                                      libcamera::StreamRole role) {
  const std::vector<libcamera::StreamRole> roles = {role};
  return camera.generateConfiguration(roles);
}

void KeepSensorOrientation(libcamera::CameraConfiguration& config) {
#if LIBCAMERA_VERSION_MAJOR == 0 && LIBCAMERA_VERSION_MINOR < 2
  config.transform = libcamera::Transform::Identity;
#else
  config.orientation = libcamera::Orientation::Rotate0;
#endif
}

absl::StatusOr<std::shared_ptr<MappedPlanes>> MappedPlanes::Map(
    const libcamera::FrameBuffer& buffer) {
  std::shared_ptr<MappedPlanes> mapped(new MappedPlanes);
  // One mapping per dmabuf, covering every plane in it.
  std::map<int, size_t> extent_by_fd;
  for (const libcamera::FrameBuffer::Plane& plane : buffer.planes()) {
    const size_t offset =
        plane.offset == libcamera::FrameBuffer::Plane::kInvalidOffset ? 0 : plane.offset;
    size_t& extent = extent_by_fd[plane.fd.get()];
    extent = std::max(extent, offset + plane.length);
  }
  std::map<int, const uint8_t*> base_by_fd;
  for (const auto& [fd, extent] : extent_by_fd) {
    void* address = mmap(nullptr, extent, PROT_READ, MAP_SHARED, fd, 0);
    if (address == MAP_FAILED) {
      return absl::InternalError(
          fmt::format("mapping a frame buffer of {} bytes: {}", extent, std::strerror(errno)));
    }
    mapped->mappings_.push_back({address, extent});
    base_by_fd[fd] = static_cast<const uint8_t*>(address);
  }
  for (const libcamera::FrameBuffer::Plane& plane : buffer.planes()) {
    const size_t offset =
        plane.offset == libcamera::FrameBuffer::Plane::kInvalidOffset ? 0 : plane.offset;
    mapped->planes_.push_back({base_by_fd[plane.fd.get()] + offset, plane.length});
  }
  return mapped;
}

MappedPlanes::~MappedPlanes() {
  for (const Mapping& mapping : mappings_) munmap(mapping.address, mapping.length);
}

}  // namespace iris::drivers::libcam::compat
