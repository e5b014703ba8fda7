#include "iris/geometry/camera_models.h"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/status/status.h"

namespace iris::geometry {

void DieOnInvalidModelId(ModelId id) {
  std::fprintf(stderr, "invalid geometry::ModelId %d: expected one of %s\n", int(id),
               ModelNameList().c_str());
  std::abort();
}

int NumParams(ModelId id) {
  return VisitModel(id, [](auto model) { return decltype(model)::kNumParams; });
}

std::string_view ModelName(ModelId id) {
  return VisitModel(id, [](auto model) { return decltype(model)::kName; });
}

std::span<const std::string_view> ParamNames(ModelId id) {
  return VisitModel(id, [](auto model) {
    return std::span<const std::string_view>(decltype(model)::kParamNames);
  });
}

std::span<const double> DefaultDistortion(ModelId id) {
  return VisitModel(
      id, [](auto model) { return std::span<const double>(decltype(model)::kDefaultDistortion); });
}

std::string ModelNameList() {
  std::string list;
  for (size_t i = 0; i < kModelIds.size(); ++i) {
    if (i > 0) list += i + 1 < kModelIds.size() ? ", " : " or ";
    list += ModelName(kModelIds[i]);
  }
  return list;
}

absl::StatusOr<ModelId> ParseModelName(std::string_view name) {
  for (const ModelId id : kModelIds) {
    if (name == ModelName(id)) return id;
  }
  if (name == "fisheye") return ModelId::kKannalaBrandt4;
  return absl::InvalidArgumentError(
      fmt::format("unknown camera model '{}'; expected {}", name, ModelNameList()));
}

absl::StatusOr<Camera> Camera::Create(ModelId model, int width, int height, double fx, double fy,
                                      double cx, double cy, std::span<const double> distortion) {
  const size_t expected = size_t(NumParams(model) - 4);
  if (distortion.size() != expected) {
    return absl::InvalidArgumentError(fmt::format("model {} takes {} distortion terms, got {}",
                                                  ModelName(model), expected, distortion.size()));
  }
  if (!(fx > 0) || !(fy > 0)) {
    return absl::InvalidArgumentError(
        fmt::format("focal lengths must be positive, got fx={} fy={}", fx, fy));
  }
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("image size must be positive, got {}x{}", width, height));
  }
  Camera camera;
  camera.model = model;
  camera.width = width;
  camera.height = height;
  camera.params[0] = fx;
  camera.params[1] = fy;
  camera.params[2] = cx;
  camera.params[3] = cy;
  for (size_t i = 0; i < distortion.size(); ++i) camera.params[4 + i] = distortion[i];
  return camera;
}

std::optional<std::array<double, 2>> Camera::ImgFromCam(
    const std::array<double, 3>& point_in_cam) const {
  std::array<double, 2> pixel;
  const bool ok = VisitModel(model, [&](auto m) {
    return decltype(m)::ImgFromCam(params.data(), point_in_cam.data(), pixel.data());
  });
  if (!ok) return std::nullopt;
  return pixel;
}

std::optional<std::array<double, 2>> Camera::CamFromImg(const std::array<double, 2>& pixel) const {
  std::array<double, 2> ray;
  const bool ok = VisitModel(model, [&](auto m) {
    return decltype(m)::CamFromImg(params.data(), pixel.data(), ray.data());
  });
  if (!ok) return std::nullopt;
  return ray;
}

}  // namespace iris::geometry
