// The aravis: backend against Aravis's in-process fake camera ("Fake"
// interface, device Fake_1): no network, the same GenICam features as the
// GigE Vision fake.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "iris/drivers/aravis/aravis_backend.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame_source.h"
#include "iris/drivers/grabber.h"

namespace iris::drivers::aravis {
namespace {

constexpr char kFakeUri[] = "aravis:Fake_1";

std::unique_ptr<FrameSource> OpenFake(const std::string& uri = kFakeUri) {
  absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenAravisCamera(uri);
  EXPECT_TRUE(source.ok()) << source.status();
  return source.ok() ? *std::move(source) : nullptr;
}

// The fake's 16-bit frame id of a frame, from its unwrapped sequence (the
// first frame's sequence is its id; ids 1..65535 repeat).
uint64_t FrameIdOf(uint64_t sequence) { return (sequence - 1) % 65535 + 1; }

// Aravis's diagonal ramp at ExposureTimeAbs 10 ms and GainRaw 0.
uint8_t RampPixel(uint64_t frame_id, int x, int y) {
  return uint8_t((uint64_t(x) + frame_id + uint64_t(y)) % 255);
}

TEST(AravisFake, EnumerationListsTheFakeCameraWithItsFormats) {
  std::unique_ptr<CameraBackend> backend = MakeAravisBackend({.fake_interface = true});
  absl::StatusOr<std::vector<CameraInfo>> cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  auto fake = std::find_if(cameras->begin(), cameras->end(),
                           [](const CameraInfo& c) { return c.uri == kFakeUri; });
  ASSERT_NE(fake, cameras->end());
  EXPECT_EQ(fake->backend, "aravis");
  EXPECT_EQ(fake->model, "Aravis Fake");
  EXPECT_EQ(fake->serial, "1");
  std::vector<PixelFormat> formats;
  for (const FormatDescriptor& f : fake->formats) formats.push_back(f.format);
  EXPECT_NE(std::find(formats.begin(), formats.end(), PixelFormat::kMono8), formats.end());
  EXPECT_NE(std::find(formats.begin(), formats.end(), PixelFormat::kBayerRggb8), formats.end());
  EXPECT_NE(std::find(formats.begin(), formats.end(), PixelFormat::kRgb8), formats.end());
  ASSERT_FALSE(fake->formats.empty());
  EXPECT_GE(fake->formats[0].width, 512);
  EXPECT_GT(fake->formats[0].max_fps, 0);
}

TEST(AravisFake, OpensByDeviceIdAndBySerial) {
  std::unique_ptr<FrameSource> by_id = OpenFake();
  ASSERT_NE(by_id, nullptr);
  EXPECT_EQ(by_id->Info().uri, kFakeUri);
  EXPECT_EQ(by_id->Info().serial, "1");
  by_id.reset();
  std::unique_ptr<FrameSource> by_serial = OpenFake("aravis:1");
  ASSERT_NE(by_serial, nullptr);
  EXPECT_EQ(by_serial->Info().model, "Aravis Fake");
}

TEST(AravisFake, UnknownCameraIsNotFoundNamingTheCamerasThere) {
  absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenAravisCamera(kFakeUri);
  ASSERT_TRUE(source.ok());  // makes sure the Fake interface is on
  source = OpenAravisCamera("aravis:NoSuchCamera");
  ASSERT_EQ(source.status().code(), absl::StatusCode::kNotFound) << source.status();
  EXPECT_NE(source.status().message().find("NoSuchCamera"), std::string::npos);
  EXPECT_NE(source.status().message().find("Fake_1"), std::string::npos) << source.status();
}

TEST(AravisFake, MisspelledQueryKeyIsInvalidArgument) {
  absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenAravisCamera("aravis:Fake_1?bufers=4");
  EXPECT_EQ(source.status().code(), absl::StatusCode::kInvalidArgument) << source.status();
  source = OpenAravisCamera("aravis:Fake_1?buffers=1");
  EXPECT_EQ(source.status().code(), absl::StatusCode::kInvalidArgument) << source.status();
}

TEST(AravisFake, SequenceRunsOnAcrossTheSixteenBitIdWrap) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  // The fake numbers frames from 65401 on purpose: 135 frames reach the wrap.
  ASSERT_TRUE(source->Start({.fps = 1000}).ok());
  std::vector<uint64_t> sequence;
  int64_t last_host_ns = 0;
  int64_t last_device_ns = 0;
  while (sequence.size() < 200) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    sequence.push_back(frame->sequence);
    EXPECT_GE(frame->host_timestamp_ns, last_host_ns);
    EXPECT_LE(frame->host_timestamp_ns, MonotonicNowNs());
    EXPECT_GE(frame->device_timestamp_ns, last_device_ns);
    last_host_ns = frame->host_timestamp_ns;
    last_device_ns = frame->device_timestamp_ns;
  }
  EXPECT_TRUE(std::is_sorted(sequence.begin(), sequence.end()));
  EXPECT_EQ(std::adjacent_find(sequence.begin(), sequence.end()), sequence.end());
  EXPECT_LT(sequence.front(), 65535u);
  EXPECT_GT(sequence.back(), 65535u);
}

TEST(AravisFake, DeliversTheCamerasPixelsAndFramesOutliveTheSource) {
  std::unique_ptr<FrameSource> source = OpenFake("aravis:Fake_1?buffers=4");
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono8, .width = 320, .height = 240}).ok());
  const StreamConfig active = source->ActiveConfig();
  EXPECT_EQ(active.width, 320);
  EXPECT_EQ(active.height, 240);
  std::vector<Frame> held;
  for (int i = 0; i < 2; ++i) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    held.push_back(*frame);
  }
  source.reset();  // stops the stream and closes the camera; the frames keep their buffers
  for (const Frame& frame : held) {
    ASSERT_EQ(frame.width, 320);
    ASSERT_EQ(frame.height, 240);
    ASSERT_EQ(frame.stride, 320);
    const uint64_t id = FrameIdOf(frame.sequence);
    for (int y = 0; y < frame.height; y += 7) {
      for (int x = 0; x < frame.width; x += 5) {
        ASSERT_EQ(frame.Row(y)[x], RampPixel(id, x, y))
            << "frame " << id << " at " << x << "," << y;
      }
    }
  }
}

TEST(AravisFake, HeldFramesGoBackToTheStreamWhenReleased) {
  std::unique_ptr<FrameSource> source = OpenFake("aravis:Fake_1?buffers=3");
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.fps = 200}).ok());
  // Far more frames than buffers: each must come back when its Frame dies.
  for (int i = 0; i < 30; ++i) {
    absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << "frame " << i << ": " << frame.status();
  }
  EXPECT_EQ(source->Statistics()["frames_delivered"], 30u);
}

TEST(AravisFake, StartRejectsAFormatTheCameraLacksNamingWhatItOffers) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  absl::Status status = source->Start({.format = PixelFormat::kYuyv});
  ASSERT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("yuyv"), std::string::npos) << status;
  EXPECT_NE(status.message().find("Mono8 (mono8)"), std::string::npos) << status;
  status = source->Start({.width = 5000, .height = 100});
  ASSERT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("5000x100"), std::string::npos) << status;
}

TEST(AravisFake, StreamsBayerAndSixteenBitMono) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kBayerRggb8, .fps = 100}).ok());
  absl::StatusOr<Frame> frame = source->Grab(absl::Seconds(2));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->format, PixelFormat::kBayerRggb8);
  ASSERT_TRUE(source->Start({.format = PixelFormat::kMono16}).ok());
  frame = source->Grab(absl::Seconds(2));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->format, PixelFormat::kMono16);
  EXPECT_EQ(frame->stride, 2 * frame->width);
  EXPECT_EQ(source->ActiveConfig().format, PixelFormat::kMono16);
}

TEST(AravisFake, ControlsMapOntoTheCamerasGenicamFeatures) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  std::vector<std::string> names;
  for (const ControlInfo& c : source->Controls()) names.push_back(c.name);
  EXPECT_EQ(names, (std::vector<std::string>{"exposure_us", "gain_raw", "frame_rate",
                                             "trigger_mode", "trigger_software"}));
  ASSERT_TRUE(source->SetControl(controls::kExposureUs, 5000).ok());
  EXPECT_EQ(*source->GetControl(controls::kExposureUs), 5000);
  ASSERT_TRUE(source->SetControl(controls::kFrameRate, 50).ok());
  EXPECT_NEAR(*source->GetControl(controls::kFrameRate), 50, 1e-6);
  ASSERT_TRUE(source->SetControl("gain_raw", 3).ok());
  EXPECT_EQ(*source->GetControl("gain_raw"), 3);
  EXPECT_EQ(source->SetControl(controls::kExposureUs, 1).code(), absl::StatusCode::kOutOfRange);
  // The fake's gain is raw, so there is no gain_db; the error names what there is.
  absl::Status missing = source->SetControl(controls::kGainDb, 1);
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.message().find("gain_raw"), std::string::npos) << missing;
}

TEST(AravisFake, TriggerModeSelectsSoftwareTriggeringOfFrameStart) {
  // (Aravis's in-process fake streams on regardless; the GigE Vision fake
  // obeys the trigger: see aravis_gv_test.)
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  EXPECT_EQ(source->SetControl(controls::kTriggerSoftware, 1).code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(source->SetControl(controls::kTriggerMode, 1).ok());
  EXPECT_EQ(*source->GetControl(controls::kTriggerMode), 1);
  EXPECT_TRUE(source->SetControl(controls::kTriggerSoftware, 1).ok());
  EXPECT_EQ(source->SetControl(controls::kTriggerMode, 0.5).code(), absl::StatusCode::kOutOfRange);
  ASSERT_TRUE(source->SetControl(controls::kTriggerMode, 0).ok());
  EXPECT_EQ(*source->GetControl(controls::kTriggerMode), 0);
}

TEST(AravisFake, GrabBeforeStartIsFailedPrecondition) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  EXPECT_EQ(source->Grab(absl::Milliseconds(10)).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(AravisFake, GrabberStatsCarryTheStreamStatistics) {
  std::unique_ptr<FrameSource> source = OpenFake();
  ASSERT_NE(source, nullptr);
  absl::StatusOr<std::unique_ptr<Grabber>> grabber =
      Grabber::Start(std::move(source), {.stream = {.fps = 100}});
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  std::shared_ptr<FrameQueue> queue = (*grabber)->Subscribe();
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(queue->Next(absl::Seconds(2)).ok());
  const GrabberStats stats = (*grabber)->Stats();
  EXPECT_GE(stats.frames_grabbed, 10u);
  EXPECT_GE(stats.source.at("completed_buffers"), 10u);
  EXPECT_EQ(stats.source.at("buffers_rejected"), 0u);
  EXPECT_EQ(stats.source.at("control_lost"), 0u);
  EXPECT_EQ(stats.frames_missed, 0u);
}

}  // namespace
}  // namespace iris::drivers::aravis
