#include "iris/drivers/frame_set.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_queue.h"
#include "iris/drivers/grabber.h"
#include "iris/sim/sim_camera.h"

namespace iris::drivers {
namespace {

// A 4x4 Mono8 frame stamped `device_ms`, numbered `sequence`.
Frame FrameAt(double device_ms, uint64_t sequence = 0, double host_ms = 0) {
  const std::vector<uint8_t> pixels(16, 0);
  Frame frame = *Frame::FromBytes(4, 4, PixelFormat::kMono8, pixels);
  frame.device_timestamp_ns = int64_t(device_ms * 1e6);
  frame.host_timestamp_ns = int64_t(host_ms * 1e6);
  frame.sequence = sequence;
  return frame;
}

TEST(FrameSetMatcher, MatchesFramesOfOneInstantAndCountsTheOnesLeftOver) {
  FrameSetMatcher matcher(2, {.clock = MatchClock::kDevice, .tolerance = absl::Milliseconds(2)});
  std::vector<FrameSet> sets;
  const auto add = [&](size_t camera, double ms) {
    if (auto set = matcher.Add(camera, FrameAt(ms))) sets.push_back(*std::move(set));
  };
  // Camera 1 lags by a millisecond and loses its frame of 66 ms.
  add(0, 0);
  add(1, 1);
  add(0, 33);
  add(0, 66);
  add(1, 34);
  add(0, 100);
  add(1, 101);
  ASSERT_EQ(sets.size(), 3u);
  EXPECT_EQ(sets[0].frames[0].device_timestamp_ns, 0);
  EXPECT_EQ(sets[0].frames[1].device_timestamp_ns, 1'000'000);
  EXPECT_EQ(sets[0].spread, 1'000'000);
  EXPECT_EQ(sets[1].stamp, 33'000'000);
  EXPECT_EQ(sets[2].stamp, 100'000'000);
  EXPECT_EQ(matcher.stats().framesets, 3u);
  EXPECT_EQ(matcher.stats().unmatched, (std::vector<uint64_t>{1, 0}));
}

TEST(FrameSetMatcher, FramesFartherApartThanTheToleranceNeverMatch) {
  FrameSetMatcher matcher(2, {.clock = MatchClock::kDevice, .tolerance = absl::Milliseconds(2)});
  int sets = 0;
  for (int i = 0; i < 10; ++i) {
    sets += matcher.Add(0, FrameAt(33.0 * i)).has_value();
    sets += matcher.Add(1, FrameAt(33.0 * i + 16)).has_value();  // half a frame late
  }
  EXPECT_EQ(sets, 0);
  // Every frame but the newest of one camera was given up, and counted.
  EXPECT_EQ(matcher.stats().unmatched[0] + matcher.stats().unmatched[1], 19u);
}

TEST(FrameSetMatcher, GivesUpTheOldestFramesOfACameraWhileAnotherStalls) {
  FrameSetMatcher matcher(3, {.clock = MatchClock::kDevice, .max_pending = 8});
  for (int i = 0; i < 20; ++i) EXPECT_FALSE(matcher.Add(0, FrameAt(10.0 * i)).has_value());
  EXPECT_EQ(matcher.stats().unmatched[0], 12u);
  EXPECT_EQ(matcher.stats().framesets, 0u);
}

TEST(FrameSetMatcher, MatchesBySequenceOrHostClockWhenAskedTo) {
  FrameSetMatcher by_sequence(2, {.clock = MatchClock::kSequence});
  // Device clocks that share nothing; the trigger numbers the frames alike.
  EXPECT_FALSE(by_sequence.Add(0, FrameAt(5, 7)).has_value());
  EXPECT_TRUE(by_sequence.Add(1, FrameAt(90000, 7)).has_value());
  EXPECT_FALSE(by_sequence.Add(0, FrameAt(38, 8)).has_value());
  EXPECT_FALSE(by_sequence.Add(1, FrameAt(90033, 9)).has_value());  // 8 lost: 8 given up
  EXPECT_EQ(by_sequence.stats().unmatched, (std::vector<uint64_t>{1, 0}));

  FrameSetMatcher by_host(2, {.clock = MatchClock::kHost, .tolerance = absl::Milliseconds(3)});
  EXPECT_FALSE(by_host.Add(0, FrameAt(0, 0, 1000)).has_value());
  EXPECT_TRUE(by_host.Add(1, FrameAt(777, 0, 1002)).has_value());
}

TEST(FrameSetMatcher, CountsAFrameOlderThanItsCamerasPreviousOne) {
  FrameSetMatcher matcher(2, {});
  EXPECT_FALSE(matcher.Add(0, FrameAt(100)).has_value());
  EXPECT_FALSE(matcher.Add(0, FrameAt(50)).has_value());
  EXPECT_EQ(matcher.stats().unmatched[0], 1u);
  EXPECT_TRUE(matcher.Add(1, FrameAt(100)).has_value());
}

TEST(FrameSetQueue, RefusesFewerThanTwoQueues) {
  auto one = std::make_shared<FrameQueue>(SubscriptionOptions{});
  EXPECT_EQ(FrameSetQueue::Start({one}, {}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FrameSetQueue::Start({one, nullptr}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(FrameSetQueue, HandsOutFramesetsThenTheEndOfACamerasQueue) {
  const SubscriptionOptions keep{QueuePolicy::kDropOldest, 16};
  auto left = std::make_shared<FrameQueue>(keep);
  auto right = std::make_shared<FrameQueue>(keep);
  auto queue = FrameSetQueue::Start({left, right}, {});
  ASSERT_TRUE(queue.ok()) << queue.status();
  for (int i = 0; i < 3; ++i) {
    left->Push(FrameAt(10.0 * i, uint64_t(i)));
    right->Push(FrameAt(10.0 * i + 0.5, uint64_t(i)));
  }
  for (int i = 0; i < 3; ++i) {
    absl::StatusOr<FrameSet> set = (*queue)->Next(absl::Seconds(5));
    ASSERT_TRUE(set.ok()) << set.status();
    EXPECT_EQ(set->frames[0].sequence, uint64_t(i));
    EXPECT_EQ(set->frames[1].sequence, uint64_t(i));
  }
  EXPECT_EQ((*queue)->Next(absl::Milliseconds(50)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  // The right camera is unplugged for good.
  right->Close(absl::UnavailableError("camera disconnected"));
  const absl::Status ended = (*queue)->Next(absl::Seconds(5)).status();
  EXPECT_EQ(ended.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(ended.message(), "camera 1: camera disconnected");
  EXPECT_EQ((*queue)->Stats().framesets, 3u);
}

TEST(FrameSetQueue, GroupsASimulatedRigsCamerasByDeviceTime) {
  const SubscriptionOptions keep{QueuePolicy::kDropOldest, 16};
  std::vector<std::unique_ptr<Grabber>> grabbers;
  std::vector<std::shared_ptr<FrameQueue>> queues;
  for (int camera = 0; camera < 2; ++camera) {
    auto source = sim::OpenSimCamera(
        "sim:rig?camera=" + std::to_string(camera) +
        "&width=320&height=240&fx=240&fy=240&fps=20&motion=jump&noise=0&shot_noise=0");
    ASSERT_TRUE(source.ok()) << source.status();
    auto grabber = Grabber::Start(*std::move(source), {});
    ASSERT_TRUE(grabber.ok()) << grabber.status();
    queues.push_back((*grabber)->Subscribe(keep));
    grabbers.push_back(*std::move(grabber));
  }
  // 20 fps frames 50 ms apart: 10 ms tells one instant from the next.
  auto queue = FrameSetQueue::Start(queues, {.tolerance = absl::Milliseconds(10)});
  ASSERT_TRUE(queue.ok()) << queue.status();
  for (int i = 0; i < 5; ++i) {
    absl::StatusOr<FrameSet> set = (*queue)->Next(absl::Seconds(10));
    ASSERT_TRUE(set.ok()) << set.status();
    EXPECT_EQ(set->frames[0].device_timestamp_ns, set->frames[1].device_timestamp_ns);
    EXPECT_EQ(set->frames[0].sequence, set->frames[1].sequence);
    EXPECT_EQ(set->spread, 0);
  }
}

}  // namespace
}  // namespace iris::drivers
