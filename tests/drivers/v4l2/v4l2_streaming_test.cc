// Streaming through the real V4L2 backend over the emulated device: frames,
// sequence and timestamps, zero-copy buffers and their return, consumers
// that hold frames, unplug and reconnect.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <numeric>
#include <thread>
#include <vector>

#include "emulated_rig.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/grabber.h"

namespace iris::drivers::v4l2 {
namespace {

using ::testing::HasSubstr;

constexpr absl::Duration kTimeout = absl::Seconds(5);

StreamConfig Config(PixelFormat format, int width = 640, int height = 480, double fps = 0) {
  StreamConfig config;
  config.format = format;
  config.width = width;
  config.height = height;
  config.fps = fps;
  return config;
}

uint64_t Checksum(const Frame& frame) {
  return std::accumulate(frame.Bytes().begin(), frame.Bytes().end(), uint64_t(0));
}

double Mean(const Frame& mono8) {
  double sum = 0;
  for (int y = 0; y < mono8.height; ++y)
    for (int x = 0; x < mono8.width; ++x) sum += mono8.Row(y)[x];
  return sum / (double(mono8.width) * mono8.height);
}

// Collects `count` frames from a queue.
std::vector<Frame> Collect(FrameQueue& queue, int count) {
  std::vector<Frame> frames;
  while (int(frames.size()) < count) {
    auto frame = queue.Next(kTimeout);
    EXPECT_TRUE(frame.ok()) << frame.status();
    if (!frame.ok()) break;
    frames.push_back(*std::move(frame));
  }
  return frames;
}

TEST(V4l2Streaming, AGrabberDeliversFramesWithTheDriversSequenceAndTimestamps) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  GrabberOptions options;
  options.stream = Config(PixelFormat::kYuyv, 640, 480, 30);
  auto grabber = Grabber::Start(std::move(camera), options);
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  auto queue = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 16});
  std::vector<Frame> frames = Collect(*queue, 10);
  ASSERT_EQ(frames.size(), 10u);
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& frame = frames[i];
    EXPECT_EQ(frame.format, PixelFormat::kYuyv);
    EXPECT_EQ(frame.width, 640);
    EXPECT_EQ(frame.stride, 1280);
    EXPECT_EQ(frame.size_bytes, 640u * 480u * 2u);
    // Monotonic driver timestamps, taken before the host dequeued the frame.
    EXPECT_LE(frame.device_timestamp_ns, frame.host_timestamp_ns);
    if (i == 0) continue;
    const Frame& previous = frames[i - 1];
    ASSERT_GT(frame.sequence, previous.sequence);
    const double period_ms = (frame.device_timestamp_ns - previous.device_timestamp_ns) / 1e6 /
                             double(frame.sequence - previous.sequence);
    EXPECT_NEAR(period_ms, 1000.0 / 30, 15) << "frame " << i;
  }
  // The same clock as the host's (the first frame may wait for the emulated
  // sensor's start-up; the last is current).
  EXPECT_LT(frames.back().host_timestamp_ns - frames.back().device_timestamp_ns, 1'000'000'000);
  const GrabberStats stats = (*grabber)->Stats();
  EXPECT_GE(stats.frames_grabbed, 10u);
  EXPECT_EQ(stats.frames_missed,
            frames.back().sequence - frames.front().sequence - (frames.size() - 1))
      << "the grabber counts the driver's sequence gaps (none expected here)";
  EXPECT_GE(stats.source.at("frames_delivered"), 10u);
}

TEST(V4l2Streaming, FramesPointIntoTheMappedDriverBuffersWithoutACopy) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kYuyv)).ok());
  auto frame = camera->Grab(kTimeout);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_TRUE(rig.emulation->IsInsideMapping(frame->data.get(), frame->size_bytes));
  EmulatedV4l2::QueueState queue = rig.emulation->Queue("/dev/video0");
  EXPECT_EQ(queue.buffers, 4);
  EXPECT_EQ(queue.mapped, 4);
  EXPECT_EQ(queue.dequeued, 1) << "the frame holds its buffer";
  EXPECT_EQ(camera->Statistics().at("frames_copied"), 0u);
}

TEST(V4l2Streaming, ReleasingTheLastCopyOfAFrameRequeuesItsBuffer) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kMono8, 640, 480, 60)).ok());
  auto frame = camera->Grab(kTimeout);
  ASSERT_TRUE(frame.ok()) << frame.status();
  Frame copy = *frame;  // shares the buffer
  frame = absl::UnknownError("released");
  EXPECT_EQ(rig.emulation->Queue("/dev/video0").dequeued, 1);
  copy = Frame();
  EXPECT_EQ(rig.emulation->Queue("/dev/video0").dequeued, 0) << "requeued at once";
  // Steady streaming, a frame at a time, never runs out of buffers.
  for (int i = 0; i < 20; ++i) {
    auto next = camera->Grab(kTimeout);
    ASSERT_TRUE(next.ok()) << next.status();
  }
  EXPECT_EQ(rig.emulation->Queue("/dev/video0").dequeued, 0);
  EXPECT_EQ(camera->Statistics().at("frames_copied"), 0u);
}

TEST(V4l2Streaming, AConsumerHoldingEveryFrameCannotStallTheStream) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kMono8, 640, 480, 60)).ok());
  std::vector<Frame> held;
  for (int i = 0; i < 12; ++i) {  // three times the buffers
    auto frame = camera->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << "frame " << i << ": " << frame.status();
    held.push_back(*std::move(frame));
  }
  // Two lent without a copy; the rest copied out of the two kept queued.
  EXPECT_TRUE(rig.emulation->IsInsideMapping(held[0].data.get(), held[0].size_bytes));
  EXPECT_TRUE(rig.emulation->IsInsideMapping(held[1].data.get(), held[1].size_bytes));
  EXPECT_FALSE(rig.emulation->IsInsideMapping(held[2].data.get(), held[2].size_bytes));
  EXPECT_EQ(camera->Statistics().at("frames_copied"), 10u);
  const EmulatedV4l2::QueueState queue = rig.emulation->Queue("/dev/video0");
  EXPECT_EQ(queue.dequeued, 2);
  EXPECT_EQ(queue.queued + queue.done, 2) << "the reserve stays with the driver";
  for (size_t i = 1; i < held.size(); ++i) EXPECT_GT(held[i].sequence, held[i - 1].sequence);
}

TEST(V4l2Streaming, SubscribersHoldingFramesCannotStallTheGrabber) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  GrabberOptions options;
  options.stream = Config(PixelFormat::kMono8, 640, 480, 60);
  auto grabber = Grabber::Start(std::move(camera), options);
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  // A queue that keeps 8 frames nobody takes, and a consumer that holds 8.
  auto hoarder = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 8});
  auto consumer = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 8});
  std::vector<Frame> held = Collect(*consumer, 20);
  EXPECT_EQ(held.size(), 20u);
  EXPECT_EQ(hoarder->size(), 8u);
}

TEST(V4l2Streaming, FramesOutliveStopAndTheSourceWithTheirPixelsIntact) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kYuyv)).ok());
  std::vector<Frame> held;
  std::vector<uint64_t> sums;
  for (int i = 0; i < 3; ++i) {
    auto frame = camera->Grab(kTimeout);
    ASSERT_TRUE(frame.ok()) << frame.status();
    sums.push_back(Checksum(*frame));
    held.push_back(*std::move(frame));
  }
  camera->Stop();
  // The stopped stream freed the device's queue: another source streams.
  auto other = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(other, nullptr);
  ASSERT_TRUE(other->Start(Config(PixelFormat::kYuyv)).ok());
  ASSERT_TRUE(other->Grab(kTimeout).ok());
  other.reset();
  camera.reset();
  for (size_t i = 0; i < held.size(); ++i) {
    EXPECT_TRUE(rig.emulation->IsInsideMapping(held[i].data.get(), held[i].size_bytes));
    EXPECT_EQ(Checksum(held[i]), sums[i]) << "frame " << i;
  }
  EXPECT_EQ(rig.emulation->OpenFiles(), 1) << "the frames keep the node open";
  held.clear();  // the last frame unmaps the buffers and closes the node
  EXPECT_EQ(rig.emulation->Mappings(), 0);
  EXPECT_EQ(rig.emulation->OpenFiles(), 0);
  EXPECT_EQ(rig.emulation->BadMunmaps(), 0);
}

TEST(V4l2Streaming, AFrameOfAnEarlierStreamIsNotRequeuedIntoTheNextOne) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kYuyv)).ok());
  auto old_frame = camera->Grab(kTimeout);
  ASSERT_TRUE(old_frame.ok()) << old_frame.status();
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kYuyv, 320, 240)).ok());  // restart
  auto frame = camera->Grab(kTimeout);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->width, 320);
  const EmulatedV4l2::QueueState before = rig.emulation->Queue("/dev/video0");
  old_frame = absl::UnknownError("released");
  const EmulatedV4l2::QueueState after = rig.emulation->Queue("/dev/video0");
  EXPECT_EQ(after.queued + after.done, before.queued + before.done);
  EXPECT_EQ(after.mapped, 4) << "the old stream's mappings are gone";
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(camera->Grab(kTimeout).ok());
}

// Sleeps once, after the first frame: a consumer that fell behind.
class StallOnce : public FrameSource {
 public:
  StallOnce(std::unique_ptr<FrameSource> inner, absl::Duration stall)
      : inner_(std::move(inner)), stall_(stall) {}
  const CameraInfo& Info() const override { return inner_->Info(); }
  absl::Status Start(const StreamConfig& config) override { return inner_->Start(config); }
  StreamConfig ActiveConfig() const override { return inner_->ActiveConfig(); }
  absl::StatusOr<Frame> Grab(absl::Duration timeout) override {
    auto frame = inner_->Grab(timeout);
    if (frame.ok() && !stalled_) {
      stalled_ = true;
      absl::SleepFor(stall_);
    }
    return frame;
  }
  void Stop() override { inner_->Stop(); }
  std::vector<ControlInfo> Controls() const override { return inner_->Controls(); }
  absl::StatusOr<double> GetControl(std::string_view name) const override {
    return inner_->GetControl(name);
  }
  absl::Status SetControl(std::string_view name, double value) override {
    return inner_->SetControl(name, value);
  }

 private:
  std::unique_ptr<FrameSource> inner_;
  const absl::Duration stall_;
  bool stalled_ = false;
};

TEST(V4l2Streaming, FramesTheDriverDroppedShowAsSequenceGapsTheGrabberCounts) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?buffers=4");
  ASSERT_NE(camera, nullptr);
  GrabberOptions options;
  options.stream = Config(PixelFormat::kMono8, 640, 480, 60);
  // 4 buffers fill in 67 ms at 60 fps; the next 250 ms of frames are lost.
  auto grabber = Grabber::Start(
      std::make_unique<StallOnce>(std::move(camera), absl::Milliseconds(300)), options);
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  auto queue = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 32});
  std::vector<Frame> frames = Collect(*queue, 10);
  ASSERT_EQ(frames.size(), 10u);
  const GrabberStats stats = (*grabber)->Stats();
  EXPECT_GE(stats.frames_missed, 10u);
  EXPECT_GE(rig.emulation->Queue("/dev/video0").frames_dropped, stats.frames_missed);
}

TEST(V4l2Streaming, RowsKeepTheDriversBytesPerLine) {
  EmulatedRig rig(false);
  EmulatedDeviceSpec spec = WebcamSpec("/dev/video0");
  spec.bytesperline_align = 1024;
  ASSERT_TRUE(rig.emulation->AddDevice(spec).ok());
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kMono8)).ok());
  auto frame = camera->Grab(kTimeout);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->stride, 1024);
  EXPECT_EQ(frame->size_bytes, 1024u * 480u);
  auto mono = ToMono8(*frame);
  ASSERT_TRUE(mono.ok()) << mono.status();
  EXPECT_EQ(mono->stride, 640);
  EXPECT_GT(Mean(*mono), 20);
}

TEST(V4l2Streaming, EveryFormatItNegotiatesConvertsToMono8) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  for (PixelFormat format :
       {PixelFormat::kYuyv, PixelFormat::kMjpeg, PixelFormat::kMono8, PixelFormat::kMono16,
        PixelFormat::kBayerRggb8, PixelFormat::kBayerBggr8, PixelFormat::kBayerGrbg8,
        PixelFormat::kBayerGbrg8}) {
    ASSERT_TRUE(camera->Start(Config(format)).ok()) << PixelFormatName(format);
    auto frame = camera->Grab(kTimeout);
    ASSERT_TRUE(frame.ok()) << PixelFormatName(format) << ": " << frame.status();
    EXPECT_EQ(frame->format, format);
    auto mono = ToMono8(*frame);
    ASSERT_TRUE(mono.ok()) << PixelFormatName(format) << ": " << mono.status();
    EXPECT_EQ(mono->width, 640);
    const double mean = Mean(*mono);
    EXPECT_GT(mean, 40) << PixelFormatName(format);
    EXPECT_LT(mean, 220) << PixelFormatName(format);
  }
}

TEST(V4l2Unplug, UnplugMidStreamEndsTheStreamWithUnavailableNamingTheDevice) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start(Config(PixelFormat::kYuyv)).ok());
  ASSERT_TRUE(camera->Grab(kTimeout).ok());
  rig.emulation->Unplug("/dev/video0");
  auto frame = camera->Grab(kTimeout);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(
      std::string(frame.status().message()),
      testing::AllOf(HasSubstr("/dev/video0"), HasSubstr("ENODEV"), HasSubstr("unplugged")));
}

TEST(V4l2Unplug, AGrabberWithoutReopenClosesItsQueuesWithUnavailable) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  auto grabber = Grabber::Start(std::move(camera), {});
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  auto queue = (*grabber)->Subscribe();
  ASSERT_TRUE(queue->Next(kTimeout).ok());
  rig.emulation->Unplug("/dev/video0");
  absl::Status end = absl::OkStatus();
  for (int i = 0; i < 100 && end.ok(); ++i) end = queue->Next(kTimeout).status();
  EXPECT_EQ(end.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(end.message()), HasSubstr("/dev/video0"));
}

TEST(V4l2Unplug, TheGrabberReconnectsWhenTheDeviceReturnsAndFramesResume) {
  EmulatedRig rig;
  const std::string uri = "v4l2:/dev/video0?format=yuyv";
  auto camera = rig.OpenOrDie(uri);
  ASSERT_NE(camera, nullptr);
  GrabberOptions options;
  options.reconnect_interval = absl::Milliseconds(50);
  options.reopen = [&rig, uri] { return rig.Open(uri); };
  auto grabber = Grabber::Start(std::move(camera), options);
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  auto queue = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 4});
  ASSERT_EQ(Collect(*queue, 3).size(), 3u);

  rig.emulation->Unplug("/dev/video0");
  for (int i = 0; i < 100 && (*grabber)->Stats().connected; ++i)
    absl::SleepFor(absl::Milliseconds(10));
  EXPECT_FALSE((*grabber)->Stats().connected);
  absl::SleepFor(absl::Milliseconds(200));  // reopen attempts fail meanwhile: NotFound
  while (queue->size() > 0) queue->Next(absl::ZeroDuration()).IgnoreError();
  ASSERT_TRUE(rig.emulation->Replug("/dev/video0").ok());

  std::vector<Frame> resumed = Collect(*queue, 5);
  ASSERT_EQ(resumed.size(), 5u);
  const GrabberStats stats = (*grabber)->Stats();
  EXPECT_TRUE(stats.connected);
  EXPECT_EQ(stats.reconnects, 1u);
  EXPECT_EQ(resumed.front().format, PixelFormat::kYuyv);
  EXPECT_LT(resumed.front().sequence, 5u) << "a fresh device counts from 0";
}

}  // namespace
}  // namespace iris::drivers::v4l2
