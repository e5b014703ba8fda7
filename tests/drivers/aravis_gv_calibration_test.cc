// Calibration over GigE Vision, end to end: Aravis's GigE Vision fake on
// 127.0.0.1 sends the synthetic camera's checkerboard images (GVSP packets
// on loopback), the aravis: backend receives them, OpenCV and Iris find the
// board, and the calibration recovers the synthetic lens.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "absl/time/time.h"
#include "aravis_testing.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/drivers/aravis/aravis_backend.h"
#include "iris/drivers/aravis/testing/fake_gv_camera.h"
#include "iris/drivers/camera_uri.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::drivers::aravis {
namespace {

constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kFx = 520;
constexpr int kFrames = 18;

uint64_t FrameIdOf(uint64_t sequence) { return (sequence - 1) % 65535 + 1; }

TEST(AravisGvCalibration, CalibratesTheSyntheticLensFromFramesSentOverGigEVision) {
  absl::StatusOr<CameraUri> scene_uri = ParseCameraUri(
      "sim:checkerboard?motion=jump&width=640&height=480&fx=520&fy=520&seed=7&noise=1&max_tilt=35");
  ASSERT_TRUE(scene_uri.ok()) << scene_uri.status();
  absl::StatusOr<sim::SimScene> scene = sim::SceneFromUri(*scene_uri);
  ASSERT_TRUE(scene.ok()) << scene.status();
  absl::StatusOr<std::unique_ptr<sim::Renderer>> renderer = sim::Renderer::Create(*scene);
  ASSERT_TRUE(renderer.ok()) << renderer.status();

  absl::StatusOr<std::unique_ptr<FakeGvCamera>> fake = FakeGvCamera::Create();
  ASSERT_TRUE(fake.ok()) << fake.status();
  // The fake renders the view of its frame id: what arrives can be checked
  // against the truth of that id.
  const sim::Renderer* render = renderer->get();
  (*fake)->SetImageSource([render](const FakeFrameRequest& request) {
    if (request.format != PixelFormat::kMono8 || request.width != kWidth ||
        request.height != kHeight) {
      std::memset(request.pixels.data(), 0, request.pixels.size());
      return;
    }
    const Frame image = render->Render(request.frame_id, {request.exposure_us, 0});
    for (int y = 0; y < kHeight; ++y) {
      std::memcpy(request.pixels.data() + size_t(y) * kWidth, image.Row(y), kWidth);
    }
  });

  absl::StatusOr<std::unique_ptr<FrameSource>> source = testing::OpenWithRetry((*fake)->Uri());
  ASSERT_TRUE(source.ok()) << source.status();
  ASSERT_TRUE(
      (*source)
          ->Start({.format = PixelFormat::kMono8, .width = kWidth, .height = kHeight, .fps = 20})
          .ok());

  std::vector<calib::ViewObservations> views;
  int opencv_found = 0;
  double truth_error_sum = 0;
  int truth_corners = 0;
  std::map<uint64_t, bool> seen;
  while (int(seen.size()) < kFrames) {
    absl::StatusOr<Frame> frame = (*source)->Grab(absl::Seconds(3));
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_EQ(frame->width, kWidth);
    ASSERT_EQ(frame->height, kHeight);
    seen[frame->sequence] = true;

    cv::Mat image(kHeight, kWidth, CV_8UC1, const_cast<uint8_t*>(frame->data.get()),
                  size_t(frame->stride));
    std::vector<cv::Point2f> cv_corners;
    if (cv::findChessboardCorners(image, cv::Size(9, 6), cv_corners)) ++opencv_found;

    absl::StatusOr<calib::TargetDetection> detection = calib::DetectTarget(
        scene->target, {frame->width, frame->height, frame->stride, frame->data.get()});
    if (!detection.ok()) continue;
    const sim::FrameTruth truth = sim::TruthForFrame(*scene, FrameIdOf(frame->sequence));
    std::map<int, std::array<double, 2>> truth_by_id;
    for (const sim::CornerTruth& corner : truth.corners) truth_by_id[corner.id] = corner.pixel;
    for (const calib::CornerObservation& corner : detection->corners) {
      auto it = truth_by_id.find(corner.corner_id);
      if (it == truth_by_id.end()) continue;
      truth_error_sum +=
          std::hypot(corner.pixel.x() - it->second[0], corner.pixel.y() - it->second[1]);
      ++truth_corners;
    }
    views.push_back({"gvsp_" + std::to_string(frame->sequence), detection->corners});
  }
  (*source)->Stop();

  EXPECT_GE(opencv_found, 15) << "OpenCV found the board in " << opencv_found << " of " << kFrames;
  ASSERT_GE(views.size(), 15u);
  ASSERT_GT(truth_corners, 0);
  const double mean_truth_error = truth_error_sum / truth_corners;
  EXPECT_LT(mean_truth_error, 0.2) << "corners are not where the frame id's view put them";

  calib::CalibrationOptions options;
  options.model = geometry::ModelId::kRadTan5;
  absl::StatusOr<calib::CalibrationResult> result =
      calib::Calibrate(scene->target, views, kWidth, kHeight, options);
  ASSERT_TRUE(result.ok()) << result.status();
  const double fx = result->camera.params[0];
  std::printf(
      "over GVSP: %zu views, OpenCV found %d boards, corners %.3f px from truth; fx %.2f "
      "(truth %.0f, %.3f%%), rms %.3f px\n",
      views.size(), opencv_found, mean_truth_error, fx, kFx, 100 * std::abs(fx - kFx) / kFx,
      result->rms_px);
  EXPECT_NEAR(fx, kFx, 0.01 * kFx);
  EXPECT_NEAR(result->camera.params[1], kFx, 0.01 * kFx);
}

}  // namespace
}  // namespace iris::drivers::aravis
