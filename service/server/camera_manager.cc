#include "iris/server/camera_manager.h"

#include <fmt/format.h>

#include <set>

#include "status.h"

namespace iris::service {

absl::StatusOr<std::unique_ptr<CameraManager>> CameraManager::Create(
    const drivers::CameraRegistry& registry, const CameraManagerOptions& options) {
  std::vector<std::string> uris = options.uris;
  if (options.discover) {
    const drivers::EnumerationResult found = registry.EnumerateAll();
    std::set<std::string> seen(uris.begin(), uris.end());
    for (const auto& camera : found.cameras) {
      if (seen.insert(camera.uri).second) uris.push_back(camera.uri);
    }
  }
  auto manager = std::unique_ptr<CameraManager>(new CameraManager);
  for (const std::string& uri : uris) {
    auto source = registry.Open(uri);
    if (!source.ok()) {
      return absl::Status(
          source.status().code(),
          fmt::format("camera {}: {}", uri, std::string(source.status().message())));
    }
    drivers::GrabberOptions grabber_options;
    grabber_options.reconnect_interval = options.reconnect_interval;
    grabber_options.realtime_priority = options.capture_realtime_priority;
    // A lost camera is reopened from its URI; clients see UNAVAILABLE meanwhile.
    grabber_options.reopen = [&registry, uri] { return registry.Open(uri); };
    auto grabber = drivers::Grabber::Start(std::move(*source), grabber_options);
    if (!grabber.ok()) return grabber.status();
    auto camera = std::make_unique<ManagedCamera>();
    camera->id = fmt::format("cam{}", manager->cameras_.size());
    camera->uri = uri;
    camera->info = (*grabber)->Info();
    camera->grabber = std::move(*grabber);
    manager->cameras_.push_back(std::move(camera));
  }
  return manager;
}

absl::StatusOr<ManagedCamera*> CameraManager::Find(std::string_view id) const {
  if (absl::Status s = CheckIdLength("camera id", id); !s.ok()) return s;
  std::string ids;
  for (const auto& camera : cameras_) {
    if (camera->id == id) return camera.get();
    ids += fmt::format("{}{}", ids.empty() ? "" : ", ", camera->id);
  }
  return absl::NotFoundError(
      fmt::format("no camera '{}'; this irisd has {}", Echo(id), ids.empty() ? "no cameras" : ids));
}

}  // namespace iris::service
