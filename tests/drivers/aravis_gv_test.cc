// The aravis: backend over the real GigE Vision protocol (GVCP control, GVSP
// stream) on 127.0.0.1, against Aravis's GigE Vision fake camera running in
// this process. One fake per address: CTest runs these one at a time.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "aravis_testing.h"
#include "iris/drivers/aravis/aravis_backend.h"
#include "iris/drivers/aravis/testing/fake_gv_camera.h"
#include "iris/drivers/frame_source.h"
#include "iris/drivers/grabber.h"

namespace iris::drivers::aravis {
namespace {

// A byte pattern that differs between frames almost everywhere, so that a
// packet of another frame (or a hole) shows.
uint8_t PatternByte(uint64_t frame_id, size_t index) {
  const uint32_t mixed = uint32_t(index) * 2654435761u ^ uint32_t(frame_id) * 40503u;
  return uint8_t(mixed >> 13);
}

void FillPattern(const FakeFrameRequest& request) {
  for (size_t i = 0; i < request.pixels.size(); ++i) {
    request.pixels[i] = PatternByte(request.frame_id, i);
  }
}

uint64_t FrameIdOf(uint64_t sequence) { return (sequence - 1) % 65535 + 1; }

// Every byte as the fake wrote it for this frame's id.
bool HasPattern(const Frame& frame) {
  const uint64_t id = FrameIdOf(frame.sequence);
  const size_t row_bytes = size_t(PackedStride(frame.format, frame.width));
  for (int y = 0; y < frame.height; ++y) {
    const uint8_t* row = frame.Row(y);
    for (size_t x = 0; x < row_bytes; ++x) {
      if (row[x] != PatternByte(id, size_t(y) * row_bytes + x)) return false;
    }
  }
  return true;
}

class AravisGv : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<FakeGvCamera>> fake = FakeGvCamera::Create();
    ASSERT_TRUE(fake.ok()) << fake.status();
    fake_ = *std::move(fake);
    fake_->SetImageSource(FillPattern);
  }

  std::unique_ptr<FrameSource> Open(const std::string& query = "") {
    absl::StatusOr<std::unique_ptr<FrameSource>> source =
        testing::OpenWithRetry(fake_->Uri() + query);
    EXPECT_TRUE(source.ok()) << source.status();
    return source.ok() ? *std::move(source) : nullptr;
  }

  std::unique_ptr<FakeGvCamera> fake_;
};

TEST_F(AravisGv, OpensByAddressWithTheFakesIdentity) {
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  EXPECT_EQ(source->Info().uri, "aravis:127.0.0.1");
  EXPECT_EQ(source->Info().backend, "aravis");
  EXPECT_EQ(source->Info().model, "Aravis Fake");
  EXPECT_EQ(source->Info().serial, "GV01");
}

TEST_F(AravisGv, StreamsCompleteFramesInOrderOverLoopback) {
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  const int64_t started_ns = MonotonicNowNs();
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono8, .fps = 100}).ok());
  uint64_t first = 0, last = 0;
  constexpr int kFrames = 100;
  for (int i = 0; i < kFrames; ++i) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_EQ(frame->width, 512);
    ASSERT_EQ(frame->stride, 512);
    ASSERT_TRUE(HasPattern(*frame)) << "frame " << frame->sequence;
    // Host timestamps are on CLOCK_MONOTONIC, taken since Start.
    EXPECT_GE(frame->host_timestamp_ns, started_ns);
    EXPECT_LE(frame->host_timestamp_ns, MonotonicNowNs());
    if (i == 0) first = frame->sequence;
    EXPECT_GT(frame->sequence, last);
    last = frame->sequence;
  }
  // Loopback loses nothing at this rate unless the machine is starved.
  EXPECT_LE(last - first + 1 - kFrames, uint64_t(kFrames / 10));
  std::map<std::string, uint64_t> stats = source->Statistics();
  EXPECT_GE(stats.at("completed_buffers"), uint64_t(kFrames));
  EXPECT_EQ(stats.at("frames_delivered"), uint64_t(kFrames));
  EXPECT_GT(stats.at("n_received_packets"), 0u);
}

// The rate itself is bench/aravis_loopback_bench.cc's.
TEST_F(AravisGv, StreamsIntactFramesAtTheFakesFullRate) {
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono8, .fps = 1000}).ok());
  uint64_t last = 0;
  for (int i = 0; i < 300; ++i) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE(HasPattern(*frame)) << "frame " << frame->sequence;
    if (i > 0) {
      EXPECT_GT(frame->sequence, last);
    }
    last = frame->sequence;
  }
}

TEST_F(AravisGv, WithPacketLossAndNoResendsEveryDeliveredFrameIsCorrectAndTheRestAreCounted) {
  // A camera that does not resend: ~190 packets per 512x512 frame, so 0.2%
  // loss spoils about a third of them. Aravis holds the incomplete frames
  // until they time out, and meanwhile runs short of buffers (underruns): all
  // of it shows as sequence gaps, none as a bad frame.
  fake_.reset();  // one fake per address
  absl::StatusOr<std::unique_ptr<FakeGvCamera>> fake =
      FakeGvCamera::Create({.lost_packet_ratio = 0.002, .resend_packets = false});
  ASSERT_TRUE(fake.ok()) << fake.status();
  fake_ = *std::move(fake);
  fake_->SetImageSource(FillPattern);
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  absl::StatusOr<std::unique_ptr<Grabber>> grabber =
      Grabber::Start(std::move(source), {.stream = {.fps = 100}});
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  std::shared_ptr<FrameQueue> queue =
      (*grabber)->Subscribe({.policy = QueuePolicy::kDropOldest, .capacity = 4});
  int delivered = 0;
  while (delivered < 80) {
    absl::StatusOr<Frame> frame = queue->Next(absl::Seconds(5));
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE(HasPattern(*frame)) << "corrupt frame " << frame->sequence << " handed on";
    ++delivered;
  }
  const GrabberStats stats = (*grabber)->Stats();
  const std::map<std::string, uint64_t>& source_stats = stats.source;
  std::printf(
      "0.2%% GVSP loss, no resends: %llu frames grabbed, %llu missed (sequence gaps); %llu "
      "buffers rejected, %llu underruns, %llu missing packets, %llu resend requests\n",
      static_cast<unsigned long long>(stats.frames_grabbed),
      static_cast<unsigned long long>(stats.frames_missed),
      static_cast<unsigned long long>(source_stats.at("buffers_rejected")),
      static_cast<unsigned long long>(source_stats.at("underruns")),
      static_cast<unsigned long long>(source_stats.at("missing_packets")),
      static_cast<unsigned long long>(source_stats.at("n_resend_requests")));
  EXPECT_GT(source_stats.at("buffers_rejected"), 0u);
  EXPECT_GT(source_stats.at("failures"), 0u);
  EXPECT_GT(source_stats.at("missing_packets"), 0u);
  EXPECT_EQ(source_stats.at("resent_packets"), 0u);
  EXPECT_EQ(fake_->Resends().packets_resent, 0u);
  EXPECT_GT(stats.frames_missed, 0u);
}

// Seconds of the 1% loss run: 10 in the normal suite, 60 in the CTest entry
// aravis_gv_packet_loss_long (label long), which sets IRIS_PACKET_LOSS_SECONDS.
double PacketLossSeconds() {
  const char* seconds = std::getenv("IRIS_PACKET_LOSS_SECONDS");
  return seconds != nullptr ? std::atof(seconds) : 10;
}

TEST_F(AravisGv, WithOnePercentPacketLossResendsSaveAlmostEveryFrameAndEveryLostOneIsCounted) {
  // Every frame id the fake filled and sent (or began to), in order. The fake
  // resends what the receiver asks for, each resent packet lost at 1% too.
  std::mutex mutex;
  std::vector<uint64_t> sent;
  fake_->SetImageSource([&](const FakeFrameRequest& request) {
    FillPattern(request);
    std::lock_guard lock(mutex);
    sent.push_back(request.frame_id);
  });
  fake_->SetLostPacketRatio(0.01);
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono8, .fps = 100}).ok());
  const double seconds = PacketLossSeconds();
  std::vector<uint64_t> delivered;
  uint64_t gaps = 0;  // what the Grabber counts as frames_missed
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(5));
    if (absl::IsDeadlineExceeded(frame.status())) continue;  // a run of spoilt frames
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE(HasPattern(*frame)) << "corrupt frame " << frame->sequence << " handed on";
    if (!delivered.empty()) {
      ASSERT_GT(frame->sequence, delivered.back());
      gaps += frame->sequence - delivered.back() - 1;
    }
    delivered.push_back(frame->sequence);
  }
  const std::map<std::string, uint64_t> stats = source->Statistics();
  source->Stop();
  ASSERT_GE(delivered.size(), 2u);
  // The frames sent from the first delivered to the last: 16-bit ids wrap,
  // but no id repeats within a few minutes at 100 fps.
  uint64_t sent_between = 0;
  {
    std::lock_guard lock(mutex);
    const auto first = std::find(sent.begin(), sent.end(), FrameIdOf(delivered.front()));
    ASSERT_NE(first, sent.end());
    const auto last = std::find(first, sent.end(), FrameIdOf(delivered.back()));
    ASSERT_NE(last, sent.end());
    sent_between = uint64_t(last - first) + 1;
  }
  const uint64_t lost = sent_between - delivered.size();
  const FakeGvCamera::ResendStats resends = fake_->Resends();
  const double delivered_share = double(delivered.size()) / double(sent_between);
  std::printf(
      "1%% GVSP loss for %.0f s: %llu frames sent, %zu delivered bit-exact (%.1f%%), %llu lost, "
      "%llu counted as sequence gaps; receiver: %llu missing packets, %llu resend requests, %llu "
      "resent packets received; fake: %llu requests, %llu packets resent, %llu no longer held; "
      "%llu buffers rejected, %llu underruns\n",
      seconds, static_cast<unsigned long long>(sent_between), delivered.size(),
      100 * delivered_share, static_cast<unsigned long long>(lost),
      static_cast<unsigned long long>(gaps),
      static_cast<unsigned long long>(stats.at("missing_packets")),
      static_cast<unsigned long long>(stats.at("n_resend_requests")),
      static_cast<unsigned long long>(stats.at("resent_packets")),
      static_cast<unsigned long long>(resends.requests),
      static_cast<unsigned long long>(resends.packets_resent),
      static_cast<unsigned long long>(resends.packets_unavailable),
      static_cast<unsigned long long>(stats.at("buffers_rejected")),
      static_cast<unsigned long long>(stats.at("underruns")));
  EXPECT_EQ(gaps, lost) << "every frame sent and not delivered shows as a sequence gap";
  // ~190 packets a frame: some 1.9 lost per frame, nearly all recovered.
  EXPECT_GT(stats.at("resent_packets"), sent_between);
  EXPECT_GT(resends.packets_resent, sent_between);
  EXPECT_GE(resends.packets_resent, stats.at("resent_packets"));
  EXPECT_GE(delivered_share, 0.95);
}

// Resends are the backend's default (packet_resend=1, above); the query key
// turns them off for a camera whose resends misbehave.
TEST_F(AravisGv, WithPacketResendOffTheBackendAsksForNoResendAndCountsTheLosses) {
  fake_->SetLostPacketRatio(0.01);
  std::unique_ptr<FrameSource> source = Open("?packet_resend=0");
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono8, .fps = 100}).ok());
  std::vector<uint64_t> delivered;
  for (int attempt = 0; attempt < 200 && delivered.size() < 5; ++attempt) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(1));
    if (absl::IsDeadlineExceeded(frame.status())) continue;
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE(HasPattern(*frame)) << "corrupt frame " << frame->sequence << " handed on";
    delivered.push_back(frame->sequence);
  }
  const std::map<std::string, uint64_t> stats = source->Statistics();
  source->Stop();
  ASSERT_GE(delivered.size(), 2u);
  EXPECT_EQ(stats.at("n_resend_requests"), 0u);
  EXPECT_EQ(stats.at("resent_packets"), 0u);
  EXPECT_EQ(fake_->Resends().requests, 0u);
  EXPECT_GT(stats.at("missing_packets"), 0u);
  // At 1% loss most frames of ~190 packets lose one: gaps between deliveries.
  EXPECT_GT(delivered.back() - delivered.front() + 1, delivered.size());
}

TEST_F(AravisGv, SoftwareTriggerReleasesOneFrameAtATime) {
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->SetControl(controls::kTriggerMode, 1).ok());
  ASSERT_TRUE(source->Start({.fps = 100}).ok());
  EXPECT_EQ(source->Grab(absl::Milliseconds(300)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(source->SetControl(controls::kTriggerSoftware, 1).ok());
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_TRUE(HasPattern(*frame));
    EXPECT_EQ(source->Grab(absl::Milliseconds(150)).status().code(),
              absl::StatusCode::kDeadlineExceeded);
  }
  ASSERT_TRUE(source->SetControl(controls::kTriggerMode, 0).ok());
  EXPECT_TRUE(source->Grab(absl::Seconds(2)).ok());
}

TEST_F(AravisGv, ControlsReachTheCameraOverGvcp) {
  std::unique_ptr<FrameSource> source = Open();
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->SetControl(controls::kExposureUs, 2500).ok());
  EXPECT_EQ(*source->GetControl(controls::kExposureUs), 2500);
  std::vector<double> exposures;
  fake_->SetImageSource(
      [&exposures](const FakeFrameRequest& request) { exposures.push_back(request.exposure_us); });
  ASSERT_TRUE(source->Start({.width = 256, .height = 128, .fps = 100}).ok());
  absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->width, 256);
  EXPECT_EQ(frame->height, 128);
  source->Stop();
  fake_->SetImageSource(FillPattern);  // the fake's thread is done with `exposures`
  ASSERT_FALSE(exposures.empty());
  EXPECT_EQ(exposures.back(), 2500);
}

TEST_F(AravisGv, SecondOpenOfAControlledCameraIsUnavailableAsInUse) {
  std::unique_ptr<FrameSource> first = Open();
  ASSERT_NE(first, nullptr);
  absl::StatusOr<std::unique_ptr<FrameSource>> second = OpenAravisCamera(fake_->Uri());
  ASSERT_EQ(second.status().code(), absl::StatusCode::kUnavailable) << second.status();
  EXPECT_NE(second.status().message().find("in use"), std::string::npos) << second.status();
}

}  // namespace
}  // namespace iris::drivers::aravis
