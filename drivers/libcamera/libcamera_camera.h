// One libcamera camera as a FrameSource. Private to drivers/libcamera/; the
// contract is in include/iris/drivers/libcamera/libcamera_backend.h.
#pragma once

#include <libcamera/camera.h>
#include <libcamera/stream.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "camera_manager.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers::libcam {

struct SourceOptions {
  libcamera::StreamRole role = libcamera::StreamRole::VideoRecording;
  int buffers = 0;  // 0: libcamera's count for the role
  bool exact = false;
};

// Model, serial (the camera id: libcamera has no serial) and the formats of
// the role's configuration, without acquiring the camera.
CameraInfo DescribeCamera(libcamera::Camera& camera, libcamera::StreamRole role);

// Acquires `camera` (Unavailable when it is in use) and wraps it; `uri`
// becomes Info().uri.
absl::StatusOr<std::unique_ptr<FrameSource>> MakeLibcameraSource(
    std::shared_ptr<ManagerHandle> manager, std::shared_ptr<libcamera::Camera> camera,
    std::string uri, SourceOptions options);

}  // namespace iris::drivers::libcam
