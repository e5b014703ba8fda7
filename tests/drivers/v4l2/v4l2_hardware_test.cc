// A real V4L2 camera through the kernel. Label `hardware`: skipped on
// machines without /dev/video0.
#include <gtest/gtest.h>

#include <filesystem>

#include "iris/drivers/convert.h"
#include "iris/drivers/v4l2/v4l2_backend.h"

namespace iris::drivers::v4l2 {
namespace {

TEST(V4l2Hardware, StreamsFramesFromDevVideo0) {
  if (!std::filesystem::exists("/dev/video0")) GTEST_SKIP() << "no /dev/video0 here";
  auto backend = MakeV4l2Backend();
  auto cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  auto uri = ParseCameraUri("v4l2:/dev/video0");
  ASSERT_TRUE(uri.ok());
  auto camera = backend->Open(*uri);
  ASSERT_TRUE(camera.ok()) << camera.status();
  ASSERT_TRUE((*camera)->Start({}).ok());
  const StreamConfig active = (*camera)->ActiveConfig();
  for (int i = 0; i < 5; ++i) {
    auto frame = (*camera)->Grab(absl::Seconds(5));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(frame->width, active.width);
    EXPECT_EQ(frame->height, active.height);
    EXPECT_TRUE(ToMono8(*frame).ok());
  }
}

}  // namespace
}  // namespace iris::drivers::v4l2
