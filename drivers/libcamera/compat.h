// Every use of libcamera API that changed between releases, in one place.
// Private to drivers/libcamera/. This build targets libcamera 0.0.3 (Debian
// 12); known changes after it:
//   - 0.1: Camera::generateConfiguration takes Span<const StreamRole> (a
//     std::vector still converts, so GenerateConfiguration passes one).
//   - 0.2: CameraConfiguration::transform gave way to `orientation`
//     (libcamera::Orientation); KeepSensorOrientation has both branches, the
//     newer one not compiled here.
//   - FrameBuffer planes of one buffer may share a dmabuf at different
//     offsets (newer pipelines do it more): MapPlanes maps per fd.
// Control ids used elsewhere (ExposureTime, AnalogueGain, AeEnable,
// FrameDurationLimits, AfMode, LensPosition, SensorTimestamp) exist in 0.0.3
// and after under the same names.
#pragma once

#include <libcamera/camera.h>
#include <libcamera/framebuffer.h>
#include <libcamera/stream.h>
#include <libcamera/version.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"

namespace iris::drivers::libcam::compat {

// The role's default configuration; nullptr when the camera cannot make one.
std::unique_ptr<libcamera::CameraConfiguration> GenerateConfiguration(libcamera::Camera& camera,
                                                                      libcamera::StreamRole role);

// Asks for the image as the sensor sees it: no flips, no rotation.
void KeepSensorOrientation(libcamera::CameraConfiguration& config);

// The buffer's planes mapped into memory (read-only), unmapped when the last
// holder lets go. The mapping outlives the FrameBuffer and its allocator (a
// mapped dmabuf stays alive), which is what lets Frames outlive a stream.
class MappedPlanes {
 public:
  // Internal with errno's text when mmap fails.
  static absl::StatusOr<std::shared_ptr<MappedPlanes>> Map(const libcamera::FrameBuffer& buffer);
  ~MappedPlanes();
  MappedPlanes(const MappedPlanes&) = delete;
  MappedPlanes& operator=(const MappedPlanes&) = delete;

  size_t size() const { return planes_.size(); }
  const uint8_t* plane(size_t i) const { return planes_[i].data; }
  size_t plane_length(size_t i) const { return planes_[i].length; }

 private:
  struct Plane {
    const uint8_t* data;
    size_t length;
  };
  struct Mapping {
    void* address;
    size_t length;
  };
  MappedPlanes() = default;
  std::vector<Plane> planes_;
  std::vector<Mapping> mappings_;
};

}  // namespace iris::drivers::libcam::compat
