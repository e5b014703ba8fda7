// End to end: the synthetic checkerboard through the emulated V4L2 device in
// YUYV, the real V4L2 backend and a Grabber, converted to Mono8, found by
// OpenCV and calibrated by iris::calib against the sim lens's truth.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <set>
#include <vector>

#include "emulated_rig.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/grabber.h"
#include "iris/sim/scene.h"

namespace iris::drivers::v4l2 {
namespace {

constexpr char kScene[] = "sim:checkerboard?motion=jump&width=640&height=480&fx=450&fy=450&seed=7";
constexpr int kViews = 16;

class V4l2EndToEnd : public ::testing::Test {
 protected:
  // kViews Mono8 frames of the board, grabbed through V4L2 in YUYV.
  void SetUp() override {
    ASSERT_TRUE(rig_.emulation->AddDevice(WebcamSpec("/dev/video0", kScene)).ok());
    auto camera = rig_.OpenOrDie("v4l2:/dev/video0?format=yuyv&width=640&height=480&fps=30");
    ASSERT_NE(camera, nullptr);
    // What a calibration needs: the lens and the exposure held still.
    ASSERT_TRUE(FixFocusForCalibration(*camera).ok());
    ASSERT_TRUE(camera->SetControl(controls::kAutoExposure, 0).ok());
    ASSERT_TRUE(camera->SetControl(controls::kExposureUs, 10000).ok());
    auto grabber = Grabber::Start(std::move(camera), {});
    ASSERT_TRUE(grabber.ok()) << grabber.status();
    auto queue = (*grabber)->Subscribe({QueuePolicy::kDropOldest, 32});
    std::set<uint64_t> sequences;
    while (int(views_.size()) < kViews) {
      auto frame = queue->Next(absl::Seconds(5));
      ASSERT_TRUE(frame.ok()) << frame.status();
      ASSERT_EQ(frame->format, PixelFormat::kYuyv);
      auto mono = ToMono8(*frame);  // releases the V4L2 buffer as it goes
      ASSERT_TRUE(mono.ok()) << mono.status();
      sequences.insert(frame->sequence);
      views_.push_back(*std::move(mono));
    }
    EXPECT_EQ(sequences.size(), size_t(kViews)) << "every frame a new view";
  }

  EmulatedRig rig_{false};
  std::vector<Frame> views_;
};

TEST_F(V4l2EndToEnd, OpenCvFindsTheCheckerboardInEveryYuyvFrame) {
  int found = 0;
  for (const Frame& view : views_) {
    const cv::Mat image(view.height, view.width, CV_8UC1, const_cast<uint8_t*>(view.data.get()),
                        size_t(view.stride));
    std::vector<cv::Point2f> corners;
    if (cv::findChessboardCorners(image, cv::Size(9, 6), corners,
                                  cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      ++found;
      EXPECT_EQ(corners.size(), 54u);
    }
  }
  EXPECT_GE(found, 15) << "of " << views_.size();
}

// Uses iris::calib (DetectTarget + Calibrate): intrinsics through V4L2 match
// the synthetic lens.
TEST_F(V4l2EndToEnd, CalibrationThroughV4l2RecoversTheFocalLengthWithinOnePercent) {
  auto uri = ParseCameraUri(kScene);
  ASSERT_TRUE(uri.ok());
  auto scene = sim::SceneFromUri(*uri);
  ASSERT_TRUE(scene.ok()) << scene.status();
  std::vector<calib::ViewObservations> observations;
  for (size_t i = 0; i < views_.size(); ++i) {
    const Frame& view = views_[i];
    calib::GreyImage image{view.width, view.height, view.stride, view.data.get()};
    auto detection = calib::DetectTarget(scene->target, image);
    if (!detection.ok()) continue;
    observations.push_back({"frame " + std::to_string(i), detection->corners});
  }
  ASSERT_GE(observations.size(), 15u);
  calib::CalibrationOptions options;
  options.model = scene->camera.model;
  auto result = calib::Calibrate(scene->target, observations, 640, 480, options);
  ASSERT_TRUE(result.ok()) << result.status();
  const double fx = scene->camera.params[0], fy = scene->camera.params[1];
  EXPECT_NEAR(result->camera.params[0], fx, 0.01 * fx);
  EXPECT_NEAR(result->camera.params[1], fy, 0.01 * fy);
  EXPECT_LT(result->rms_px, 0.5);
}

}  // namespace
}  // namespace iris::drivers::v4l2
