#include "iris/geometry/camera_models.h"

#include <gtest/gtest.h>

#include <array>
#include <numbers>
#include <random>
#include <string_view>
#include <tuple>
#include <vector>

namespace iris::geometry {
namespace {

template <typename Model>
struct ModelCase;

template <>
struct ModelCase<Pinhole> {
  static std::vector<double> Params() { return {900, 905, 640.5, 479.5}; }
};
template <>
struct ModelCase<RadTan5> {
  static std::vector<double> Params() {
    return {900, 905, 640.5, 479.5, -0.28, 0.09, 0.0008, -0.0005, 0.01};
  }
};
template <>
struct ModelCase<RadTan8> {
  static std::vector<double> Params() {
    return {900, 905, 640.5, 479.5, -0.28, 0.09, 0.0008, -0.0005, 0.01, 0.02, -0.01, 0.005};
  }
};
template <>
struct ModelCase<KannalaBrandt4> {
  static std::vector<double> Params() {
    return {700, 701, 640.5, 479.5, 0.02, -0.01, 0.003, -0.001};
  }
};

template <typename Model>
class CameraModelTest : public ::testing::Test {};

using Models = ::testing::Types<Pinhole, RadTan5, RadTan8, KannalaBrandt4>;
TYPED_TEST_SUITE(CameraModelTest, Models);

TYPED_TEST(CameraModelTest, UnprojectInvertsProjectAcrossTheImage) {
  const std::vector<double> params = ModelCase<TypeParam>::Params();
  ASSERT_EQ(params.size(), size_t(TypeParam::kNumParams));
  double worst_px = 0;
  for (double u = 0; u <= 1280; u += 80) {
    for (double v = 0; v <= 960; v += 80) {
      const double pixel[2] = {u, v};
      double ray[2];
      ASSERT_TRUE(TypeParam::CamFromImg(params.data(), pixel, ray)) << u << "," << v;
      const double point[3] = {ray[0] * 2.5, ray[1] * 2.5, 2.5};
      double back[2];
      ASSERT_TRUE(TypeParam::ImgFromCam(params.data(), point, back));
      worst_px = std::max({worst_px, std::abs(back[0] - u), std::abs(back[1] - v)});
    }
  }
  EXPECT_LT(worst_px, 1e-6);
}

TYPED_TEST(CameraModelTest, ProjectRejectsPointsBehindTheCamera) {
  const std::vector<double> params = ModelCase<TypeParam>::Params();
  const double point[3] = {0.1, 0.2, -1.0};
  double pixel[2] = {-7, -7};
  EXPECT_FALSE(TypeParam::ImgFromCam(params.data(), point, pixel));
  EXPECT_EQ(pixel[0], -7);
}

TYPED_TEST(CameraModelTest, OpticalAxisProjectsToPrincipalPoint) {
  const std::vector<double> params = ModelCase<TypeParam>::Params();
  const double point[3] = {0, 0, 3};
  double pixel[2];
  ASSERT_TRUE(TypeParam::ImgFromCam(params.data(), point, pixel));
  EXPECT_DOUBLE_EQ(pixel[0], params[2]);
  EXPECT_DOUBLE_EQ(pixel[1], params[3]);
}

TEST(RadTan5, MatchesOpenCvFormulaAtAKnownPoint) {
  // Hand-evaluated OpenCV radial-tangential model at x=0.3, y=-0.2.
  const double k1 = -0.28, k2 = 0.09, p1 = 0.0008, p2 = -0.0005, k3 = 0.01;
  const double params[9] = {900, 905, 640, 480, k1, k2, p1, p2, k3};
  const double x = 0.3, y = -0.2, r2 = x * x + y * y;
  const double radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  const double point[3] = {x, y, 1};
  double pixel[2];
  ASSERT_TRUE(RadTan5::ImgFromCam(params, point, pixel));
  EXPECT_NEAR(pixel[0], 900 * xd + 640, 1e-9);
  EXPECT_NEAR(pixel[1], 905 * yd + 480, 1e-9);
}

TEST(RadTan8, EqualsRadTan5WhenTheDenominatorIsOne) {
  const double five[9] = {900, 905, 640, 480, -0.28, 0.09, 0.0008, -0.0005, 0.01};
  const double eight[12] = {900, 905, 640, 480, -0.28, 0.09, 0.0008, -0.0005, 0.01, 0, 0, 0};
  const double point[3] = {0.4, -0.3, 1};
  double a[2], b[2];
  ASSERT_TRUE(RadTan5::ImgFromCam(five, point, a));
  ASSERT_TRUE(RadTan8::ImgFromCam(eight, point, b));
  EXPECT_DOUBLE_EQ(a[0], b[0]);
  EXPECT_DOUBLE_EQ(a[1], b[1]);
}

TEST(KannalaBrandt4, MapsAngleNotTangentForZeroDistortion) {
  // With k = 0 the equidistant model puts a ray at angle theta at f * theta.
  const double params[8] = {500, 500, 0, 0, 0, 0, 0, 0};
  const double point[3] = {1, 0, 1};  // 45 degrees
  double pixel[2];
  ASSERT_TRUE(KannalaBrandt4::ImgFromCam(params, point, pixel));
  EXPECT_NEAR(pixel[0], 500 * std::numbers::pi / 4, 1e-9);
  EXPECT_NEAR(pixel[1], 0, 1e-12);
}

TEST(Camera, CreateRejectsWrongDistortionCount) {
  const std::array<double, 4> four{0, 0, 0, 0};
  auto camera = Camera::Create(ModelId::kRadTan5, 640, 480, 500, 500, 320, 240, four);
  ASSERT_FALSE(camera.ok());
  EXPECT_EQ(camera.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(camera.status().message().find("5 distortion terms"), std::string::npos);
}

TEST(Camera, RoundTripsThroughRuntimeDispatch) {
  const std::array<double, 4> dist{0.01, -0.002, 0.0005, 0};
  auto camera = Camera::Create(ModelId::kKannalaBrandt4, 1280, 960, 420, 420, 640, 480, dist);
  ASSERT_TRUE(camera.ok());
  auto ray = camera->CamFromImg({100.0, 850.0});
  ASSERT_TRUE(ray.has_value());
  auto pixel = camera->ImgFromCam({(*ray)[0], (*ray)[1], 1.0});
  ASSERT_TRUE(pixel.has_value());
  EXPECT_NEAR((*pixel)[0], 100.0, 1e-6);
  EXPECT_NEAR((*pixel)[1], 850.0, 1e-6);
}

TEST(ModelNames, ParseEveryNameAndRejectOthers) {
  EXPECT_EQ(*ParseModelName("pinhole"), ModelId::kPinhole);
  EXPECT_EQ(*ParseModelName("radtan5"), ModelId::kRadTan5);
  EXPECT_EQ(*ParseModelName("radtan8"), ModelId::kRadTan8);
  EXPECT_EQ(*ParseModelName("kb4"), ModelId::kKannalaBrandt4);
  EXPECT_EQ(*ParseModelName("fisheye"), ModelId::kKannalaBrandt4);
  auto bad = ParseModelName("brown");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("expected pinhole, radtan5, radtan8 or kb4"),
            std::string::npos);
}

TYPED_TEST(CameraModelTest, NameRoundTripsThroughTheParser) {
  const auto parsed = ParseModelName(TypeParam::kName);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(*parsed, TypeParam::kId);
  EXPECT_EQ(ModelName(TypeParam::kId), TypeParam::kName);
}

TYPED_TEST(CameraModelTest, RuntimeMetadataIsTheModelTypes) {
  const ModelId id = TypeParam::kId;
  EXPECT_EQ(NumParams(id), TypeParam::kNumParams);
  ASSERT_EQ(ParamNames(id).size(), size_t(NumParams(id)));
  for (size_t i = 0; i < ParamNames(id).size(); ++i) {
    EXPECT_EQ(ParamNames(id)[i], TypeParam::kParamNames[i]);
  }
  EXPECT_EQ(std::vector<std::string_view>(ParamNames(id).begin(), ParamNames(id).begin() + 4),
            (std::vector<std::string_view>{"fx", "fy", "cx", "cy"}));
  ASSERT_EQ(DefaultDistortion(id).size(), size_t(NumParams(id) - 4));
  for (size_t i = 0; i < DefaultDistortion(id).size(); ++i) {
    EXPECT_EQ(DefaultDistortion(id)[i], TypeParam::kDefaultDistortion[i]);
  }
  EXPECT_FALSE(TypeParam::kRosDistortionModel.empty());
}

TYPED_TEST(CameraModelTest, DefaultDistortionMakesAValidCamera) {
  const auto camera = Camera::Create(TypeParam::kId, 1280, 960, 900, 900, 639.5, 479.5,
                                     DefaultDistortion(TypeParam::kId));
  ASSERT_TRUE(camera.ok()) << camera.status();
  // The default is a mild lens: unprojecting a pixel near the image corner works.
  const auto ray = camera->CamFromImg({20, 20});
  ASSERT_TRUE(ray.has_value());
  const auto pixel = camera->ImgFromCam({(*ray)[0], (*ray)[1], 1});
  ASSERT_TRUE(pixel.has_value());
  EXPECT_NEAR((*pixel)[0], 20, 1e-6);
  EXPECT_NEAR((*pixel)[1], 20, 1e-6);
}

TEST(ModelNames, EveryModelIsListedOnceInIdOrder) {
  ASSERT_EQ(kModelIds.size(), std::tuple_size_v<AllModels>);
  for (size_t i = 0; i < kModelIds.size(); ++i) EXPECT_EQ(int(kModelIds[i]), int(i));
  EXPECT_EQ(ModelNameList(), "pinhole, radtan5, radtan8 or kb4");
}

TEST(ModelNames, RosNamesAreCameraInfos) {
  EXPECT_EQ(Pinhole::kRosDistortionModel, "plumb_bob");
  EXPECT_EQ(RadTan5::kRosDistortionModel, "plumb_bob");
  EXPECT_EQ(RadTan8::kRosDistortionModel, "rational_polynomial");
  EXPECT_EQ(KannalaBrandt4::kRosDistortionModel, "equidistant");
}

TEST(VisitModelDeathTest, AnIdThatNamesNoModelDies) {
  const ModelId invalid = ModelId(kModelIds.size());
  EXPECT_DEATH(NumParams(invalid), "invalid geometry::ModelId 4");
  EXPECT_DEATH(VisitModel(ModelId(-1), [](auto model) { return decltype(model)::kNumParams; }),
               "invalid geometry::ModelId -1");
}

}  // namespace
}  // namespace iris::geometry
