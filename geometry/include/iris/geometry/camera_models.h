// Lens models: pinhole intrinsics plus distortion, as static templates on
// the scalar type so that Ceres can differentiate them.
//
// Conventions (docs/CONVENTIONS.md): camera axes x right, y down, z forward;
// pixel (0,0) is the centre of the top-left pixel. A model maps a point in
// the camera frame to a pixel (`ImgFromCam`) and a pixel back to the ray
// through it at z = 1 (`CamFromImg`).
//
// Parameters are laid out as OpenCV orders them:
//   pinhole : fx fy cx cy
//   radtan5 : fx fy cx cy k1 k2 p1 p2 k3          (cv::calibrateCamera)
//   radtan8 : fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 (CALIB_RATIONAL_MODEL)
//   kb4     : fx fy cx cy k1 k2 k3 k4             (cv::fisheye)
//
// Each model type describes itself, and every list of models (names,
// messages, exports) is made from these members through AllModels:
//   kId, kName            the runtime id and the name ParseModelName reads
//   kRosDistortionModel   ROS camera_info's distortion_model
//   kParamNames           the names of the kNumParams parameters, in order
//   kDefaultDistortion    a mild lens of the kind (the simulator's default)
//
// WARNING: `ImgFromCam` expects z > 0. For points behind the camera it
// returns false and leaves the outputs untouched.
#pragma once

#include <array>
#include <cmath>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>

#include "absl/status/statusor.h"

namespace iris::geometry {

enum class ModelId { kPinhole, kRadTan5, kRadTan8, kKannalaBrandt4 };

struct PinholeModel {
  static constexpr ModelId kId = ModelId::kPinhole;
  static constexpr std::string_view kName = "pinhole";
  static constexpr std::string_view kRosDistortionModel = "plumb_bob";  // five zero terms
  static constexpr int kNumParams = 4;
  static constexpr int kNumDistortion = 0;
  static constexpr auto kParamNames = std::to_array<std::string_view>({"fx", "fy", "cx", "cy"});
  static constexpr std::array<double, 0> kDefaultDistortion{};

  // Normalised image coordinates (x/z, y/z) -> distorted normalised coords.
  template <typename T>
  static void Distort(const T* /*dist*/, T x, T y, T* xd, T* yd) {
    *xd = x;
    *yd = y;
  }
};

struct RadTan5Model {
  static constexpr ModelId kId = ModelId::kRadTan5;
  static constexpr std::string_view kName = "radtan5";
  static constexpr std::string_view kRosDistortionModel = "plumb_bob";
  static constexpr int kNumParams = 9;
  static constexpr int kNumDistortion = 5;
  static constexpr auto kParamNames =
      std::to_array<std::string_view>({"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"});
  static constexpr auto kDefaultDistortion = std::to_array({-0.12, 0.03, 0.0, 0.0, 0.0});

  template <typename T>
  static void Distort(const T* dist, T x, T y, T* xd, T* yd) {
    const T& k1 = dist[0];
    const T& k2 = dist[1];
    const T& p1 = dist[2];
    const T& p2 = dist[3];
    const T& k3 = dist[4];
    const T r2 = x * x + y * y;
    const T radial = T(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    *xd = x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    *yd = y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
  }
};

// OpenCV's rational model: the radial factor is a ratio of cubics in r^2.
// WARNING: it fits well where corners were seen and can run wild beyond.
struct RadTan8Model {
  static constexpr ModelId kId = ModelId::kRadTan8;
  static constexpr std::string_view kName = "radtan8";
  static constexpr std::string_view kRosDistortionModel = "rational_polynomial";
  static constexpr int kNumParams = 12;
  static constexpr int kNumDistortion = 8;
  static constexpr auto kParamNames = std::to_array<std::string_view>(
      {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"});
  static constexpr auto kDefaultDistortion =
      std::to_array({-0.12, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0});

  template <typename T>
  static void Distort(const T* dist, T x, T y, T* xd, T* yd) {
    const T& p1 = dist[2];
    const T& p2 = dist[3];
    const T r2 = x * x + y * y;
    const T numerator = T(1) + r2 * (dist[0] + r2 * (dist[1] + r2 * dist[4]));
    const T denominator = T(1) + r2 * (dist[5] + r2 * (dist[6] + r2 * dist[7]));
    const T radial = numerator / denominator;
    *xd = x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    *yd = y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
  }
};

struct KannalaBrandt4Model {
  static constexpr ModelId kId = ModelId::kKannalaBrandt4;
  static constexpr std::string_view kName = "kb4";
  static constexpr std::string_view kRosDistortionModel = "equidistant";
  static constexpr int kNumParams = 8;
  static constexpr int kNumDistortion = 4;
  static constexpr auto kParamNames =
      std::to_array<std::string_view>({"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"});
  static constexpr auto kDefaultDistortion = std::to_array({0.02, -0.005, 0.001, 0.0});

  template <typename T>
  static void Distort(const T* dist, T x, T y, T* xd, T* yd) {
    using std::atan;
    using std::sqrt;
    const T r2 = x * x + y * y;
    // Near the axis theta_d / r -> 1; avoid 0/0 (and a NaN derivative).
    if (r2 < T(1e-16)) {
      *xd = x;
      *yd = y;
      return;
    }
    const T r = sqrt(r2);
    const T theta = atan(r);
    const T theta2 = theta * theta;
    const T theta_d =
        theta *
        (T(1) + theta2 * (dist[0] + theta2 * (dist[1] + theta2 * (dist[2] + theta2 * dist[3]))));
    const T scale = theta_d / r;
    *xd = x * scale;
    *yd = y * scale;
  }
};

// Projection shared by every model: distortion on normalised coordinates,
// then the pinhole matrix [fx 0 cx; 0 fy cy].
template <typename Model>
struct CameraModel : Model {
  static_assert(Model::kParamNames.size() == size_t(Model::kNumParams));
  static_assert(Model::kDefaultDistortion.size() == size_t(Model::kNumDistortion));
  static_assert(Model::kNumParams == 4 + Model::kNumDistortion);

  template <typename T>
  static bool ImgFromCam(const T* params, const T* point_in_cam, T* pixel) {
    if (!(point_in_cam[2] > T(0))) return false;
    const T x = point_in_cam[0] / point_in_cam[2];
    const T y = point_in_cam[1] / point_in_cam[2];
    T xd, yd;
    Model::Distort(params + 4, x, y, &xd, &yd);
    pixel[0] = params[0] * xd + params[2];
    pixel[1] = params[1] * yd + params[3];
    return true;
  }

  // Pixel -> (x, y) of the ray (x, y, 1). Gauss-Newton on the distortion
  // with a numeric Jacobian; false when it does not converge (a pixel outside
  // the region where the distortion is invertible).
  static bool CamFromImg(const double* params, const double* pixel, double* ray_xy) {
    const double xd = (pixel[0] - params[2]) / params[0];
    const double yd = (pixel[1] - params[3]) / params[1];
    double x = xd;
    double y = yd;
    for (int iter = 0; iter < 50; ++iter) {
      double fx, fy;
      Model::Distort(params + 4, x, y, &fx, &fy);
      const double ex = fx - xd;
      const double ey = fy - yd;
      if (ex * ex + ey * ey < 1e-24) break;
      constexpr double kStep = 1e-7;
      double ax, ay, bx, by;
      Model::Distort(params + 4, x + kStep, y, &ax, &ay);
      Model::Distort(params + 4, x, y + kStep, &bx, &by);
      const double j00 = (ax - fx) / kStep, j10 = (ay - fy) / kStep;
      const double j01 = (bx - fx) / kStep, j11 = (by - fy) / kStep;
      const double det = j00 * j11 - j01 * j10;
      if (!(std::abs(det) > 1e-12)) return false;
      x -= (j11 * ex - j01 * ey) / det;
      y -= (-j10 * ex + j00 * ey) / det;
    }
    double cx, cy;
    Model::Distort(params + 4, x, y, &cx, &cy);
    const double residual_px = std::hypot((cx - xd) * params[0], (cy - yd) * params[1]);
    if (!(residual_px < 1e-6)) return false;
    ray_xy[0] = x;
    ray_xy[1] = y;
    return true;
  }
};

using Pinhole = CameraModel<PinholeModel>;
using RadTan5 = CameraModel<RadTan5Model>;
using RadTan8 = CameraModel<RadTan8Model>;
using KannalaBrandt4 = CameraModel<KannalaBrandt4Model>;

// Every model, in ModelId order: the one list VisitModel and the lists of
// names are made from. A new model goes here and into ModelId.
using AllModels = std::tuple<Pinhole, RadTan5, RadTan8, KannalaBrandt4>;

// A ModelId that names no model (an integer cast to one): prints it and
// aborts, as a failed CHECK does. A programmer error, never a user's.
[[noreturn]] void DieOnInvalidModelId(ModelId id);

namespace internal {

template <size_t I, typename F>
decltype(auto) VisitModelFrom(ModelId id, F&& f) {
  using Model = std::tuple_element_t<I, AllModels>;
  static_assert(Model::kId == ModelId(I), "AllModels must follow ModelId's order");
  if constexpr (I + 1 < std::tuple_size_v<AllModels>) {
    if (id == Model::kId) return std::forward<F>(f)(Model{});
    return VisitModelFrom<I + 1>(id, std::forward<F>(f));
  } else {
    if (id == Model::kId) return std::forward<F>(f)(Model{});
    DieOnInvalidModelId(id);
  }
}

}  // namespace internal

// The only place that turns a ModelId into a model type: calls f with a
// default-constructed CameraModel of `id`. Dies (DieOnInvalidModelId) on an
// id that names no model.
template <typename F>
decltype(auto) VisitModel(ModelId id, F&& f) {
  return internal::VisitModelFrom<0>(id, std::forward<F>(f));
}

// Every ModelId, in order.
inline constexpr auto kModelIds = std::apply(
    [](auto... model) { return std::array<ModelId, sizeof...(model)>{decltype(model)::kId...}; },
    AllModels{});

// The model's members (above), through VisitModel.
int NumParams(ModelId id);
std::string_view ModelName(ModelId id);
std::span<const std::string_view> ParamNames(ModelId id);
std::span<const double> DefaultDistortion(ModelId id);
// "pinhole, radtan5, radtan8 or kb4": every model's name, for messages.
std::string ModelNameList();
// Any model's name (kName), or "fisheye" for kb4; InvalidArgument naming
// every model otherwise.
absl::StatusOr<ModelId> ParseModelName(std::string_view name);

// A model with its parameters, for code that chooses the model at run time.
struct Camera {
  ModelId model = ModelId::kPinhole;
  int width = 0;
  int height = 0;
  // fx fy cx cy then the model's distortion terms (NumParams(model) values).
  std::array<double, 16> params{};

  std::span<const double> Params() const { return {params.data(), size_t(NumParams(model))}; }
  std::span<const double> Distortion() const {
    return {params.data() + 4, size_t(NumParams(model) - 4)};
  }
  // Builds a camera, checking the number of distortion terms for the model.
  static absl::StatusOr<Camera> Create(ModelId model, int width, int height, double fx, double fy,
                                       double cx, double cy, std::span<const double> distortion);

  std::optional<std::array<double, 2>> ImgFromCam(const std::array<double, 3>& point_in_cam) const;
  std::optional<std::array<double, 2>> CamFromImg(const std::array<double, 2>& pixel) const;
};

}  // namespace iris::geometry
