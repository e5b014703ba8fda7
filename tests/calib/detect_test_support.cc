#include "detect_test_support.h"

#include <gtest/gtest.h>

#include "iris/drivers/camera_uri.h"

namespace iris::calib::testing {

sim::SimScene SceneOrDie(const std::string& uri) {
  auto parsed = drivers::ParseCameraUri(uri);
  EXPECT_TRUE(parsed.ok()) << parsed.status();
  auto scene = sim::SceneFromUri(*parsed);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *scene : sim::SimScene{};
}

std::unique_ptr<sim::Renderer> RendererOrDie(const sim::SimScene& scene) {
  auto renderer = sim::Renderer::Create(scene);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  return renderer.ok() ? *std::move(renderer) : nullptr;
}

cv::Mat ToMat(const drivers::Frame& frame) {
  return cv::Mat(frame.height, frame.width, CV_8U, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride))
      .clone();
}

GreyImage Grey(const cv::Mat& image) {
  return GreyImage{image.cols, image.rows, int(image.step), image.ptr<uint8_t>()};
}

std::map<int, std::array<double, 2>> TruthById(const sim::FrameTruth& truth) {
  std::map<int, std::array<double, 2>> by_id;
  for (const sim::CornerTruth& c : truth.corners) by_id[c.id] = c.pixel;
  return by_id;
}

}  // namespace iris::calib::testing
