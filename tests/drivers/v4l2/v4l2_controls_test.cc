// Controls of the V4L2 backend, in Iris units, against what the emulated
// device's registers hold.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <set>

#include "emulated_rig.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/grabber.h"

namespace iris::drivers::v4l2 {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

const ControlInfo* Find(const std::vector<ControlInfo>& infos, std::string_view name) {
  auto it = std::find_if(infos.begin(), infos.end(),
                         [name](const ControlInfo& info) { return info.name == name; });
  return it == infos.end() ? nullptr : &*it;
}

std::string Message(const absl::Status& status) { return std::string(status.message()); }

class V4l2Controls : public ::testing::Test {
 protected:
  void SetUp() override {
    camera_ = rig_.OpenOrDie("v4l2:/dev/video0");
    ASSERT_NE(camera_, nullptr);
  }
  std::optional<int32_t> Device(uint32_t id) {
    return rig_.emulation->ControlValue("/dev/video0", id);
  }

  EmulatedRig rig_;
  std::unique_ptr<FrameSource> camera_;
};

TEST_F(V4l2Controls, ListsWhatTheDeviceHasInIrisUnits) {
  const std::vector<ControlInfo> infos = camera_->Controls();
  std::vector<std::string> names;
  for (const ControlInfo& info : infos) names.push_back(info.name);
  EXPECT_THAT(names, ::testing::ElementsAre("exposure_us", "auto_exposure", "gain", "frame_rate",
                                            "auto_focus", "focus"));
  const ControlInfo* exposure = Find(infos, controls::kExposureUs);
  ASSERT_NE(exposure, nullptr);
  EXPECT_EQ(exposure->min, 300);  // 3 x 100 us
  EXPECT_EQ(exposure->max, 204700);
  EXPECT_EQ(exposure->step, 100);
  EXPECT_EQ(exposure->default_value, 10000);
  EXPECT_EQ(exposure->unit, "us");
  const ControlInfo* gain = Find(infos, kGain);
  ASSERT_NE(gain, nullptr);
  EXPECT_EQ(gain->unit, "driver units");
  EXPECT_EQ(gain->max, 255);
  const ControlInfo* rate = Find(infos, controls::kFrameRate);
  ASSERT_NE(rate, nullptr);
  EXPECT_EQ(rate->min, 15);  // the YUYV 640x480 intervals
  EXPECT_EQ(rate->max, 30);
}

TEST_F(V4l2Controls, ExposureInMicrosecondsReachesTheDeviceInHundredsOfMicroseconds) {
  ASSERT_TRUE(camera_->SetControl(controls::kAutoExposure, 0).ok());
  ASSERT_TRUE(camera_->SetControl(controls::kExposureUs, 10000).ok());
  EXPECT_EQ(Device(V4L2_CID_EXPOSURE_ABSOLUTE), 100);
  EXPECT_EQ(*camera_->GetControl(controls::kExposureUs), 10000);
  ASSERT_TRUE(camera_->SetControl(controls::kExposureUs, 12345).ok());
  EXPECT_EQ(Device(V4L2_CID_EXPOSURE_ABSOLUTE), 123);
  EXPECT_EQ(*camera_->GetControl(controls::kExposureUs), 12300) << "what the device holds";
}

TEST_F(V4l2Controls, ExposureWhileAutoExposureIsOnIsFailedPrecondition) {
  EXPECT_EQ(*camera_->GetControl(controls::kAutoExposure), 1);  // the webcam's default
  const absl::Status status = camera_->SetControl(controls::kExposureUs, 10000);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(Message(status), HasSubstr("set auto_exposure to 0 first"));
  EXPECT_EQ(Device(V4L2_CID_EXPOSURE_ABSOLUTE), 100) << "untouched";
}

TEST_F(V4l2Controls, AutoExposureUsesTheMenuItemsTheDeviceHas) {
  ASSERT_TRUE(camera_->SetControl(controls::kAutoExposure, 0).ok());
  EXPECT_EQ(Device(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
  EXPECT_EQ(*camera_->GetControl(controls::kAutoExposure), 0);
  // No V4L2_EXPOSURE_AUTO on this webcam (as on most UVC ones).
  ASSERT_TRUE(camera_->SetControl(controls::kAutoExposure, 1).ok());
  EXPECT_EQ(Device(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_APERTURE_PRIORITY);
  EXPECT_EQ(*camera_->GetControl(controls::kAutoExposure), 1);
  EXPECT_EQ(camera_->SetControl(controls::kAutoExposure, 0.5).code(),
            absl::StatusCode::kOutOfRange);
}

TEST_F(V4l2Controls, GainIsInDriverUnitsAndThereIsNoGainDb) {
  ASSERT_TRUE(camera_->SetControl(kGain, 40).ok());
  EXPECT_EQ(Device(V4L2_CID_GAIN), 40);
  EXPECT_EQ(*camera_->GetControl(kGain), 40);
  auto db = camera_->GetControl(controls::kGainDb);
  EXPECT_EQ(db.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Message(db.status()), AllOf(HasSubstr("gain_db"), HasSubstr("gain, frame_rate")));
}

TEST_F(V4l2Controls, ValuesOutsideTheRangeAndUnknownControlsAreRefused) {
  ASSERT_TRUE(camera_->SetControl(controls::kAutoExposure, 0).ok());
  const absl::Status low = camera_->SetControl(controls::kExposureUs, 10);
  EXPECT_EQ(low.code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(Message(low), AllOf(HasSubstr("[300, 204700]"), HasSubstr("us")));
  EXPECT_EQ(camera_->SetControl(kGain, 256).code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(camera_->SetControl("brightness", 1).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(camera_->SetControl(controls::kTriggerMode, 1).code(), absl::StatusCode::kNotFound);
}

TEST_F(V4l2Controls, ExposureChangesTheImage) {
  StreamConfig config;
  config.format = PixelFormat::kMono8;
  ASSERT_TRUE(camera_->Start(config).ok());
  ASSERT_TRUE(camera_->SetControl(controls::kAutoExposure, 0).ok());
  auto mean_at = [this](double exposure_us) {
    EXPECT_TRUE(camera_->SetControl(controls::kExposureUs, exposure_us).ok());
    // Buffers queued before the change still come with the old exposure.
    for (int i = 0; i < 7; ++i) EXPECT_TRUE(camera_->Grab(absl::Seconds(5)).ok());
    auto frame = camera_->Grab(absl::Seconds(5));
    EXPECT_TRUE(frame.ok());
    double sum = 0;
    for (uint8_t v : frame->Bytes()) sum += v;
    return sum / double(frame->size_bytes);
  };
  const double dim = mean_at(2500);
  const double bright = mean_at(10000);
  EXPECT_GT(bright, 2.5 * dim) << "a linear sensor: four times the light";
}

TEST_F(V4l2Controls, TheFrameRateIsSetWithSParm) {
  StreamConfig config;
  config.format = PixelFormat::kYuyv;
  ASSERT_TRUE(camera_->Start(config).ok());
  ASSERT_TRUE(camera_->SetControl(controls::kFrameRate, 15).ok());
  EXPECT_EQ(*camera_->GetControl(controls::kFrameRate), 15);
  EXPECT_EQ(camera_->ActiveConfig().fps, 15);
  std::vector<Frame> frames;
  for (int i = 0; i < 8; ++i) {
    auto frame = camera_->Grab(absl::Seconds(5));
    ASSERT_TRUE(frame.ok()) << frame.status();
    frames.push_back(*std::move(frame));
  }
  const Frame& a = frames[6];  // after the buffers filled at 30 fps
  const Frame& b = frames[7];
  EXPECT_NEAR(
      (b.device_timestamp_ns - a.device_timestamp_ns) / 1e6 / double(b.sequence - a.sequence),
      1000.0 / 15, 5);
  EXPECT_EQ(camera_->SetControl(controls::kFrameRate, 60).code(), absl::StatusCode::kOutOfRange);
}

TEST_F(V4l2Controls, FocusCannotBeSetWhileAutofocusHunts) {
  EXPECT_EQ(*camera_->GetControl(controls::kAutoFocus), 1);
  std::set<double> seen;
  for (int i = 0; i < 20; ++i) {
    seen.insert(*camera_->GetControl(controls::kFocus));
    absl::SleepFor(absl::Milliseconds(20));
  }
  EXPECT_GT(seen.size(), 1u) << "the lens moves by itself";
  const absl::Status status = camera_->SetControl(controls::kFocus, 120);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(Message(status), HasSubstr("set auto_focus to 0 first"));
}

TEST_F(V4l2Controls, FixFocusForCalibrationTurnsAutofocusOffAndHoldsTheLens) {
  ASSERT_TRUE(FixFocusForCalibration(*camera_, 120).ok());
  EXPECT_EQ(Device(V4L2_CID_FOCUS_AUTO), 0);
  EXPECT_EQ(Device(V4L2_CID_FOCUS_ABSOLUTE), 120);
  ASSERT_TRUE(camera_->Start({}).ok());
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(camera_->Grab(absl::Seconds(5)).ok());
    EXPECT_EQ(*camera_->GetControl(controls::kFocus), 120);
  }
  EXPECT_EQ(FixFocusForCalibration(*camera_, 251).code(), absl::StatusCode::kOutOfRange);
}

TEST_F(V4l2Controls, FixFocusWithoutAPositionHoldsTheLensWhereItIs) {
  ASSERT_TRUE(FixFocusForCalibration(*camera_).ok());
  EXPECT_EQ(*camera_->GetControl(controls::kAutoFocus), 0);
  const double held = *camera_->GetControl(controls::kFocus);
  absl::SleepFor(absl::Milliseconds(100));
  EXPECT_EQ(*camera_->GetControl(controls::kFocus), held);
  EXPECT_EQ(Device(V4L2_CID_FOCUS_ABSOLUTE), int32_t(held));
}

TEST(V4l2FixedFocus, ACameraWithoutFocusControlsNeedsNothing) {
  EmulatedRig rig(false);
  EmulatedDeviceSpec spec = WebcamSpec("/dev/video0");
  spec.controls.erase(spec.controls.begin() + 3, spec.controls.end());  // no focus
  ASSERT_TRUE(rig.emulation->AddDevice(spec).ok());
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  EXPECT_TRUE(FixFocusForCalibration(*camera).ok());
  EXPECT_EQ(FixFocusForCalibration(*camera, 100).code(), absl::StatusCode::kNotFound);
}

TEST(V4l2FixedFocus, WorksOnAStreamingGrabber) {
  EmulatedRig rig;
  auto camera = rig.OpenOrDie("v4l2:/dev/video0");
  ASSERT_NE(camera, nullptr);
  auto grabber = Grabber::Start(std::move(camera), {});
  ASSERT_TRUE(grabber.ok()) << grabber.status();
  ASSERT_TRUE(FixFocusForCalibration(**grabber, 50).ok());
  EXPECT_EQ(rig.emulation->ControlValue("/dev/video0", V4L2_CID_FOCUS_ABSOLUTE), 50);
  EXPECT_EQ(*(*grabber)->GetControl(controls::kAutoFocus), 0);
}

}  // namespace
}  // namespace iris::drivers::v4l2
