// The cameras an irisd serves: each opened once, streamed by one Grabber
// whatever the number of clients, and reopened when it is lost.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_registry.h"
#include "iris/drivers/grabber.h"

namespace iris::service {

struct ManagedCamera {
  std::string id;  // "cam0", "cam1", ... in the order given
  std::string uri;
  drivers::CameraInfo info;
  std::unique_ptr<drivers::Grabber> grabber;
};

struct CameraManagerOptions {
  std::vector<std::string> uris;
  bool discover = false;  // also open every camera the backends enumerate
  absl::Duration reconnect_interval = absl::Milliseconds(500);
  // GrabberOptions::realtime_priority of every camera: capture runs before
  // the streams that serve it, so that clients share what capture leaves.
  int capture_realtime_priority = 10;
};

class CameraManager {
 public:
  // Opens every camera; an error names the URI that failed and why.
  static absl::StatusOr<std::unique_ptr<CameraManager>> Create(
      const drivers::CameraRegistry& registry, const CameraManagerOptions& options);

  const std::vector<std::unique_ptr<ManagedCamera>>& cameras() const { return cameras_; }
  // NotFound listing the ids there are.
  absl::StatusOr<ManagedCamera*> Find(std::string_view id) const;

 private:
  std::vector<std::unique_ptr<ManagedCamera>> cameras_;
};

}  // namespace iris::service
