// Projects a point with a model chosen by name: iris::geometry's headers and
// its compiled code, from the installed package.
#include <cstdio>

#include "iris/geometry/camera_models.h"

int main() {
  const auto model = iris::geometry::ParseModelName("radtan5");
  if (!model.ok()) return 1;
  const double distortion[] = {0.1, -0.05, 0.0, 0.0, 0.0};
  const auto camera =
      iris::geometry::Camera::Create(*model, 640, 480, 500, 500, 320, 240, distortion);
  if (!camera.ok()) return 1;
  const auto pixel = camera->ImgFromCam({0.0, 0.0, 1.0});
  if (!pixel || (*pixel)[0] != 320 || (*pixel)[1] != 240) return 1;
  std::printf("principal point at %.1f %.1f\n", (*pixel)[0], (*pixel)[1]);
  return 0;
}
