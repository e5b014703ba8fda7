#include "iris/drivers/camera_registry.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "absl/status/status.h"

namespace iris::drivers {

void CameraRegistry::Add(std::unique_ptr<CameraBackend> backend) {
  backends_.push_back(std::move(backend));
}

std::vector<std::string> CameraRegistry::Schemes() const {
  std::vector<std::string> schemes;
  for (const auto& backend : backends_) schemes.emplace_back(backend->Scheme());
  return schemes;
}

absl::StatusOr<std::unique_ptr<FrameSource>> CameraRegistry::Open(std::string_view uri) const {
  auto parsed = ParseCameraUri(uri);
  if (!parsed.ok()) return parsed.status();
  for (const auto& backend : backends_) {
    if (backend->Scheme() == parsed->scheme) return backend->Open(*parsed);
  }
  return absl::InvalidArgumentError(fmt::format(
      "camera URI '{}': unknown scheme '{}'; this build knows {}", uri, parsed->scheme,
      backends_.empty() ? "no backends" : fmt::format("{}", fmt::join(Schemes(), ", "))));
}

EnumerationResult CameraRegistry::EnumerateAll() const {
  EnumerationResult result;
  for (const auto& backend : backends_) {
    auto cameras = backend->Enumerate();
    if (!cameras.ok()) {
      result.errors.push_back(absl::Status(
          cameras.status().code(),
          fmt::format("{}: {}", backend->Scheme(), std::string(cameras.status().message()))));
      continue;
    }
    for (auto& camera : *cameras) result.cameras.push_back(std::move(camera));
  }
  return result;
}

}  // namespace iris::drivers
