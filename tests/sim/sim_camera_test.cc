#include "iris/sim/sim_camera.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <memory>
#include <optional>
#include <set>
#include <thread>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/clock.h"
#include "test_support.h"

namespace iris::sim {
namespace {

using test_support::Eventually;
using ::testing::HasSubstr;
namespace controls = drivers::controls;

// Small frames keep the tests fast where the size does not matter.
constexpr const char* kSmall = "sim:checkerboard?motion=jump&width=640&height=480&fx=450&fy=450";

std::unique_ptr<drivers::FrameSource> OpenOrDie(
    const std::string& uri_text,
    std::shared_ptr<drivers::Clock> clock = drivers::MonotonicClock()) {
  auto uri = drivers::ParseCameraUri(uri_text);
  EXPECT_TRUE(uri.ok()) << uri.status();
  auto camera = MakeSimBackend({.clock = std::move(clock)})->Open(*uri);
  EXPECT_TRUE(camera.ok()) << camera.status();
  return camera.ok() ? *std::move(camera) : nullptr;
}

double Mean(const drivers::Frame& frame) {
  double sum = 0;
  for (uint8_t v : frame.Bytes()) sum += v;
  return sum / double(frame.size_bytes);
}

TEST(SimBackend, EnumeratesACheckerboardAnAprilGridAndACharucoCamera) {
  auto backend = MakeSimBackend();
  EXPECT_EQ(backend->Scheme(), "sim");
  auto cameras = backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  ASSERT_EQ(cameras->size(), 3u);
  EXPECT_EQ((*cameras)[0].uri, "sim:checkerboard");
  EXPECT_EQ((*cameras)[1].uri, "sim:aprilgrid");
  EXPECT_EQ((*cameras)[2].uri, "sim:charuco");
  for (const auto& info : *cameras) {
    EXPECT_EQ(info.backend, "sim");
    EXPECT_EQ(info.model, "Iris synthetic camera");
    EXPECT_THAT(info.serial, HasSubstr("SIM-"));
    ASSERT_EQ(info.formats.size(), 1u);
    EXPECT_EQ(info.formats[0].format, drivers::PixelFormat::kMono8);
    EXPECT_EQ(info.formats[0].width, 1280);
    EXPECT_EQ(info.formats[0].height, 960);
  }
  EXPECT_NE((*cameras)[0].serial, (*cameras)[1].serial);
}

TEST(SimBackend, SerialFollowsTheSceneNotTheKeyOrder) {
  auto a = OpenOrDie("sim:checkerboard?width=640&height=480&fx=450");
  auto b = OpenOrDie("sim:checkerboard?fx=450&height=480&width=640");
  auto c = OpenOrDie("sim:checkerboard?width=640&height=480&fx=451");
  EXPECT_EQ(a->Info().serial, b->Info().serial);
  EXPECT_EQ(a->Info().uri, b->Info().uri);
  EXPECT_NE(a->Info().serial, c->Info().serial);
  EXPECT_EQ(a->Info().uri, "sim:checkerboard?fx=450&height=480&width=640");
}

TEST(SimBackend, OpenRejectsABadSceneWithTheBackendsError) {
  auto uri = drivers::ParseCameraUri("sim:checkerboard?fx=abc");
  ASSERT_TRUE(uri.ok());
  auto camera = MakeSimBackend()->Open(*uri);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(camera.status().message()), HasSubstr("fx=abc"));
  auto missing = OpenSimCamera("sim:no/such/scene.yaml");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

TEST(SimCamera, GrabsMono8FramesOfTheSceneSizeWithIncreasingSequence) {
  auto camera = OpenOrDie("sim:checkerboard?motion=jump&fps=60");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start({}).ok());
  const drivers::StreamConfig active = camera->ActiveConfig();
  EXPECT_EQ(active.width, 1280);
  EXPECT_EQ(active.height, 960);
  EXPECT_EQ(active.fps, 60);
  uint64_t last_sequence = 0;
  int64_t last_device_ns = -1;
  for (int n = 0; n < 3; ++n) {
    auto frame = camera->Grab(absl::Seconds(2));
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(frame->format, drivers::PixelFormat::kMono8);
    EXPECT_EQ(frame->width, 1280);
    EXPECT_EQ(frame->height, 960);
    EXPECT_EQ(frame->stride, 1280);
    EXPECT_EQ(frame->size_bytes, 1280u * 960u);
    if (n > 0) {
      EXPECT_GT(frame->sequence, last_sequence);
    }
    EXPECT_GT(frame->device_timestamp_ns, last_device_ns);
    EXPECT_LE(frame->host_timestamp_ns, drivers::MonotonicNowNs());
    EXPECT_GT(Mean(*frame), 20);
    last_sequence = frame->sequence;
    last_device_ns = frame->device_timestamp_ns;
  }
}

TEST(SimCamera, PacesFramesAtTheFrameRateOnItsClock) {
  auto clock = std::make_shared<drivers::ManualClock>(1'000'000'000);
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=20", clock);
  ASSERT_TRUE(camera->Start({}).ok());
  auto first = camera->Grab(absl::ZeroDuration());
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->sequence, 0u);
  EXPECT_EQ(first->device_timestamp_ns, 0);
  EXPECT_EQ(first->host_timestamp_ns, 1'000'000'000);

  // Frame 1 is due 50 ms after Start, and not a nanosecond before.
  clock->Advance(absl::Nanoseconds(49'999'999));
  EXPECT_EQ(camera->Grab(absl::ZeroDuration()).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  clock->Advance(absl::Nanoseconds(1));
  auto second = camera->Grab(absl::ZeroDuration());
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->sequence, 1u);
  EXPECT_EQ(second->device_timestamp_ns, 50'000'000);
  EXPECT_EQ(second->host_timestamp_ns, 1'050'000'000);

  // A Grab that waits sleeps until its clock reaches the next frame.
  std::optional<absl::StatusOr<drivers::Frame>> third;
  std::thread grab([&] { third = camera->Grab(absl::Seconds(10)); });
  ASSERT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  clock->Advance(absl::Milliseconds(50));
  grab.join();
  ASSERT_TRUE(third->ok()) << third->status();
  EXPECT_EQ((*third)->sequence, 2u);
  EXPECT_EQ((*third)->device_timestamp_ns, 100'000'000);
  EXPECT_EQ((*third)->host_timestamp_ns, 1'100'000'000);
}

TEST(SimCamera, ALateConsumerSeesSequenceGaps) {
  auto clock = std::make_shared<drivers::ManualClock>();
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=50", clock);
  ASSERT_TRUE(camera->Start({}).ok());
  auto first = camera->Grab(absl::ZeroDuration());
  ASSERT_TRUE(first.ok()) << first.status();
  clock->Advance(absl::Milliseconds(210));  // frames 1..10 come due meanwhile
  auto late = camera->Grab(absl::ZeroDuration());
  ASSERT_TRUE(late.ok()) << late.status();
  EXPECT_EQ(late->sequence - first->sequence, 10u);
  EXPECT_EQ(late->device_timestamp_ns - first->device_timestamp_ns, 200'000'000);
  // The frame delivered is the newest due one: 10 ms old, less than a period.
  EXPECT_EQ(late->host_timestamp_ns - first->host_timestamp_ns, 210'000'000);
}

TEST(SimCamera, GrabTimesOutOnItsClockBeforeTheNextFrameIsDue) {
  auto clock = std::make_shared<drivers::ManualClock>();
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=1", clock);
  ASSERT_TRUE(camera->Start({}).ok());
  ASSERT_TRUE(camera->Grab(absl::ZeroDuration()).ok());
  std::optional<absl::StatusOr<drivers::Frame>> frame;
  std::thread grab([&] { frame = camera->Grab(absl::Milliseconds(50)); });
  ASSERT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  clock->Advance(absl::Milliseconds(50));
  grab.join();
  EXPECT_EQ(frame->status().code(), absl::StatusCode::kDeadlineExceeded) << frame->status();
}

TEST(SimCamera, StopWakesAGrabThatWaitsForTheNextFrame) {
  auto clock = std::make_shared<drivers::ManualClock>();
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=1", clock);
  ASSERT_TRUE(camera->Start({}).ok());
  ASSERT_TRUE(camera->Grab(absl::ZeroDuration()).ok());
  std::optional<absl::StatusOr<drivers::Frame>> frame;
  std::thread grab([&] { frame = camera->Grab(absl::Hours(1)); });
  ASSERT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  camera->Stop();  // the clock stands still: only Stop can end the wait
  grab.join();
  EXPECT_EQ(frame->status().code(), absl::StatusCode::kFailedPrecondition) << frame->status();
  EXPECT_EQ(clock->NowNs(), 0);
}

TEST(SimCamera, ControlsHaveRangesAndDefaults) {
  auto camera = OpenOrDie(std::string(kSmall) + "&exposure_us=8000&gain_db=2&fps=25");
  std::set<std::string> names;
  for (const auto& info : camera->Controls()) {
    names.insert(info.name);
    if (info.name == controls::kExposureUs) {
      EXPECT_EQ(info.min, 10);
      EXPECT_EQ(info.max, 1e6);
      EXPECT_EQ(info.default_value, 8000);
    } else if (info.name == controls::kGainDb) {
      EXPECT_EQ(info.min, 0);
      EXPECT_EQ(info.max, 24);
    } else if (info.name == controls::kFrameRate) {
      EXPECT_EQ(info.min, 0.1);
      EXPECT_EQ(info.max, 240);
    }
  }
  EXPECT_EQ(names, (std::set<std::string>{"exposure_us", "gain_db", "frame_rate", "trigger_mode",
                                          "trigger_software"}));
  EXPECT_EQ(*camera->GetControl(controls::kExposureUs), 8000);
  EXPECT_EQ(*camera->GetControl(controls::kGainDb), 2);
  EXPECT_EQ(*camera->GetControl(controls::kFrameRate), 25);
  EXPECT_EQ(*camera->GetControl(controls::kTriggerMode), 0);

  EXPECT_TRUE(camera->SetControl(controls::kExposureUs, 20000).ok());
  EXPECT_EQ(*camera->GetControl(controls::kExposureUs), 20000);
  EXPECT_TRUE(camera->SetControl(controls::kGainDb, 24).ok());
  EXPECT_TRUE(camera->SetControl(controls::kFrameRate, 0.1).ok());
  EXPECT_EQ(camera->ActiveConfig().fps, 0.1);
}

TEST(SimCamera, UnknownControlIsNotFoundListingTheControls) {
  auto camera = OpenOrDie(kSmall);
  const absl::Status set = camera->SetControl(controls::kFocus, 3);
  EXPECT_EQ(set.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(set.message()), HasSubstr("focus"));
  EXPECT_THAT(std::string(set.message()), HasSubstr("exposure_us"));
  EXPECT_EQ(camera->GetControl("brightness").status().code(), absl::StatusCode::kNotFound);
}

TEST(SimCamera, OutOfRangeControlValuesAreRejected) {
  auto camera = OpenOrDie(kSmall);
  for (const auto& [name, value] : std::initializer_list<std::pair<std::string_view, double>>{
           {controls::kExposureUs, 5},
           {controls::kExposureUs, 2e6},
           {controls::kGainDb, -1},
           {controls::kGainDb, 25},
           {controls::kFrameRate, 0},
           {controls::kFrameRate, 500},
           {controls::kTriggerMode, 2},
           {controls::kTriggerMode, 0.5},
       }) {
    const absl::Status status = camera->SetControl(name, value);
    EXPECT_EQ(status.code(), absl::StatusCode::kOutOfRange) << name << "=" << value;
    EXPECT_THAT(std::string(status.message()), HasSubstr(std::string(name)));
  }
  EXPECT_EQ(*camera->GetControl(controls::kExposureUs), 10000) << "rejected values change nothing";
}

TEST(SimCamera, ExposureControlBrightensTheNextFrames) {
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=100&noise=0&shot_noise=0&hold=1000");
  ASSERT_TRUE(camera->Start({}).ok());
  ASSERT_TRUE(camera->SetControl(controls::kExposureUs, 4000).ok());
  auto dim = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(dim.ok()) << dim.status();
  ASSERT_TRUE(camera->SetControl(controls::kExposureUs, 8000).ok());
  auto bright = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(bright.ok()) << bright.status();
  EXPECT_NEAR(Mean(*bright) / Mean(*dim), 2.0, 0.05);
}

TEST(SimCamera, SoftwareTriggerReleasesExactlyOneFrame) {
  // The clock never moves: only triggers release frames.
  auto clock = std::make_shared<drivers::ManualClock>();
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=100", clock);
  ASSERT_TRUE(camera->Start({}).ok());
  EXPECT_EQ(camera->SetControl(controls::kTriggerSoftware, 1).code(),
            absl::StatusCode::kFailedPrecondition)
      << "a trigger needs trigger mode";
  ASSERT_TRUE(camera->SetControl(controls::kTriggerMode, 1).ok());
  EXPECT_EQ(camera->Grab(absl::ZeroDuration()).status().code(),
            absl::StatusCode::kDeadlineExceeded);

  ASSERT_TRUE(camera->SetControl(controls::kTriggerSoftware, 1).ok());
  auto first = camera->Grab(absl::ZeroDuration());
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(camera->Grab(absl::ZeroDuration()).status().code(), absl::StatusCode::kDeadlineExceeded)
      << "one trigger, one frame";

  // A trigger from another thread wakes a blocked Grab.
  std::optional<absl::StatusOr<drivers::Frame>> second;
  std::thread grab([&] { second = camera->Grab(absl::Hours(1)); });
  ASSERT_TRUE(Eventually([&] { return clock->Sleepers() == 1; }));
  ASSERT_TRUE(camera->SetControl(controls::kTriggerSoftware, 1).ok());
  grab.join();
  ASSERT_TRUE(second->ok()) << second->status();
  EXPECT_EQ((*second)->sequence, first->sequence + 1);

  ASSERT_TRUE(camera->SetControl(controls::kTriggerMode, 0).ok());
  EXPECT_TRUE(camera->Grab(absl::ZeroDuration()).ok()) << "free-running again, from now";
}

TEST(SimCamera, DisconnectAfterMakesGrabUnavailableUntilReopened) {
  const std::string uri = std::string(kSmall) + "&fps=100&disconnect_after=2";
  auto camera = OpenOrDie(uri);
  ASSERT_TRUE(camera->Start({}).ok());
  EXPECT_TRUE(camera->Grab(absl::Seconds(2)).ok());
  EXPECT_TRUE(camera->Grab(absl::Seconds(2)).ok());
  for (int n = 0; n < 2; ++n) {
    auto gone = camera->Grab(absl::Seconds(2));
    EXPECT_EQ(gone.status().code(), absl::StatusCode::kUnavailable);
    EXPECT_THAT(std::string(gone.status().message()), HasSubstr("disconnected"));
  }
  auto again = OpenOrDie(uri);
  ASSERT_TRUE(again->Start({}).ok());
  EXPECT_TRUE(again->Grab(absl::Seconds(2)).ok());
}

TEST(SimCamera, StartAcceptsOnlyWhatTheCameraOffers) {
  auto camera = OpenOrDie(kSmall);
  const absl::Status wrong_size = camera->Start({.width = 1280, .height = 960});
  EXPECT_EQ(wrong_size.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(wrong_size.message()), HasSubstr("offers mono8 640x480"));
  EXPECT_EQ(camera->Start({.format = drivers::PixelFormat::kRgb8}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(camera->Start({.fps = 1000}).code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(camera->Grab(absl::Milliseconds(10)).status().code(),
            absl::StatusCode::kFailedPrecondition)
      << "not started";
  ASSERT_TRUE(
      camera
          ->Start({.format = drivers::PixelFormat::kMono8, .width = 640, .height = 480, .fps = 40})
          .ok());
  EXPECT_EQ(camera->ActiveConfig().fps, 40);
  EXPECT_TRUE(camera->Grab(absl::Seconds(2)).ok());
  camera->Stop();
  camera->Stop();  // idempotent
  EXPECT_EQ(camera->Grab(absl::Milliseconds(10)).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(SimCamera, NoiseFreeHeldViewsReuseTheLastFrameUntilTheControlsChange) {
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=240&noise=0&shot_noise=0&hold=1000");
  ASSERT_TRUE(camera->Start({}).ok());
  auto first = camera->Grab(absl::Seconds(2));
  auto second = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_GT(second->sequence, first->sequence);
  EXPECT_GT(second->host_timestamp_ns, first->host_timestamp_ns);
  EXPECT_EQ(second->data.get(), first->data.get()) << "the same pixels, not rendered again";
  ASSERT_TRUE(camera->SetControl(controls::kExposureUs, 5000).ok());
  auto dimmer = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(dimmer.ok());
  EXPECT_NE(dimmer->data.get(), first->data.get());
  EXPECT_NEAR(Mean(*dimmer) / Mean(*first), 0.5, 0.05);
  auto again = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->data.get(), dimmer->data.get());
}

TEST(SimCamera, NoisyFramesAreRenderedEveryTime) {
  auto camera = OpenOrDie(std::string(kSmall) + "&fps=100&hold=1000");
  ASSERT_TRUE(camera->Start({}).ok());
  auto first = camera->Grab(absl::Seconds(2));
  auto second = camera->Grab(absl::Seconds(2));
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_NE(second->data.get(), first->data.get());
}

}  // namespace
}  // namespace iris::sim
