#include "camera_manager.h"

#include <fmt/format.h>
#include <libcamera/logging.h>

#include <cstdlib>
#include <cstring>

namespace iris::drivers::libcam {

absl::StatusOr<std::shared_ptr<ManagerHandle>> ManagerHandle::Get() {
  // The manager is made inside this static's constructor, so that
  // libcamera's internal statics (created while it starts) are destroyed
  // after it at exit, not before.
  struct Holder {
    Holder() {
      // libcamera logs INFO and WARN lines (a missing IPA, its version) on
      // every start; its own variable still chooses when set. Its logger
      // reads the variable once, when first used, which is about now.
      const bool quiet = std::getenv("LIBCAMERA_LOG_LEVELS") == nullptr;
      if (quiet) setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", /*overwrite=*/0);
      std::shared_ptr<ManagerHandle> made(new ManagerHandle);
      made->manager_ = std::make_unique<libcamera::CameraManager>();
      made->manager_->cameraAdded.connect(made.get(), &ManagerHandle::OnCameraAdded);
      made->manager_->cameraRemoved.connect(made.get(), &ManagerHandle::OnCameraRemoved);
      const int error = made->manager_->start();
      if (quiet) libcamera::logSetLevel("*", "ERROR");  // in case the logger was older
      if (error < 0) {
        status = absl::InternalError(
            fmt::format("libcamera's camera manager failed to start: {}", std::strerror(-error)));
        made->manager_.reset();
        return;
      }
      handle = std::move(made);
    }
    absl::Status status;
    std::shared_ptr<ManagerHandle> handle;
  };
  static Holder holder;
  if (!holder.status.ok()) return holder.status;
  return holder.handle;
}

ManagerHandle::~ManagerHandle() {
  if (manager_ == nullptr) return;
  manager_->cameraAdded.disconnect(this);
  manager_->cameraRemoved.disconnect(this);
  manager_->stop();
}

// On libcamera's thread: record only.
void ManagerHandle::OnCameraAdded(std::shared_ptr<libcamera::Camera> /*camera*/) { ++added_; }

void ManagerHandle::OnCameraRemoved(std::shared_ptr<libcamera::Camera> /*camera*/) { ++removed_; }

}  // namespace iris::drivers::libcam
