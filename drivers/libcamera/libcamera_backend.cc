#include "iris/drivers/libcamera/libcamera_backend.h"

#include <fmt/format.h>
#include <libcamera/camera.h>
#include <libcamera/camera_manager.h>

#include <string>
#include <vector>

#include "camera_manager.h"
#include "libcamera_camera.h"

namespace iris::drivers::libcam {
namespace {

constexpr std::string_view kScheme = "libcamera";

absl::StatusOr<SourceOptions> ParseSourceOptions(const CameraUri& uri) {
  if (absl::Status status = uri.CheckKeys({"role", "buffers", "exact"}); !status.ok()) {
    return status;
  }
  SourceOptions options;
  const std::string role = uri.Get("role", "video");
  if (role == "video") {
    options.role = libcamera::StreamRole::VideoRecording;
  } else if (role == "viewfinder") {
    options.role = libcamera::StreamRole::Viewfinder;
  } else if (role == "still") {
    options.role = libcamera::StreamRole::StillCapture;
  } else if (role == "raw") {
    options.role = libcamera::StreamRole::Raw;
  } else {
    return absl::InvalidArgumentError(
        fmt::format("camera URI key role = '{}': expected video, viewfinder, still or raw", role));
  }
  absl::StatusOr<int> buffers =
      uri.GetIntInRange("buffers", 0, 0, 32, "0 (libcamera's count) to 32");
  if (!buffers.ok()) return buffers.status();
  absl::StatusOr<int> exact = uri.GetIntInRange("exact", 0, 0, 1, "0 or 1");
  if (!exact.ok()) return exact.status();
  options.buffers = *buffers;
  options.exact = *exact == 1;
  return options;
}

absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) {
  absl::StatusOr<SourceOptions> options = ParseSourceOptions(uri);
  if (!options.ok()) return options.status();
  if (uri.path.empty()) {
    return absl::InvalidArgumentError(
        "camera URI 'libcamera:': expected libcamera:<camera id>, as `iris list` shows it");
  }
  absl::StatusOr<std::shared_ptr<ManagerHandle>> manager = ManagerHandle::Get();
  if (!manager.ok()) return manager.status();
  std::shared_ptr<libcamera::Camera> camera = (*manager)->manager().get(uri.path);
  if (camera == nullptr) {
    std::string ids;
    for (const std::shared_ptr<libcamera::Camera>& c : (*manager)->manager().cameras()) {
      ids += fmt::format("{}{}", ids.empty() ? "" : ", ", c->id());
    }
    return absl::NotFoundError(
        fmt::format("no libcamera camera '{}'; {}", uri.path,
                    ids.empty() ? "libcamera found no camera" : "libcamera has " + ids));
  }
  return MakeLibcameraSource(*std::move(manager), std::move(camera), uri.ToString(), *options);
}

class LibcameraBackend final : public CameraBackend {
 public:
  std::string_view Scheme() const override { return kScheme; }

  absl::StatusOr<std::vector<CameraInfo>> Enumerate() override {
    absl::StatusOr<std::shared_ptr<ManagerHandle>> manager = ManagerHandle::Get();
    if (!manager.ok()) return manager.status();
    std::vector<CameraInfo> cameras;
    for (const std::shared_ptr<libcamera::Camera>& camera : (*manager)->manager().cameras()) {
      cameras.push_back(DescribeCamera(*camera, libcamera::StreamRole::VideoRecording));
    }
    return cameras;
  }

  absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) override {
    return libcam::Open(uri);
  }
};

}  // namespace

std::unique_ptr<CameraBackend> MakeLibcameraBackend() {
  return std::make_unique<LibcameraBackend>();
}

absl::StatusOr<std::unique_ptr<FrameSource>> OpenLibcameraCamera(std::string_view uri) {
  absl::StatusOr<CameraUri> parsed = ParseCameraUri(uri);
  if (!parsed.ok()) return parsed.status();
  if (parsed->scheme != kScheme) {
    return absl::InvalidArgumentError(
        fmt::format("camera URI '{}': expected the scheme libcamera:", uri));
  }
  return Open(*parsed);
}

std::string LibcameraVersion() {
  absl::StatusOr<std::shared_ptr<ManagerHandle>> manager = ManagerHandle::Get();
  if (!manager.ok()) return "unavailable";
  return libcamera::CameraManager::version();
}

}  // namespace iris::drivers::libcam
