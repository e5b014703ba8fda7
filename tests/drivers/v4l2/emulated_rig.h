// Test helpers: the V4L2 backend over an emulated V4L2 device.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame_source.h"
#include "iris/drivers/v4l2/testing/emulated_v4l2.h"
#include "iris/drivers/v4l2/v4l2_backend.h"

namespace iris::drivers::v4l2 {

// An emulation with a webcam at /dev/video0 (unless told otherwise), the
// backend over it, and what the backend logged.
struct EmulatedRig {
  explicit EmulatedRig(bool with_webcam = true) {
    if (with_webcam) {
      EXPECT_TRUE(emulation->AddDevice(WebcamSpec("/dev/video0")).ok());
    }
    V4l2Options options;
    options.log = [this](std::string_view message) {
      std::lock_guard lock(log_mutex);
      log.emplace_back(message);
    };
    backend = MakeV4l2Backend(emulation, options);
  }

  absl::StatusOr<std::unique_ptr<FrameSource>> Open(const std::string& uri) {
    auto parsed = ParseCameraUri(uri);
    if (!parsed.ok()) return parsed.status();
    return backend->Open(*parsed);
  }

  std::unique_ptr<FrameSource> OpenOrDie(const std::string& uri) {
    auto camera = Open(uri);
    EXPECT_TRUE(camera.ok()) << camera.status();
    return camera.ok() ? *std::move(camera) : nullptr;
  }

  std::vector<std::string> Log() {
    std::lock_guard lock(log_mutex);
    return log;
  }

  std::shared_ptr<EmulatedV4l2> emulation = EmulatedV4l2::Create();
  std::unique_ptr<CameraBackend> backend;
  std::mutex log_mutex;
  std::vector<std::string> log;
};

}  // namespace iris::drivers::v4l2
