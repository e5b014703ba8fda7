// Discovery, opening, negotiation and the errors a person sees, through the
// real V4L2 backend over the emulated device.
#include "iris/drivers/v4l2/v4l2_backend.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <filesystem>
#include <string>

#include "emulated_rig.h"
#include "iris/drivers/v4l2/testing/emulated_v4l2.h"

namespace iris::drivers::v4l2 {
namespace {

using ::testing::AllOf;
using ::testing::Contains;
using ::testing::HasSubstr;

std::string Message(const absl::Status& status) { return std::string(status.message()); }

bool Has(const std::vector<FormatDescriptor>& formats, PixelFormat format, int width, int height,
         double fps) {
  return std::any_of(formats.begin(), formats.end(), [&](const FormatDescriptor& d) {
    return d.format == format && d.width == width && d.height == height && d.max_fps == fps;
  });
}

TEST(V4l2Discovery, ListsCaptureNodesAndSkipsTheMetadataNode) {
  EmulatedRig rig;
  ASSERT_TRUE(rig.emulation->AddDevice(MetadataNodeSpec("/dev/video1")).ok());
  EmulatedDeviceSpec second = WebcamSpec("/dev/video2");
  second.card = "Second webcam";
  second.bus_info = "usb-0000:00:14.0-2";
  ASSERT_TRUE(rig.emulation->AddDevice(second).ok());

  auto cameras = rig.backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  ASSERT_EQ(cameras->size(), 2u);
  EXPECT_EQ((*cameras)[0].uri, "v4l2:/dev/video0");
  EXPECT_EQ((*cameras)[0].backend, "v4l2");
  EXPECT_EQ((*cameras)[0].model, "Iris emulated webcam");
  EXPECT_EQ((*cameras)[0].serial, "platform:vivid-000");
  EXPECT_EQ((*cameras)[1].uri, "v4l2:/dev/video2");
  EXPECT_EQ((*cameras)[1].model, "Second webcam");
  EXPECT_EQ((*cameras)[1].serial, "usb-0000:00:14.0-2");
  EXPECT_EQ(rig.emulation->OpenFiles(), 0) << "discovery closes what it probed";
}

TEST(V4l2Discovery, ListsEveryReadableFormatAndSizeWithItsFastestRate) {
  EmulatedRig rig;
  auto cameras = rig.backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  ASSERT_EQ(cameras->size(), 1u);
  const auto& formats = (*cameras)[0].formats;
  EXPECT_EQ(formats.size(), 10u) << "NV12, which Iris cannot read, is left out";
  EXPECT_TRUE(Has(formats, PixelFormat::kYuyv, 640, 480, 30));
  EXPECT_TRUE(Has(formats, PixelFormat::kYuyv, 320, 240, 30));
  EXPECT_TRUE(Has(formats, PixelFormat::kMjpeg, 1280, 960, 30));
  EXPECT_TRUE(Has(formats, PixelFormat::kMono8, 640, 480, 60));
  EXPECT_TRUE(Has(formats, PixelFormat::kMono16, 640, 480, 30));
  for (PixelFormat bayer : {PixelFormat::kBayerRggb8, PixelFormat::kBayerBggr8,
                            PixelFormat::kBayerGrbg8, PixelFormat::kBayerGbrg8}) {
    EXPECT_TRUE(Has(formats, bayer, 640, 480, 30)) << PixelFormatName(bayer);
  }
}

TEST(V4l2Discovery, StepwiseSizesAreListedByTheirEnds) {
  EmulatedRig rig(false);
  EmulatedDeviceSpec spec = WebcamSpec("/dev/video0");
  spec.formats = {
      {V4L2_PIX_FMT_GREY, {}, EmulatedFormat::Stepwise{64, 1280, 16, 48, 960, 16}, {30}}};
  ASSERT_TRUE(rig.emulation->AddDevice(spec).ok());
  auto cameras = rig.backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  ASSERT_EQ(cameras->size(), 1u);
  EXPECT_TRUE(Has((*cameras)[0].formats, PixelFormat::kMono8, 64, 48, 30));
  EXPECT_TRUE(Has((*cameras)[0].formats, PixelFormat::kMono8, 1280, 960, 30));
}

TEST(V4l2Discovery, NoDeviceNodesIsAnEmptyListNotAnError) {
  EmulatedRig rig(false);
  auto cameras = rig.backend->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  EXPECT_TRUE(cameras->empty());
}

TEST(V4l2Discovery, TheKernelBackendListsNothingWithoutVideoNodes) {
  auto cameras = MakeV4l2Backend()->Enumerate();
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  bool any_node = false;
  for (const auto& entry : std::filesystem::directory_iterator("/dev")) {
    any_node = any_node || entry.path().filename().string().rfind("video", 0) == 0;
  }
  if (!any_node) {
    EXPECT_TRUE(cameras->empty());
  }
}

TEST(V4l2Discovery, OnlyNodesWithoutPermissionIsAnErrorNamingTheUdevRule) {
  EmulatedRig rig;
  rig.emulation->SetAccessDenied("/dev/video0", true);
  auto cameras = rig.backend->Enumerate();
  ASSERT_FALSE(cameras.ok());
  EXPECT_EQ(cameras.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(Message(cameras.status()), HasSubstr("99-iris-cameras.rules"));
}

TEST(V4l2Open, PermissionDeniedSaysHowToFixItWithTheUdevRule) {
  EmulatedRig rig;
  rig.emulation->SetAccessDenied("/dev/video0", true);
  auto camera = rig.Open("v4l2:/dev/video0");
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(Message(camera.status()), AllOf(HasSubstr("/dev/video0"), HasSubstr("EACCES"),
                                              HasSubstr("deploy/udev/99-iris-cameras.rules"),
                                              HasSubstr("usermod -aG video")));
}

TEST(V4l2Open, MissingNodeIsNotFoundListingThePresentOnes) {
  EmulatedRig rig;
  auto camera = rig.Open("v4l2:/dev/video5");
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Message(camera.status()), AllOf(HasSubstr("/dev/video5"), HasSubstr("/dev/video0")));
}

TEST(V4l2Open, MetadataNodeIsRejectedAsNotAVideoCaptureNode) {
  EmulatedRig rig;
  ASSERT_TRUE(rig.emulation->AddDevice(MetadataNodeSpec("/dev/video1")).ok());
  auto camera = rig.Open("v4l2:/dev/video1");
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(camera.status()), HasSubstr("metadata"));
  EXPECT_EQ(rig.emulation->OpenFiles(), 0);
}

TEST(V4l2Open, BadQueryKeysAndValuesAreInvalidArgument) {
  EmulatedRig rig;
  for (const char* uri : {"v4l2:/dev/video0?colour=red", "v4l2:/dev/video0?buffers=1",
                          "v4l2:/dev/video0?format=nv12", "v4l2:/dev/video0?width=-5"}) {
    auto camera = rig.Open(uri);
    ASSERT_FALSE(camera.ok()) << uri;
    EXPECT_EQ(camera.status().code(), absl::StatusCode::kInvalidArgument) << uri;
  }
}

TEST(V4l2Open, InfoNamesTheCardAndTheUriOpensItAgain) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?width=320&format=yuyv&height=240");
  ASSERT_NE(camera, nullptr);
  EXPECT_EQ(camera->Info().uri, "v4l2:/dev/video0?format=yuyv&height=240&width=320");
  EXPECT_EQ(camera->Info().backend, "v4l2");
  EXPECT_EQ(camera->Info().model, "Iris emulated webcam");
  EXPECT_EQ(camera->Info().formats.size(), 10u);
  auto again = rig.Open(camera->Info().uri);
  EXPECT_TRUE(again.ok()) << again.status();
}

TEST(V4l2Negotiation, TheDriversSizeIsGrantedReportedAndLogged) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  StreamConfig config;
  config.format = PixelFormat::kYuyv;
  config.width = 800;
  config.height = 600;
  ASSERT_TRUE(camera->Start(config).ok());
  const StreamConfig active = camera->ActiveConfig();
  EXPECT_EQ(active.format, PixelFormat::kYuyv);
  EXPECT_EQ(active.width, 640);
  EXPECT_EQ(active.height, 480);
  EXPECT_DOUBLE_EQ(active.fps, 30);
  EXPECT_THAT(rig.Log(), Contains(AllOf(HasSubstr("asked for yuyv 800x600"),
                                        HasSubstr("granted yuyv 640x480"))));
  auto frame = camera->Grab(absl::Seconds(5));
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->width, 640);
  EXPECT_EQ(frame->height, 480);
  EXPECT_EQ(frame->stride, 1280);
}

TEST(V4l2Negotiation, TheUriChoosesTheStreamAndStreamConfigOverridesIt) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0?format=yuyv&width=320&height=240&fps=15");
  ASSERT_NE(camera, nullptr);
  ASSERT_TRUE(camera->Start({}).ok());
  StreamConfig active = camera->ActiveConfig();
  EXPECT_EQ(active.format, PixelFormat::kYuyv);
  EXPECT_EQ(active.width, 320);
  EXPECT_DOUBLE_EQ(active.fps, 15);
  StreamConfig config;
  config.format = PixelFormat::kMono8;
  config.width = 640;
  config.height = 480;
  ASSERT_TRUE(camera->Start(config).ok());  // a restart renegotiates
  active = camera->ActiveConfig();
  EXPECT_EQ(active.format, PixelFormat::kMono8);
  EXPECT_EQ(active.width, 640);
  // GREY runs at 60 or 30 fps: the URI's 15 became the nearest.
  EXPECT_DOUBLE_EQ(active.fps, 30);
  EXPECT_THAT(rig.Log(), Contains(HasSubstr("asked for 15 fps, the driver granted 30 fps")));
}

TEST(V4l2Negotiation, AFormatTheDeviceLacksIsInvalidArgumentNamingWhatItOffers) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  StreamConfig config;
  config.format = PixelFormat::kRgb8;
  const absl::Status status = camera->Start(config);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(status),
              AllOf(HasSubstr("does not offer format rgb8"), HasSubstr("yuyv (YUYV)"),
                    HasSubstr("mjpeg (MJPG)"), HasSubstr("NV12 (which Iris cannot read)")));
}

TEST(V4l2Negotiation, TheFrameRateIsRoundedToAnIntervalTheDriverOffers) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  StreamConfig config;
  config.format = PixelFormat::kYuyv;
  config.fps = 14;
  ASSERT_TRUE(camera->Start(config).ok());
  EXPECT_DOUBLE_EQ(camera->ActiveConfig().fps, 15);
  EXPECT_THAT(rig.Log(), Contains(AllOf(HasSubstr("asked for 14 fps"), HasSubstr("granted 15"))));
}

TEST(V4l2Busy, ASecondSourceOnAStreamingDeviceIsBusy) {
  EmulatedRig rig;
  auto first = rig.OpenOrDie("v4l2:/dev/video0");
  auto second = rig.OpenOrDie("v4l2:/dev/video0");  // V4L2 allows many opens
  ASSERT_NE(first, nullptr);
  ASSERT_NE(second, nullptr);
  ASSERT_TRUE(first->Start({}).ok());
  const absl::Status busy = second->Start({});
  EXPECT_EQ(busy.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(Message(busy), AllOf(HasSubstr("EBUSY"), HasSubstr("busy")));
  first->Stop();
  EXPECT_TRUE(second->Start({}).ok()) << "free again once the first stopped";
}

}  // namespace
}  // namespace iris::drivers::v4l2
