#include "iris/drivers/grabber.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_source.h"
#include "test_support.h"

namespace iris::drivers {
namespace {

using SteadyClock = std::chrono::steady_clock;  // the scripted camera's pacing

// What a test tells the fake camera to do, and what it saw. Shared between
// the test and the source the grabber owns; every field is under `mutex`.
struct Script {
  std::mutex mutex;
  std::condition_variable changed;

  // A frame every `period` when positive; otherwise one per Release().
  absl::Duration period = absl::ZeroDuration();
  int released = 0;
  uint64_t max_frames = UINT64_MAX;  // then no more frames come
  uint64_t next_sequence = 0;
  uint64_t skip_next = 0;    // sequence numbers lost before the next frame
  int errors_to_inject = 0;  // the next grabs fail with Internal
  bool always_fail = false;  // every grab fails with Internal
  bool unplugged = false;    // grabs fail with Unavailable
  bool start_fails = false;
  std::shared_ptr<BufferPool> pool;  // frames' buffers come from here when set

  std::map<std::string, double, std::less<>> controls = {{"exposure_us", 1000}, {"gain_db", 0}};
  std::vector<std::string> controls_log;  // "name=value", each SetControl accepted
  std::string refused_control;            // SetControl of this one fails
  int starts = 0;
  int stops = 0;
  int destroyed = 0;
  uint64_t frames_made = 0;
  size_t max_outstanding = 0;  // of `pool`, sampled as each frame is made
  bool in_grab = false;
  int sets_during_grab = 0;
  std::thread::id grab_thread;
  std::thread::id stop_thread;

  template <typename F>
  void Update(F&& change) {
    std::lock_guard lock(mutex);
    change(*this);
    changed.notify_all();
  }
  void Release(int frames) {
    Update([frames](Script& s) { s.released += frames; });
  }
  template <typename F>
  auto Read(F&& read) {
    std::lock_guard lock(mutex);
    return read(*this);
  }
};

// A scripted camera of 8x4 Mono8 frames whose pixels hold the sequence number.
class ScriptedSource : public FrameSource {
 public:
  explicit ScriptedSource(std::shared_ptr<Script> script) : script_(std::move(script)) {
    info_.uri = "fake:scripted";
    info_.backend = "fake";
    info_.formats = {{PixelFormat::kMono8, 8, 4, 1000}};
  }
  ~ScriptedSource() override {
    Stop();
    script_->Update([](Script& s) { ++s.destroyed; });
  }

  const CameraInfo& Info() const override { return info_; }

  absl::Status Start(const StreamConfig& config) override {
    std::lock_guard lock(script_->mutex);
    ++script_->starts;
    if (script_->start_fails) return absl::FailedPreconditionError("the camera is busy");
    config_ = config;
    started_ = true;
    next_due_ = SteadyClock::now();
    return absl::OkStatus();
  }
  StreamConfig ActiveConfig() const override { return config_; }

  absl::StatusOr<Frame> Grab(absl::Duration timeout) override {
    std::unique_lock lock(script_->mutex);
    Script& s = *script_;
    if (!started_) return absl::FailedPreconditionError("not started");
    s.grab_thread = std::this_thread::get_id();
    s.in_grab = true;
    const auto deadline = SteadyClock::now() + absl::ToChronoNanoseconds(timeout);
    const auto event = [&s] {
      return s.unplugged || s.always_fail || s.errors_to_inject > 0 ||
             (s.period <= absl::ZeroDuration() && s.released > 0 && s.frames_made < s.max_frames);
    };
    bool frame_due = false;
    if (s.period > absl::ZeroDuration() && s.frames_made < s.max_frames && next_due_ <= deadline) {
      frame_due = !s.changed.wait_until(lock, next_due_, event);
    } else {
      s.changed.wait_until(lock, deadline, event);
    }
    s.in_grab = false;
    if (s.unplugged) return absl::UnavailableError("the camera was unplugged");
    if (s.always_fail) return absl::InternalError("the camera is broken");
    if (s.errors_to_inject > 0) {
      --s.errors_to_inject;
      return absl::InternalError("injected error");
    }
    if (s.period > absl::ZeroDuration()) {
      if (!frame_due) return absl::DeadlineExceededError("no frame");
      const auto period = absl::ToChronoNanoseconds(s.period);
      next_due_ =
          std::max(next_due_ + period, SteadyClock::now() - period);  // no bursts after a lag
    } else {
      if (!event()) return absl::DeadlineExceededError("no frame");
      --s.released;
    }
    return MakeFrame(s);
  }

  void Stop() override {
    std::lock_guard lock(script_->mutex);
    if (!started_) return;
    started_ = false;
    ++script_->stops;
    script_->stop_thread = std::this_thread::get_id();
  }

  std::vector<ControlInfo> Controls() const override {
    return {{"exposure_us", 10, 100000, 1, 1000, "us"}, {"gain_db", 0, 24, 0, 0, "dB"}};
  }
  absl::StatusOr<double> GetControl(std::string_view name) const override {
    std::lock_guard lock(script_->mutex);
    auto it = script_->controls.find(name);
    if (it == script_->controls.end()) return UnknownControlError(name, Controls());
    return it->second;
  }
  absl::Status SetControl(std::string_view name, double value) override {
    const std::vector<ControlInfo> all = Controls();
    auto info = std::find_if(all.begin(), all.end(),
                             [name](const ControlInfo& c) { return c.name == name; });
    if (info == all.end()) return UnknownControlError(name, all);
    if (absl::Status status = CheckControlRange(*info, value); !status.ok()) return status;
    std::lock_guard lock(script_->mutex);
    if (name == script_->refused_control) {
      return absl::FailedPreconditionError("the camera is in trigger mode");
    }
    script_->controls[std::string(name)] = value;
    script_->controls_log.push_back(fmt::format("{}={}", name, value));
    if (script_->in_grab) ++script_->sets_during_grab;
    return absl::OkStatus();
  }

 private:
  absl::StatusOr<Frame> MakeFrame(Script& s) {
    const uint64_t sequence = s.next_sequence + s.skip_next;
    s.skip_next = 0;
    s.next_sequence = sequence + 1;
    const std::vector<uint8_t> pixels(8 * 4, uint8_t(sequence));
    auto frame = Frame::FromBytes(8, 4, PixelFormat::kMono8, pixels, 0, s.pool.get());
    if (!frame.ok()) return frame.status();
    if (s.pool) s.max_outstanding = std::max(s.max_outstanding, s.pool->OutstandingBuffers());
    frame->sequence = sequence;
    frame->device_timestamp_ns = int64_t(sequence) * 1000;
    ++s.frames_made;
    s.changed.notify_all();
    return frame;
  }

  const std::shared_ptr<Script> script_;
  CameraInfo info_;
  StreamConfig config_;
  bool started_ = false;
  SteadyClock::time_point next_due_;
};

using test_support::Eventually;

GrabberOptions FastOptions() {
  GrabberOptions options;
  options.grab_timeout = absl::Milliseconds(20);
  options.reconnect_interval = absl::Milliseconds(10);
  return options;
}

std::unique_ptr<Grabber> StartGrabber(const std::shared_ptr<Script>& script,
                                      GrabberOptions options = FastOptions()) {
  auto grabber = Grabber::Start(std::make_unique<ScriptedSource>(script), std::move(options));
  EXPECT_TRUE(grabber.ok()) << grabber.status();
  return grabber.ok() ? std::move(*grabber) : nullptr;
}

std::shared_ptr<Script> PacedScript(absl::Duration period) {
  auto script = std::make_shared<Script>();
  script->period = period;
  return script;
}

uint64_t Grabbed(const Grabber& grabber) { return grabber.Stats().frames_grabbed; }

// Frames pushed into `queue` so far: delivered, dropped or waiting. (A frame
// is counted as grabbed a moment before it is published.)
uint64_t Pushed(const FrameQueue& queue) {
  return queue.delivered() + queue.dropped() + queue.size();
}

// Reads frames until the queue closes; returns why it closed.
absl::Status DrainUntilClosed(FrameQueue& queue, absl::Duration timeout = absl::Seconds(10)) {
  const absl::Time deadline = absl::Now() + timeout;
  while (absl::Now() < deadline) {
    auto frame = queue.Next(absl::Milliseconds(50));
    if (!frame.ok() && !absl::IsDeadlineExceeded(frame.status())) return frame.status();
  }
  return absl::DeadlineExceededError("the queue never closed");
}

const SubscriptionOptions kLatest = {QueuePolicy::kLatestFrame};
SubscriptionOptions DropOldest(size_t capacity) { return {QueuePolicy::kDropOldest, capacity}; }

TEST(FrameQueue, LatestFrameKeepsOnlyTheNewest) {
  FrameQueue queue(kLatest);
  for (uint64_t i = 0; i < 3; ++i) queue.Push(Frame{.sequence = i});
  EXPECT_EQ(queue.size(), 1u);
  auto frame = queue.Next(absl::ZeroDuration());
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->sequence, 2u);
  EXPECT_EQ(queue.dropped(), 2u);
  EXPECT_EQ(queue.delivered(), 1u);
}

TEST(FrameQueue, DropOldestKeepsTheNewestUpToCapacity) {
  FrameQueue queue(DropOldest(2));
  for (uint64_t i = 0; i < 5; ++i) queue.Push(Frame{.sequence = i});
  EXPECT_EQ(queue.size(), 2u);
  EXPECT_EQ(queue.dropped(), 3u);
  EXPECT_EQ(queue.Next(absl::ZeroDuration())->sequence, 3u);
  EXPECT_EQ(queue.Next(absl::ZeroDuration())->sequence, 4u);
}

TEST(FrameQueue, CountsDropsWithTheFrameTheyPreceded) {
  FrameQueue queue(kLatest);
  for (uint64_t i = 0; i < 3; ++i) queue.Push(Frame{.sequence = i});
  uint64_t dropped_so_far = 0;
  ASSERT_EQ(queue.Next(absl::ZeroDuration(), &dropped_so_far)->sequence, 2u);
  EXPECT_EQ(dropped_so_far, 2u);  // 0 and 1, both older than 2
  // Frames lost after 2 was taken (while its reader was busy with it) are
  // counted with the next frame, not with 2.
  for (uint64_t i = 3; i < 7; ++i) queue.Push(Frame{.sequence = i});
  EXPECT_EQ(queue.dropped(), 5u);
  ASSERT_EQ(queue.Next(absl::ZeroDuration(), &dropped_so_far)->sequence, 6u);
  EXPECT_EQ(dropped_so_far, 5u);  // 3 more: 3, 4 and 5
}

TEST(FrameQueue, NextTimesOutWithDeadlineExceeded) {
  FrameQueue queue(kLatest);
  const absl::Time start = absl::Now();
  auto frame = queue.Next(absl::Milliseconds(30));
  EXPECT_EQ(frame.status().code(), absl::StatusCode::kDeadlineExceeded);
  // A lower bound only: load can lengthen the wait, never shorten it.
  EXPECT_GE(absl::Now() - start, absl::Milliseconds(25));
}

TEST(FrameQueue, NextWakesWhenAFrameArrives) {
  FrameQueue queue(kLatest);
  std::thread producer([&queue] {
    absl::SleepFor(absl::Milliseconds(20));
    queue.Push(Frame{.sequence = 7});
  });
  auto frame = queue.Next(absl::Seconds(10));
  producer.join();
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->sequence, 7u);
}

TEST(FrameQueue, ClosedQueueGivesRemainingFramesThenTheReason) {
  FrameQueue queue(DropOldest(4));
  queue.Push(Frame{.sequence = 1});
  queue.Push(Frame{.sequence = 2});
  queue.Close(absl::UnavailableError("camera gone"));
  queue.Push(Frame{.sequence = 3});              // ignored once closed
  queue.Close(absl::CancelledError("stopped"));  // the first reason stays
  EXPECT_EQ(queue.Next(absl::ZeroDuration())->sequence, 1u);
  EXPECT_EQ(queue.Next(absl::ZeroDuration())->sequence, 2u);
  for (int i = 0; i < 2; ++i) {
    auto frame = queue.Next(absl::Seconds(10));
    EXPECT_EQ(frame.status(), absl::UnavailableError("camera gone"));
  }
}

TEST(FrameQueue, CloseWakesAWaitingConsumer) {
  FrameQueue queue(kLatest);
  std::thread closer([&queue] {
    absl::SleepFor(absl::Milliseconds(20));
    queue.Close(absl::OkStatus());
  });
  auto frame = queue.Next(absl::Seconds(10));
  closer.join();
  EXPECT_EQ(frame.status().code(), absl::StatusCode::kCancelled);
}

TEST(Grabber, ReturnsTheSourcesStartError) {
  auto script = std::make_shared<Script>();
  script->start_fails = true;
  auto grabber = Grabber::Start(std::make_unique<ScriptedSource>(script), FastOptions());
  EXPECT_EQ(grabber.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(grabber.status().message().find("fake:scripted"), absl::string_view::npos)
      << grabber.status();
}

TEST(Grabber, RejectsNullSourceAndNonPositiveTimeout) {
  EXPECT_EQ(Grabber::Start(nullptr, FastOptions()).status().code(),
            absl::StatusCode::kInvalidArgument);
  GrabberOptions options = FastOptions();
  options.grab_timeout = absl::ZeroDuration();
  auto script = std::make_shared<Script>();
  EXPECT_EQ(Grabber::Start(std::make_unique<ScriptedSource>(script), options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Grabber, LatestFrameQueueHoldsOnlyTheNewestFrame) {
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(kLatest);
  script->Release(5);
  ASSERT_TRUE(Eventually([&] { return Pushed(*queue) == 5; }));
  EXPECT_EQ(queue->size(), 1u);
  auto frame = queue->Next(absl::Seconds(10));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->sequence, 4u);
  EXPECT_EQ(frame->Row(0)[0], 4);
  EXPECT_EQ(queue->dropped(), 4u);
  EXPECT_EQ(queue->Next(absl::Milliseconds(10)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
}

TEST(Grabber, SlowLatestFrameConsumerGetsOnlyFreshFrames) {
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(kLatest);
  for (uint64_t round = 1; round <= 8; ++round) {
    script->Release(3);  // three frames come while the consumer is busy
    ASSERT_TRUE(Eventually([&] { return Pushed(*queue) == 3 * round; }));
    EXPECT_EQ(queue->size(), 1u);
    auto frame = queue->Next(absl::Seconds(10));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(frame->sequence, 3 * round - 1) << "the newest frame";
  }
  EXPECT_EQ(queue->delivered(), 8u);
  EXPECT_EQ(queue->dropped(), 16u);
}

TEST(Grabber, DropOldestQueueNeverExceedsCapacityAndCountsDrops) {
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(DropOldest(3));
  script->Release(10);
  ASSERT_TRUE(Eventually([&] { return Pushed(*queue) == 10; }));
  EXPECT_EQ(queue->size(), 3u);
  EXPECT_EQ(queue->dropped(), 7u);
  for (uint64_t expected : {7u, 8u, 9u}) {
    auto frame = queue->Next(absl::Seconds(10));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(frame->sequence, expected);
  }
  EXPECT_EQ(queue->Next(absl::Milliseconds(10)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
}

// Reads `count` frames on its own thread, sleeping `pause` after each.
class Consumer {
 public:
  Consumer(std::shared_ptr<FrameQueue> queue, uint64_t last_sequence,
           absl::Duration pause = absl::ZeroDuration())
      : queue_(std::move(queue)), thread_([this, last_sequence, pause] {
          while (true) {
            auto frame = queue_->Next(absl::Seconds(10));
            if (!frame.ok()) return;
            sequences_.push_back(frame->sequence);
            if (frame->sequence >= last_sequence) return;
            absl::SleepFor(pause);
          }
        }) {}
  ~Consumer() { Join(); }
  void Join() {
    if (thread_.joinable()) thread_.join();
  }
  const std::vector<uint64_t>& sequences() const { return sequences_; }  // after Join()
  const FrameQueue& queue() const { return *queue_; }

 private:
  std::shared_ptr<FrameQueue> queue_;
  std::vector<uint64_t> sequences_;
  std::thread thread_;
};

TEST(Grabber, EveryFastConsumerGetsEveryFrame) {
  constexpr uint64_t kFrames = 150;
  auto script = PacedScript(absl::Milliseconds(2));
  script->max_frames = 0;  // no frames until every consumer is subscribed
  auto grabber = StartGrabber(script);
  std::vector<std::unique_ptr<Consumer>> consumers;
  for (int i = 0; i < 3; ++i)
    consumers.push_back(
        std::make_unique<Consumer>(grabber->Subscribe(DropOldest(64)), kFrames - 1));
  script->Update([](Script& s) { s.max_frames = kFrames; });
  std::vector<uint64_t> all(kFrames);
  for (uint64_t i = 0; i < kFrames; ++i) all[i] = i;
  for (auto& consumer : consumers) {
    consumer->Join();
    EXPECT_EQ(consumer->sequences(), all);
    EXPECT_EQ(consumer->queue().dropped(), 0u);
  }
}

TEST(Grabber, ABusyConsumerDoesNotHoldUpAFastOne) {
  constexpr uint64_t kFrames = 200;
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  Consumer fast(grabber->Subscribe(DropOldest(kFrames)), kFrames - 1);
  auto busy = grabber->Subscribe(kLatest);
  auto never_read = grabber->Subscribe(DropOldest(4));
  script->Release(1);
  // The busy consumer takes frame 0 and reads nothing more until the fast
  // one has every frame: a grabber that waited for it would never get there.
  auto held = busy->Next(absl::Seconds(10));
  ASSERT_TRUE(held.ok()) << held.status();
  EXPECT_EQ(held->sequence, 0u);
  script->Release(int(kFrames) - 1);
  fast.Join();
  std::vector<uint64_t> all(kFrames);
  for (uint64_t i = 0; i < kFrames; ++i) all[i] = i;
  EXPECT_EQ(fast.sequences(), all);
  EXPECT_EQ(fast.queue().dropped(), 0u);
  ASSERT_TRUE(
      Eventually([&] { return Pushed(*busy) == kFrames && Pushed(*never_read) == kFrames; }));
  EXPECT_EQ(busy->Next(absl::ZeroDuration())->sequence, kFrames - 1);
  EXPECT_EQ(busy->dropped(), kFrames - 2);
  EXPECT_EQ(never_read->size(), 4u);
  EXPECT_EQ(never_read->dropped(), kFrames - 4);
}

TEST(Grabber, ConsumerThatNeverReadsKeepsMemoryBounded) {
  constexpr size_t kCapacity = 4;
  constexpr uint64_t kFrames = 400;
  auto script = std::make_shared<Script>();
  script->pool = BufferPool::Create();
  auto grabber = StartGrabber(script);
  auto stalled = grabber->Subscribe(DropOldest(kCapacity));
  auto stalled_latest = grabber->Subscribe(kLatest);
  script->Release(int(kFrames));
  ASSERT_TRUE(Eventually([&] { return Pushed(*stalled) == kFrames; }));
  // The queue's frames (the latest-frame queue shares one of them), the one
  // the grabber is publishing and the one being made.
  EXPECT_LE(script->Read([](Script& s) { return s.max_outstanding; }), kCapacity + 2);
  EXPECT_LE(script->pool->OutstandingBuffers(), kCapacity + 2);
  EXPECT_EQ(stalled->dropped(), kFrames - kCapacity);
  grabber->Stop();
  stalled.reset();
  stalled_latest.reset();
  grabber.reset();
  EXPECT_EQ(script->pool->OutstandingBuffers(), 0u);
}

TEST(Grabber, CountsSequenceGapsAsMissedFrames) {
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(DropOldest(16));
  script->Release(3);  // 0 1 2
  ASSERT_TRUE(
      Eventually([&] { return script->Read([](Script& s) { return s.frames_made; }) == 3; }));
  script->Update([](Script& s) {
    s.skip_next = 2;  // 5 6
    s.released = 2;
  });
  ASSERT_TRUE(
      Eventually([&] { return script->Read([](Script& s) { return s.frames_made; }) == 5; }));
  script->Update([](Script& s) {
    s.skip_next = 10;  // 17
    s.released = 1;
  });
  ASSERT_TRUE(Eventually([&] { return Pushed(*queue) == 6; }));
  const GrabberStats stats = grabber->Stats();
  EXPECT_EQ(stats.frames_missed, 12u);
  EXPECT_EQ(stats.frames_grabbed, 6u);
  std::vector<uint64_t> sequences;
  while (queue->size() > 0) sequences.push_back(queue->Next(absl::ZeroDuration())->sequence);
  EXPECT_EQ(sequences, (std::vector<uint64_t>{0, 1, 2, 5, 6, 17}));
}

TEST(Grabber, OtherGrabErrorsAreCountedAndStreamingGoesOn) {
  auto script = std::make_shared<Script>();
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(DropOldest(16));
  script->Update([](Script& s) {
    s.errors_to_inject = 5;
    s.released = 3;  // after the errors
  });
  ASSERT_TRUE(Eventually([&] { return Pushed(*queue) == 3; }));
  EXPECT_EQ(grabber->Stats().grab_errors, 5u);
  EXPECT_TRUE(grabber->Stats().connected);
  EXPECT_EQ(queue->size(), 3u);
}

GrabberOptions OnClock(std::shared_ptr<Clock> clock, GrabberOptions options = FastOptions()) {
  options.clock = std::move(clock);
  return options;
}

TEST(Grabber, BacksOffFromABrokenSourceOnItsClock) {
  auto script = std::make_shared<Script>();
  script->always_fail = true;
  auto clock = std::make_shared<ManualClock>();
  auto grabber = StartGrabber(script, OnClock(clock));
  auto queue = grabber->Subscribe();
  // One failed grab, then a pause on the clock: a broken source cannot spin
  // the thread, which fails once per 10 ms pause.
  ASSERT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  EXPECT_EQ(grabber->Stats().grab_errors, 1u);
  for (uint64_t errors = 2; errors <= 4; ++errors) {
    clock->Advance(absl::Milliseconds(10));
    ASSERT_TRUE(Eventually(
        [&] { return grabber->Stats().grab_errors == errors && clock->Sleepers() == 1; }));
  }
  script->Update([](Script& s) {
    s.always_fail = false;
    s.released = 1;
  });
  clock->Advance(absl::Milliseconds(10));
  EXPECT_TRUE(queue->Next(absl::Seconds(10)).ok());
  EXPECT_EQ(grabber->Stats().grab_errors, 4u);
}

TEST(Grabber, LostCameraWithoutReopenClosesQueuesWithUnavailable) {
  auto script = PacedScript(absl::Milliseconds(2));
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(DropOldest(8));
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 5; }));
  script->Update([](Script& s) { s.unplugged = true; });
  const absl::Status closed = DrainUntilClosed(*queue);
  EXPECT_EQ(closed.code(), absl::StatusCode::kUnavailable) << closed;
  EXPECT_NE(closed.message().find("unplugged"), absl::string_view::npos) << closed;
  EXPECT_FALSE(grabber->Stats().connected);
  // Late subscribers and control calls learn it too.
  EXPECT_EQ(grabber->Subscribe()->Next(absl::Seconds(10)).status().code(),
            absl::StatusCode::kUnavailable);
  EXPECT_EQ(grabber->GetControl("exposure_us").status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(grabber->SetControl("exposure_us", 100).code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(grabber->Controls().empty());
  EXPECT_TRUE(Eventually([&] { return script->Read([](Script& s) { return s.destroyed; }) == 1; }));
  EXPECT_EQ(script->Read([](Script& s) { return s.stops; }), 1);
  // Stopping afterwards keeps the reason.
  grabber->Stop();
  EXPECT_EQ(queue->Next(absl::ZeroDuration()).status().code(), absl::StatusCode::kUnavailable);
}

// A reopen function that fails while the script is unplugged, counting
// its calls.
std::function<absl::StatusOr<std::unique_ptr<FrameSource>>()> ReopenUnlessUnplugged(
    std::shared_ptr<Script> script, std::atomic<int>* attempts) {
  return [script, attempts]() -> absl::StatusOr<std::unique_ptr<FrameSource>> {
    ++*attempts;
    if (script->Read([](Script& s) { return s.unplugged; }))
      return absl::UnavailableError("still unplugged");
    return std::make_unique<ScriptedSource>(script);
  };
}

TEST(Grabber, LostCameraWithReopenReconnectsAndFramesResume) {
  auto script = PacedScript(absl::Milliseconds(2));
  std::atomic<int> open_attempts{0};
  GrabberOptions options = FastOptions();
  options.reopen = ReopenUnlessUnplugged(script, &open_attempts);
  auto grabber = StartGrabber(script, options);
  auto queue = grabber->Subscribe(DropOldest(16));
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 5; }));
  script->Update([](Script& s) { s.unplugged = true; });
  ASSERT_TRUE(Eventually([&] { return !grabber->Stats().connected; }));
  ASSERT_TRUE(Eventually([&] { return open_attempts >= 3; }));  // it keeps trying
  EXPECT_EQ(grabber->SetControl("gain_db", 3).code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(grabber->Stats().reconnects, 0u);

  script->Update([](Script& s) { s.unplugged = false; });
  ASSERT_TRUE(Eventually([&] { return grabber->Stats().connected; }));
  const uint64_t first_new = script->Read([](Script& s) { return s.next_sequence; });
  // Frames from the reopened camera reach the same queue, which never closed.
  bool resumed = false;
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (!resumed && absl::Now() < deadline) {
    auto frame = queue->Next(absl::Milliseconds(100));
    if (!frame.ok()) {
      ASSERT_TRUE(absl::IsDeadlineExceeded(frame.status())) << frame.status();
      continue;
    }
    resumed = frame->sequence >= first_new;
  }
  EXPECT_TRUE(resumed);
  const GrabberStats stats = grabber->Stats();
  EXPECT_EQ(stats.reconnects, 1u);
  EXPECT_TRUE(stats.connected);
  EXPECT_EQ(script->Read([](Script& s) { return s.starts; }), 2);
  EXPECT_TRUE(grabber->SetControl("gain_db", 3).ok());
}

TEST(Grabber, AReopenedCameraGetsTheControlsSetBeforeInTheOrderLastSet) {
  auto script = PacedScript(absl::Milliseconds(2));
  std::atomic<int> open_attempts{0};
  GrabberOptions options = FastOptions();
  options.reopen = ReopenUnlessUnplugged(script, &open_attempts);
  auto grabber = StartGrabber(script, options);
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 1; }));
  ASSERT_TRUE(grabber->SetControl("exposure_us", 5000).ok());
  ASSERT_TRUE(grabber->SetControl("gain_db", 12).ok());
  ASSERT_TRUE(grabber->SetControl("exposure_us", 7000).ok());
  EXPECT_FALSE(grabber->SetControl("gain_db", 99).ok());  // refused: not remembered
  // Unplugged, the camera forgets: it comes back with its defaults.
  script->Update([](Script& s) {
    s.unplugged = true;
    s.controls = {{"exposure_us", 1000}, {"gain_db", 0}};
    s.controls_log.clear();
  });
  ASSERT_TRUE(Eventually([&] { return !grabber->Stats().connected; }));
  script->Update([](Script& s) { s.unplugged = false; });
  ASSERT_TRUE(Eventually([&] { return grabber->Stats().connected; }));
  EXPECT_EQ(script->Read([](Script& s) { return s.controls_log; }),
            (std::vector<std::string>{"gain_db=12", "exposure_us=7000"}));
  EXPECT_EQ(*grabber->GetControl("gain_db"), 12);
  EXPECT_EQ(*grabber->GetControl("exposure_us"), 7000);
  EXPECT_TRUE(grabber->Stats().controls_not_restored.empty());
}

TEST(Grabber, AControlTheReopenedCameraRefusesIsReportedAndTheRestAreSet) {
  auto script = PacedScript(absl::Milliseconds(2));
  std::atomic<int> open_attempts{0};
  GrabberOptions options = FastOptions();
  options.reopen = ReopenUnlessUnplugged(script, &open_attempts);
  auto grabber = StartGrabber(script, options);
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 1; }));
  ASSERT_TRUE(grabber->SetControl("gain_db", 12).ok());
  ASSERT_TRUE(grabber->SetControl("exposure_us", 5000).ok());
  script->Update([](Script& s) {
    s.unplugged = true;
    s.controls = {{"exposure_us", 1000}, {"gain_db", 0}};
    s.refused_control = "gain_db";
  });
  ASSERT_TRUE(Eventually([&] { return !grabber->Stats().connected; }));
  script->Update([](Script& s) { s.unplugged = false; });
  ASSERT_TRUE(Eventually([&] { return grabber->Stats().connected; }));
  EXPECT_EQ(*grabber->GetControl("exposure_us"), 5000);
  EXPECT_EQ(*grabber->GetControl("gain_db"), 0);
  EXPECT_EQ(grabber->Stats().controls_not_restored,
            std::vector<std::string>{"gain_db = 12: the camera is in trigger mode"});
}

TEST(Grabber, RetriesTheReopenEveryReconnectIntervalOnItsClock) {
  auto script = std::make_shared<Script>();
  auto clock = std::make_shared<ManualClock>();
  std::atomic<int> open_attempts{0};
  GrabberOptions options = OnClock(clock);
  options.reconnect_interval = absl::Milliseconds(500);
  options.reopen = ReopenUnlessUnplugged(script, &open_attempts);
  auto grabber = StartGrabber(script, options);
  auto queue = grabber->Subscribe(DropOldest(8));
  script->Update([](Script& s) { s.unplugged = true; });
  ASSERT_TRUE(Eventually([&] { return !grabber->Stats().connected && clock->Sleepers() == 1; }));
  EXPECT_EQ(open_attempts, 0) << "the first try waits one interval";
  for (int attempts = 1; attempts <= 3; ++attempts) {
    clock->Advance(absl::Milliseconds(500));
    ASSERT_TRUE(Eventually([&] { return open_attempts == attempts && clock->Sleepers() == 1; }));
  }
  script->Update([](Script& s) { s.unplugged = false; });
  clock->Advance(absl::Milliseconds(499));
  EXPECT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  clock->Advance(absl::Milliseconds(1));
  ASSERT_TRUE(Eventually([&] { return grabber->Stats().connected; }));
  EXPECT_EQ(open_attempts, 4);
  EXPECT_EQ(grabber->Stats().reconnects, 1u);
  script->Release(1);
  EXPECT_TRUE(queue->Next(absl::Seconds(10)).ok());
}

TEST(Grabber, StopWhileReconnectingClosesQueuesWithUnavailable) {
  auto script = PacedScript(absl::Milliseconds(2));
  GrabberOptions options = FastOptions();
  options.reopen = []() -> absl::StatusOr<std::unique_ptr<FrameSource>> {
    return absl::UnavailableError("still unplugged");
  };
  auto grabber = StartGrabber(script, options);
  auto queue = grabber->Subscribe();
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 1; }));
  script->Update([](Script& s) { s.unplugged = true; });
  ASSERT_TRUE(Eventually([&] { return !grabber->Stats().connected; }));
  grabber->Stop();
  EXPECT_EQ(DrainUntilClosed(*queue).code(), absl::StatusCode::kUnavailable);
}

TEST(Grabber, StopIsIdempotentAndClosesQueuesWithCancelled) {
  auto script = PacedScript(absl::Milliseconds(2));
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe(DropOldest(8));
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) >= 3; }));
  std::thread other([&] { grabber->Stop(); });
  grabber->Stop();
  other.join();
  grabber->Stop();
  EXPECT_EQ(DrainUntilClosed(*queue).code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(grabber->Subscribe()->Next(absl::Seconds(10)).status().code(),
            absl::StatusCode::kCancelled);
  EXPECT_FALSE(grabber->Stats().connected);
  const uint64_t grabbed = Grabbed(*grabber);
  absl::SleepFor(absl::Milliseconds(20));
  EXPECT_EQ(Grabbed(*grabber), grabbed);
  script->Read([](Script& s) {
    EXPECT_EQ(s.stops, 1);
    // Stop ran on the thread that grabbed, as FrameSource asks.
    EXPECT_EQ(s.stop_thread, s.grab_thread);
    return 0;
  });
  grabber.reset();
  EXPECT_EQ(script->Read([](Script& s) { return s.destroyed; }), 1);
}

TEST(Grabber, DroppedSubscriberIsPruned) {
  auto script = PacedScript(absl::Milliseconds(2));
  auto grabber = StartGrabber(script);
  auto kept = grabber->Subscribe(DropOldest(8));
  auto dropped = grabber->Subscribe(DropOldest(8));
  EXPECT_EQ(grabber->SubscriberCount(), 2u);
  std::weak_ptr<FrameQueue> weak = dropped;
  dropped.reset();
  // The grabber holds no strong reference: the queue and its frames go.
  EXPECT_TRUE(Eventually([&] { return weak.expired(); }));
  EXPECT_TRUE(Eventually([&] { return grabber->SubscriberCount() == 1; }));
  EXPECT_TRUE(kept->Next(absl::Seconds(10)).ok());
}

TEST(Grabber, SetControlWhileStreamingReachesTheSource) {
  auto script = PacedScript(absl::Milliseconds(20));  // Grab mostly waits
  auto grabber = StartGrabber(script);
  auto queue = grabber->Subscribe();
  ASSERT_TRUE(queue->Next(absl::Seconds(10)).ok());
  const std::vector<ControlInfo> controls = grabber->Controls();
  ASSERT_EQ(controls.size(), 2u);
  EXPECT_EQ(controls[0].name, "exposure_us");
  for (int i = 1; i <= 50; ++i) {
    ASSERT_TRUE(grabber->SetControl("exposure_us", 100 * i).ok());
    absl::SleepFor(absl::Milliseconds(1));
  }
  EXPECT_EQ(script->Read([](Script& s) { return s.controls["exposure_us"]; }), 5000);
  auto exposure = grabber->GetControl("exposure_us");
  ASSERT_TRUE(exposure.ok()) << exposure.status();
  EXPECT_EQ(*exposure, 5000);
  EXPECT_GT(script->Read([](Script& s) { return s.sets_during_grab; }), 0);
  EXPECT_EQ(grabber->SetControl("exposure_us", 1e9).code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(grabber->SetControl("zoom", 1).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(grabber->GetControl("zoom").status().code(), absl::StatusCode::kNotFound);
  // Still streaming.
  EXPECT_TRUE(queue->Next(absl::Seconds(10)).ok());
}

TEST(Grabber, EstimatesFramesPerSecondOverTheLastSecondOfItsClock) {
  auto script = std::make_shared<Script>();
  auto clock = std::make_shared<ManualClock>();
  auto grabber = StartGrabber(script, OnClock(clock));
  for (uint64_t n = 1; n <= 40; ++n) {  // a frame every 10 ms
    if (n > 1) clock->Advance(absl::Milliseconds(10));
    script->Release(1);
    ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) == n; }));
  }
  EXPECT_DOUBLE_EQ(grabber->Stats().fps, 100);
  // 0.8 s on, only the 21 frames from 190 ms on are in the last second.
  clock->Advance(absl::Milliseconds(800));
  EXPECT_DOUBLE_EQ(grabber->Stats().fps, 100);
  clock->Advance(absl::Seconds(1));
  EXPECT_EQ(grabber->Stats().fps, 0) << "no frames lately";
  EXPECT_EQ(grabber->Info().uri, "fake:scripted");
}

TEST(Grabber, TellsTheAgeOfTheLastFrameOnItsClock) {
  auto script = std::make_shared<Script>();
  auto clock = std::make_shared<ManualClock>();
  auto grabber = StartGrabber(script, OnClock(clock));
  EXPECT_EQ(grabber->Stats().last_frame_age, std::nullopt) << "no frame yet";
  script->Release(1);
  ASSERT_TRUE(Eventually([&] { return Grabbed(*grabber) == 1; }));
  EXPECT_EQ(grabber->Stats().last_frame_age, absl::ZeroDuration());
  clock->Advance(absl::Milliseconds(250));
  EXPECT_EQ(grabber->Stats().last_frame_age, absl::Milliseconds(250));
}

}  // namespace
}  // namespace iris::drivers
