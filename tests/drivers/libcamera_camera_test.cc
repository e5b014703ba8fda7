// Streaming from a real libcamera camera: skipped without one (label
// `hardware`).
#include <gtest/gtest.h>

#include <vector>

#include "absl/time/time.h"
#include "iris/drivers/libcamera/libcamera_backend.h"

namespace iris::drivers::libcam {
namespace {

TEST(LibcameraCamera, FirstCameraStreamsFramesWithRisingSequenceAndTimestamps) {
  std::unique_ptr<CameraBackend> backend = MakeLibcameraBackend();
  absl::StatusOr<std::vector<CameraInfo>> cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  if (cameras->empty()) GTEST_SKIP() << "no libcamera camera on this machine";
  absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenLibcameraCamera(cameras->front().uri);
  ASSERT_TRUE(source.ok()) << source.status();
  ASSERT_TRUE((*source)->Start({}).ok());
  const StreamConfig active = (*source)->ActiveConfig();
  ASSERT_TRUE(active.format.has_value());
  std::vector<Frame> held;  // frames keep their buffers until released
  uint64_t last_sequence = 0;
  int64_t last_host_ns = 0;
  for (int i = 0; i < 10; ++i) {
    absl::StatusOr<Frame> frame = (*source)->Grab(absl::Seconds(5));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(frame->width, active.width);
    EXPECT_EQ(frame->height, active.height);
    if (i > 0) {
      EXPECT_GT(frame->sequence, last_sequence);
    }
    EXPECT_GE(frame->host_timestamp_ns, last_host_ns);
    last_sequence = frame->sequence;
    last_host_ns = frame->host_timestamp_ns;
    if (held.size() < 2) held.push_back(*frame);
  }
  source->reset();  // the held frames stay readable
  for (const Frame& frame : held) EXPECT_NE(frame.data.get(), nullptr);
}

}  // namespace
}  // namespace iris::drivers::libcam
