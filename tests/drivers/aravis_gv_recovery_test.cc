// A GigE Vision camera that stops answering, and comes back: the aravis:
// backend reports it lost (Unavailable from Grab, once Aravis's heartbeat
// gives up, some 5-6 s later) and a Grabber with a reopen function resumes
// streaming from the camera at the same address.
#include <gtest/gtest.h>

#include <cstdio>
#include <memory>

#include "absl/status/status.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "aravis_testing.h"
#include "iris/drivers/aravis/aravis_backend.h"
#include "iris/drivers/aravis/testing/fake_gv_camera.h"
#include "iris/drivers/grabber.h"
#include "test_support.h"

namespace iris::drivers::aravis {
namespace {

using test_support::Eventually;

TEST(AravisGvRecovery, GrabberReportsTheLostCameraAndResumesWhenItReturns) {
  absl::StatusOr<std::unique_ptr<FakeGvCamera>> fake = FakeGvCamera::Create();
  ASSERT_TRUE(fake.ok()) << fake.status();
  const std::string uri = (*fake)->Uri();
  absl::StatusOr<std::unique_ptr<FrameSource>> source = testing::OpenWithRetry(uri);
  ASSERT_TRUE(source.ok()) << source.status();

  GrabberOptions options;
  options.stream.fps = 50;
  options.grab_timeout = absl::Milliseconds(500);
  options.reconnect_interval = absl::Milliseconds(200);
  options.reopen = [uri] { return OpenAravisCamera(uri); };
  absl::StatusOr<std::unique_ptr<Grabber>> grabber =
      Grabber::Start(*std::move(source), std::move(options));
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  std::shared_ptr<FrameQueue> queue = (*grabber)->Subscribe();
  ASSERT_TRUE(queue->Next(absl::Seconds(2)).ok());

  // The camera goes away without a word.
  const absl::Time gone = absl::Now();
  fake->reset();
  ASSERT_TRUE(Eventually([&] { return !(*grabber)->Stats().connected; }, std::chrono::seconds(15)))
      << "the lost camera was never reported";
  const absl::Duration noticed = absl::Now() - gone;
  while (queue->Next(absl::ZeroDuration()).ok()) {
  }  // frames from before the loss
  EXPECT_EQ(queue->Next(absl::Milliseconds(100)).status().code(),
            absl::StatusCode::kDeadlineExceeded);  // waiting for the camera, not closed

  // It comes back at the same address.
  fake = FakeGvCamera::Create();
  ASSERT_TRUE(fake.ok()) << fake.status();
  const absl::Time back = absl::Now();
  ASSERT_TRUE(
      Eventually([&] { return (*grabber)->Stats().reconnects == 1; }, std::chrono::seconds(15)));
  absl::StatusOr<Frame> frame = queue->Next(absl::Seconds(5));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_TRUE((*grabber)->Stats().connected);
  std::printf("camera loss noticed after %s; streaming again %s after it came back\n",
              absl::FormatDuration(noticed).c_str(),
              absl::FormatDuration(absl::Now() - back).c_str());
}

}  // namespace
}  // namespace iris::drivers::aravis
