#include "iris/calib/calibrate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <random>
#include <vector>

#include "iris/calib/quality.h"
#include "synthetic_views.h"

namespace iris::calib {
namespace {

using testing::Checkerboard9x6;

constexpr double kNoisePx = 0.2;
constexpr std::array<double, 5> kNoDistortion{0, 0, 0, 0, 0};

struct Dataset {
  geometry::Camera truth;
  std::vector<ViewObservations> views;
};

// `num_views` tilted views of the 9x6 board, every corner seen, noise 0.2 px.
Dataset MakeDataset(const geometry::Camera& truth, int num_views, uint32_t pose_seed,
                    uint32_t noise_seed, double noise_px = kNoisePx) {
  const auto poses = testing::TiltedPoses(truth, Checkerboard9x6(), num_views, pose_seed);
  std::mt19937 rng(noise_seed);
  return {truth, testing::ObserveViews(truth, Checkerboard9x6(), poses, noise_px, &rng)};
}

CalibrationOptions OptionsFor(const geometry::Camera& truth) {
  CalibrationOptions options;
  options.model = truth.model;
  return options;
}

absl::StatusOr<CalibrationResult> CalibrateDataset(const Dataset& data,
                                                   const CalibrationOptions& options) {
  return Calibrate(Checkerboard9x6(), data.views, data.truth.width, data.truth.height, options);
}

// Every pinhole parameter within `sigmas` reported standard deviations of
// the truth, and within an absolute bound (pixels) for fx fy and cx cy.
void ExpectRecovered(const CalibrationResult& result, const geometry::Camera& truth,
                     double focal_bound_px, double centre_bound_px, double sigmas = 3) {
  ASSERT_EQ(result.param_std.size(), size_t(geometry::NumParams(truth.model)));
  const char* names[] = {"fx", "fy", "cx", "cy"};
  for (int i = 0; i < 4; ++i) {
    const double error = result.camera.params[size_t(i)] - truth.params[size_t(i)];
    const double std = result.param_std[size_t(i)];
    EXPECT_GT(std, 0) << names[i];
    EXPECT_LT(std::abs(error), sigmas * std) << names[i] << " error " << error << " std " << std;
    EXPECT_LT(std::abs(error), i < 2 ? focal_bound_px : centre_bound_px)
        << names[i] << " error " << error;
  }
}

TEST(Calibrate, RecoversPinholeIntrinsics) {
  const Dataset data = MakeDataset(testing::PinholeTruth(), 15, 1, 101);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ExpectRecovered(*result, data.truth, 1.5, 1.5);
  // Residual lengths of N(0, 0.2^2) per axis: rms = 0.2 sqrt(2) less the
  // degrees of freedom taken by the fit.
  EXPECT_NEAR(result->rms_px, kNoisePx * std::sqrt(2.0), 0.02);
  EXPECT_EQ(result->corners_used, 15 * 54);
  EXPECT_EQ(result->outliers, 0);
}

TEST(Calibrate, RecoversRadTan5Intrinsics) {
  const Dataset data = MakeDataset(testing::RadTan5Truth(), 15, 2, 102);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ExpectRecovered(*result, data.truth, 1.5, 2.5);
  EXPECT_NEAR(result->camera.params[4], -0.28, 0.005);  // k1
  EXPECT_NEAR(result->camera.params[5], 0.09, 0.015);   // k2
  for (int i = 4; i < 9; ++i) {
    EXPECT_LT(std::abs(result->camera.params[size_t(i)] - data.truth.params[size_t(i)]),
              3 * result->param_std[size_t(i)])
        << "distortion term " << i - 4;
  }
}

TEST(Calibrate, RecoversKannalaBrandt4Intrinsics) {
  const Dataset data = MakeDataset(testing::KannalaBrandt4Truth(), 15, 3, 103);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ExpectRecovered(*result, data.truth, 1.5, 1.5);
  for (int i = 4; i < 8; ++i) {
    EXPECT_LT(std::abs(result->camera.params[size_t(i)] - data.truth.params[size_t(i)]),
              3 * result->param_std[size_t(i)])
        << "distortion term " << i - 4;
  }
}

TEST(Calibrate, RadTan8GivesALensOfLowerRationalDegreeItsOwnTerms) {
  // The truth's numerator and denominator are quadratics in r^2: times any
  // common (1 + a r^2) they project alike, so the corners alone leave a
  // curve of equally good radtan8 cameras. The solve must still settle on
  // one, and on the truth's own: k3 = k6 = 0, k1 - k4 as the truth has it
  // (the same along the curve), the focal length unmoved. Corner noise as
  // Iris's detector leaves it on rendered images.
  const geometry::Camera truth = testing::RadTan8Truth();
  const CalibrationOptions options = OptionsFor(truth);
  for (uint32_t seed = 1; seed <= 8; ++seed) {
    const Dataset data = MakeDataset(truth, 15, seed, 200 + seed, 0.02);
    absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
    ASSERT_TRUE(result.ok()) << result.status();
    const std::array<double, 16>& params = result->camera.params;
    EXPECT_LT(result->iterations, options.max_iterations) << "seed " << seed;
    EXPECT_NEAR(params[8], 0, 0.02) << "k3, seed " << seed;
    EXPECT_NEAR(params[11], 0, 0.02) << "k6, seed " << seed;
    EXPECT_NEAR(params[4] - params[9], truth.params[4] - truth.params[9], 0.01)
        << "k1 - k4, seed " << seed;
    for (const size_t i : {4, 5, 9, 10}) {
      EXPECT_LT(std::abs(params[i]), 0.5) << "term " << i << ", seed " << seed;
    }
    EXPECT_NEAR(params[0], truth.params[0], 0.3) << "fx, seed " << seed;
    EXPECT_NEAR(params[1], truth.params[1], 0.3) << "fy, seed " << seed;
    EXPECT_LT(result->param_std[4], 1) << "k1's std, seed " << seed;
  }
}

TEST(Calibrate, RadTan8FitsAWideRationalLensWhereTheCornersAre) {
  // Cubic over cubic, no common factor, 600 px focal length: what pins the
  // terms of lower-degree lenses must not bend a lens that needs them all.
  // Noise-free corners, so any error left is that pull's.
  const std::array<double, 8> distortion{2.5, 0.8, 0.0008, -0.0005, 0.02, 2.9, 1.6, 0.15};
  const geometry::Camera truth = *geometry::Camera::Create(geometry::ModelId::kRadTan8, 1280, 960,
                                                           600, 600, 640, 480, distortion);
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    const Dataset data = MakeDataset(truth, 15, seed, 300 + seed, 0.0);
    absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(truth));
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_LT(result->rms_px, 0.01) << "seed " << seed;
    std::vector<Eigen::Vector2d> corners;
    for (const ViewObservations& view : data.views) {
      for (const CornerObservation& corner : view.corners) corners.push_back(corner.pixel);
    }
    const absl::StatusOr<ModelDifference> difference =
        CompareModels(truth, result->camera, SupportedRegionOf(corners, truth));
    ASSERT_TRUE(difference.ok()) << difference.status();
    EXPECT_LT(difference->inside_rms_px, 0.02) << "seed " << seed;
    EXPECT_NEAR(result->camera.params[0], truth.params[0], 0.1) << "fx, seed " << seed;
  }
}

TEST(Calibrate, KeepsPerViewPosesAndPerCornerResiduals) {
  const Dataset data = MakeDataset(testing::PinholeTruth(), 15, 1, 101);
  const auto poses = testing::TiltedPoses(data.truth, Checkerboard9x6(), 15, 1);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->views.size(), 15u);
  for (size_t v = 0; v < 15; ++v) {
    const ViewResult& view = result->views[v];
    EXPECT_EQ(view.name, data.views[v].name);
    ASSERT_EQ(view.residuals.size(), 54u);
    double sum = 0;
    for (size_t c = 0; c < 54; ++c) {
      EXPECT_EQ(view.residuals[c].corner_id, data.views[v].corners[c].corner_id);
      EXPECT_EQ(view.residuals[c].observed, data.views[v].corners[c].pixel);
      sum += view.residuals[c].residual.squaredNorm();
    }
    EXPECT_NEAR(view.rms_px, std::sqrt(sum / 54), 1e-12);
    // Board poses within a millimetre of the truth.
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(view.cam_from_board.translation[size_t(i)], poses[v].translation[size_t(i)],
                  1e-3);
    }
  }
}

TEST(Calibrate, ReportedStdMatchesMonteCarloSpread) {
  // The same 15 poses, 30 noise draws: the spread of fx (and of the other
  // pinhole terms) over the draws is what param_std claims it is.
  constexpr int kDraws = 30;
  const geometry::Camera truth = testing::RadTan5Truth();
  std::vector<std::array<double, 4>> estimates, reported;
  for (int draw = 0; draw < kDraws; ++draw) {
    const Dataset data = MakeDataset(truth, 15, /*pose_seed=*/7, /*noise_seed=*/1000 + draw);
    absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(truth));
    ASSERT_TRUE(result.ok()) << result.status();
    estimates.push_back({result->camera.params[0], result->camera.params[1],
                         result->camera.params[2], result->camera.params[3]});
    reported.push_back(
        {result->param_std[0], result->param_std[1], result->param_std[2], result->param_std[3]});
  }
  const char* names[] = {"fx", "fy", "cx", "cy"};
  for (size_t i = 0; i < 4; ++i) {
    double mean = 0, mean_reported = 0;
    for (int d = 0; d < kDraws; ++d) {
      mean += estimates[size_t(d)][i] / kDraws;
      mean_reported += reported[size_t(d)][i] / kDraws;
    }
    double sum_squares = 0;
    for (int d = 0; d < kDraws; ++d) sum_squares += std::pow(estimates[size_t(d)][i] - mean, 2);
    const double empirical = std::sqrt(sum_squares / (kDraws - 1));
    EXPECT_NEAR(empirical / mean_reported, 1, 0.35)
        << names[i] << ": empirical std " << empirical << " reported " << mean_reported;
    // Unbiased: the mean is within 3 standard errors of the truth.
    EXPECT_LT(std::abs(mean - truth.params[i]), 3 * empirical / std::sqrt(double(kDraws)))
        << names[i] << " mean " << mean;
  }
}

TEST(Calibrate, FlagsDisplacedCornersAsOutliersAndStillMatchesTruth) {
  Dataset data = MakeDataset(testing::RadTan5Truth(), 15, 2, 102);
  // 3% of the corners moved 20 px in a random direction.
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<std::vector<bool>> displaced(data.views.size());
  int num_displaced = 0;
  for (size_t v = 0; v < data.views.size(); ++v) {
    for (CornerObservation& corner : data.views[v].corners) {
      const bool move = unit(rng) < 0.03;
      displaced[v].push_back(move);
      if (!move) continue;
      const double angle = 2 * std::numbers::pi * unit(rng);
      corner.pixel += 20 * Eigen::Vector2d(std::cos(angle), std::sin(angle));
      ++num_displaced;
    }
  }
  ASSERT_GT(num_displaced, 15);

  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  int flagged_displaced = 0, flagged_clean = 0;
  for (size_t v = 0; v < data.views.size(); ++v) {
    for (size_t c = 0; c < data.views[v].corners.size(); ++c) {
      const bool outlier = result->views[v].residuals[c].outlier;
      (displaced[v][c] ? flagged_displaced : flagged_clean) += outlier;
    }
  }
  EXPECT_EQ(flagged_displaced, num_displaced);
  EXPECT_LE(flagged_clean, 2);
  EXPECT_EQ(result->outliers, flagged_displaced + flagged_clean);
  EXPECT_NEAR(result->rms_px, kNoisePx * std::sqrt(2.0), 0.03);
  ExpectRecovered(*result, data.truth, 1.5, 2.5);

  // Without the robust loss and the outlier rounds the same data pull fx off.
  CalibrationOptions plain = OptionsFor(data.truth);
  plain.huber_px = 0;
  plain.outlier_rounds = 0;
  absl::StatusOr<CalibrationResult> naive = CalibrateDataset(data, plain);
  ASSERT_TRUE(naive.ok()) << naive.status();
  EXPECT_GT(naive->rms_px, 1.0);
}

TEST(Calibrate, FixPrincipalPointKeepsItAtTheInitialValue) {
  const Dataset data = MakeDataset(testing::RadTan5Truth(), 15, 2, 102);
  CalibrationOptions options = OptionsFor(data.truth);
  options.fix_principal_point = true;
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  // Without an initial camera: the image centre.
  EXPECT_EQ(result->camera.params[2], 639.5);
  EXPECT_EQ(result->camera.params[3], 479.5);
  EXPECT_EQ(result->param_std[2], 0);
  EXPECT_EQ(result->param_std[3], 0);
  EXPECT_GT(result->param_std[0], 0);

  // With one: its principal point, and then the truth is recovered.
  options.initial_camera = *geometry::Camera::Create(geometry::ModelId::kRadTan5, 1280, 960, 850,
                                                     850, 652.3, 471.8, kNoDistortion);
  result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->camera.params[2], 652.3);
  EXPECT_EQ(result->camera.params[3], 471.8);
  EXPECT_NEAR(result->camera.params[0], 900, 1.5);
}

TEST(Calibrate, FixAspectRatioKeepsFyOverFx) {
  const Dataset data = MakeDataset(testing::RadTan5Truth(), 15, 2, 102);
  CalibrationOptions options = OptionsFor(data.truth);
  options.fix_aspect_ratio = true;
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->camera.params[1], result->camera.params[0]);  // ratio 1 by default
  EXPECT_EQ(result->param_std[1], result->param_std[0]);
  EXPECT_GT(result->param_std[0], 0);

  // An initial camera with the true ratio: kept, and the truth recovered.
  options.initial_camera = *geometry::Camera::Create(geometry::ModelId::kRadTan5, 1280, 960, 880,
                                                     880 * 905.0 / 900, 640, 480, kNoDistortion);
  result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->camera.params[1] / result->camera.params[0], 905.0 / 900, 1e-12);
  EXPECT_NEAR(result->param_std[1] / result->param_std[0], 905.0 / 900, 1e-9);
  ExpectRecovered(*result, data.truth, 1.5, 2.5);
}

TEST(Calibrate, FixedDistortionTermStaysZero) {
  const Dataset data = MakeDataset(testing::RadTan5Truth(), 15, 2, 102);
  CalibrationOptions options = OptionsFor(data.truth);
  options.fixed_distortion = {4};  // k3, which the truth does not use
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->camera.params[8], 0);
  EXPECT_EQ(result->param_std[8], 0);
  EXPECT_GT(result->param_std[7], 0);
  ExpectRecovered(*result, data.truth, 1.5, 2.5);
  // Fewer free terms, a better-determined k2.
  absl::StatusOr<CalibrationResult> free_k3 = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(free_k3.ok());
  EXPECT_LT(result->param_std[5], free_k3->param_std[5]);
}

TEST(Calibrate, MatchesOpenCvCalibrateCameraOnTheSameCorners) {
  Dataset data = MakeDataset(testing::RadTan5Truth(), 25, 4, 104);
  // OpenCV takes float pixels: give both solvers exactly the same numbers.
  for (ViewObservations& view : data.views) {
    for (CornerObservation& corner : view.corners)
      corner.pixel = corner.pixel.cast<float>().cast<double>();
  }
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  const geometry::TargetSpec target = Checkerboard9x6();
  for (const ViewObservations& view : data.views) {
    auto& object = object_points.emplace_back();
    auto& image = image_points.emplace_back();
    for (const CornerObservation& corner : view.corners) {
      const std::array<double, 3> p = target.CornerInBoard(corner.corner_id);
      object.emplace_back(float(p[0]), float(p[1]), float(p[2]));
      image.emplace_back(float(corner.pixel.x()), float(corner.pixel.y()));
    }
  }
  cv::Mat k, dist;
  std::vector<cv::Mat> rvecs, tvecs;
  const double cv_rms = cv::calibrateCamera(
      object_points, image_points, cv::Size(1280, 960), k, dist, rvecs, tvecs, /*flags=*/0,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));

  // The same minimiser: plain least squares, no outlier rounds, the same five
  // radtan terms. Both reach the same minimum, far inside 0.1% of fx.
  CalibrationOptions options = OptionsFor(data.truth);
  options.huber_px = 0;
  options.outlier_rounds = 0;
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->camera.params[0] / k.at<double>(0, 0), 1, 1e-5);
  EXPECT_NEAR(result->camera.params[1] / k.at<double>(1, 1), 1, 1e-5);
  EXPECT_NEAR(result->camera.params[2], k.at<double>(0, 2), 0.01);
  EXPECT_NEAR(result->camera.params[3], k.at<double>(1, 2), 0.01);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(result->camera.params[size_t(4 + i)], dist.at<double>(i), 1e-5)
        << "distortion term " << i;
  }
  EXPECT_NEAR(result->rms_px, cv_rms, 1e-6);
}

TEST(Calibrate, CalibratesFromTwoViewsThroughTheZhangFallback) {
  const Dataset data = MakeDataset(testing::PinholeTruth(), 2, 5, 105);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ExpectRecovered(*result, data.truth, 15, 15);
}

TEST(Calibrate, SkipsViewsWithFewerThanFourCorners) {
  Dataset data = MakeDataset(testing::PinholeTruth(), 5, 1, 101);
  data.views[2].corners.resize(3);
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->views.size(), 5u);
  EXPECT_EQ(result->views[2].corners_used, 0);
  EXPECT_TRUE(result->views[2].residuals.empty());
  EXPECT_TRUE(std::isnan(result->views[2].rms_px));
  EXPECT_EQ(result->views[3].corners_used, 54);
  EXPECT_EQ(result->corners_used, 4 * 54);
}

TEST(Calibrate, CornerIdOutsideTheTargetIsInvalidArgument) {
  Dataset data = MakeDataset(testing::PinholeTruth(), 3, 1, 101);
  data.views[1].corners[5].corner_id = 54;
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("view_1"), std::string::npos) << result.status();
  EXPECT_NE(result.status().message().find("54"), std::string::npos) << result.status();

  data.views[1].corners[5].corner_id = data.views[1].corners[4].corner_id;
  EXPECT_EQ(CalibrateDataset(data, OptionsFor(data.truth)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Calibrate, TooFewUsableViewsIsFailedPrecondition) {
  Dataset data = MakeDataset(testing::PinholeTruth(), 3, 1, 101);
  data.views[1].corners.resize(3);
  data.views[2].corners.clear();
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, OptionsFor(data.truth));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(result.status().message().find("need at least 2 views"), std::string::npos)
      << result.status();
  EXPECT_EQ(Calibrate(Checkerboard9x6(), {}, 1280, 960, {}).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(Calibrate, FrontoParallelViewsAreFailedPrecondition) {
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<geometry::Rigid3> poses;
  for (double roll : {0.0, 0.2, -0.3}) {
    poses.push_back(geometry::Rigid3::FromAngleAxis({0, 0, roll}, {-0.1, -0.05, 0.5}));
  }
  std::mt19937 rng(1);
  const auto views = testing::ObserveViews(truth, Checkerboard9x6(), poses, 0, &rng);
  absl::StatusOr<CalibrationResult> result =
      Calibrate(Checkerboard9x6(), views, 1280, 960, OptionsFor(truth));
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(result.status().message().find("tilt"), std::string::npos) << result.status();
}

TEST(Calibrate, UnobservableIntrinsicsReportInfiniteStd) {
  // Fronto-parallel views from a good initial camera: the solve succeeds but
  // focal length trades against distance, so the std cannot be finite.
  const geometry::Camera truth = testing::PinholeTruth();
  std::vector<geometry::Rigid3> poses;
  for (double roll : {0.0, 0.2, -0.3}) {
    poses.push_back(geometry::Rigid3::FromAngleAxis({0, 0, roll}, {-0.1, -0.05, 0.5}));
  }
  const auto views = testing::ObserveViews(truth, Checkerboard9x6(), poses, 0, nullptr);
  CalibrationOptions options = OptionsFor(truth);
  options.initial_camera = truth;
  absl::StatusOr<CalibrationResult> result =
      Calibrate(Checkerboard9x6(), views, 1280, 960, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(std::isinf(result->param_std[0]));
  EXPECT_EQ(result->param_covariance.size(), 0);
}

TEST(Calibrate, OptionsOutOfRangeAreInvalidArgument) {
  const Dataset data = MakeDataset(testing::PinholeTruth(), 3, 1, 101);
  CalibrationOptions options = OptionsFor(data.truth);
  options.fixed_distortion = {0};  // pinhole has none
  absl::StatusOr<CalibrationResult> result = CalibrateDataset(data, options);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("fixed_distortion index 0"), std::string::npos)
      << result.status();

  options = OptionsFor(data.truth);
  options.initial_camera = testing::RadTan5Truth();
  EXPECT_EQ(CalibrateDataset(data, options).status().code(), absl::StatusCode::kInvalidArgument);

  options = OptionsFor(data.truth);
  options.huber_px = -1;
  EXPECT_EQ(CalibrateDataset(data, options).status().code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(
      Calibrate(Checkerboard9x6(), data.views, 0, 960, OptionsFor(data.truth)).status().code(),
      absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace iris::calib
