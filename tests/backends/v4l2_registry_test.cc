// The build's registry has the V4L2 backend, over the kernel.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "iris/backends/backends.h"

namespace iris::backends {
namespace {

using ::testing::Contains;

TEST(V4l2Registry, TheRegistryOpensV4l2UrisWithTheKernelBackend) {
  EXPECT_THAT(AllBackends().Schemes(), Contains("v4l2"));
  // No such node here or anywhere: NotFound, not "unknown scheme".
  auto camera = AllBackends().Open("v4l2:/dev/video-iris-test-none");
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kNotFound) << camera.status();
}

TEST(V4l2Registry, EnumeratingWithoutV4l2DevicesIsNoError) {
  const drivers::EnumerationResult result = AllBackends().EnumerateAll();
  for (const absl::Status& error : result.errors) {
    EXPECT_EQ(std::string(error.message()).rfind("v4l2:", 0), std::string::npos) << error;
  }
}

}  // namespace
}  // namespace iris::backends
