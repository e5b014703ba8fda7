// The process's one libcamera::CameraManager. Private to drivers/libcamera/.
//
// libcamera allows one CameraManager per process; this owns it. It starts on
// the first Get() and stops when the process exits, or later if a camera
// still holds it (every camera keeps a reference, so the manager outlives
// them).
#pragma once

#include <libcamera/camera_manager.h>

#include <atomic>
#include <cstdint>
#include <memory>

#include "absl/status/statusor.h"

namespace iris::drivers::libcam {

class ManagerHandle {
 public:
  // Internal, with libcamera's errno, when the manager fails to start (the
  // same error on every later call).
  static absl::StatusOr<std::shared_ptr<ManagerHandle>> Get();
  ~ManagerHandle();

  libcamera::CameraManager& manager() { return *manager_; }

  // Hotplug events seen since start (recorded on libcamera's thread).
  uint64_t cameras_added() const { return added_.load(); }
  uint64_t cameras_removed() const { return removed_.load(); }

 private:
  ManagerHandle() = default;
  void OnCameraAdded(std::shared_ptr<libcamera::Camera> camera);
  void OnCameraRemoved(std::shared_ptr<libcamera::Camera> camera);

  std::unique_ptr<libcamera::CameraManager> manager_;
  std::atomic<uint64_t> added_{0};
  std::atomic<uint64_t> removed_{0};
};

}  // namespace iris::drivers::libcam
