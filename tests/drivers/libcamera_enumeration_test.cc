// The libcamera backend on this machine: whatever cameras it has (none, in
// CI), enumeration works and errors name what is there.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "iris/drivers/libcamera/libcamera_backend.h"

namespace iris::drivers::libcam {
namespace {

TEST(LibcameraBackend, EnumerationSucceedsWithOrWithoutCameras) {
  std::unique_ptr<CameraBackend> backend = MakeLibcameraBackend();
  EXPECT_EQ(backend->Scheme(), "libcamera");
  absl::StatusOr<std::vector<CameraInfo>> cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  for (const CameraInfo& camera : *cameras) {
    EXPECT_EQ(camera.backend, "libcamera");
    EXPECT_EQ(camera.uri.rfind("libcamera:", 0), 0u) << camera.uri;
    EXPECT_FALSE(camera.serial.empty());
  }
  // A second enumeration reuses the process's one camera manager.
  EXPECT_TRUE(backend->Enumerate().ok());
}

TEST(LibcameraBackend, RunsAgainstTheLibcameraItWasBuiltFor) {
  EXPECT_EQ(LibcameraVersion().rfind("v0.", 0), 0u) << LibcameraVersion();
}

TEST(LibcameraBackend, UnknownCameraIsNotFoundNamingTheCamerasThere) {
  std::unique_ptr<CameraBackend> backend = MakeLibcameraBackend();
  absl::StatusOr<std::vector<CameraInfo>> cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  absl::StatusOr<std::unique_ptr<FrameSource>> source =
      OpenLibcameraCamera("libcamera:/base/no/such/sensor@10");
  ASSERT_EQ(source.status().code(), absl::StatusCode::kNotFound) << source.status();
  const std::string message(source.status().message());
  EXPECT_NE(message.find("/base/no/such/sensor@10"), std::string::npos) << message;
  if (cameras->empty()) {
    EXPECT_NE(message.find("found no camera"), std::string::npos) << message;
  } else {
    const std::string first_id = cameras->front().uri.substr(std::string("libcamera:").size());
    EXPECT_NE(message.find(first_id), std::string::npos) << message;
  }
}

TEST(LibcameraBackend, MalformedUrisAreInvalidArgument) {
  EXPECT_EQ(OpenLibcameraCamera("libcamera:").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenLibcameraCamera("libcamera:cam?role=portrait").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenLibcameraCamera("libcamera:cam?bufers=4").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenLibcameraCamera("libcamera:cam?exact=2").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenLibcameraCamera("v4l2:/dev/video0").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace iris::drivers::libcam
