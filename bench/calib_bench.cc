// Calibration accuracy and speed, Iris beside OpenCV on identical input.
//
// Each section prints a table and a ratio (Iris / OpenCV, or empirical / bound):
//   1. solve time on identical corners, 25 views x 54 corners, and growth with views;
//   2. accuracy per model on simulated corners with known truth: intrinsics
//      and the projection error over the whole image (true vs estimated lens);
//   3. the spread of the estimates over repeated noise draws against the
//      Cramer-Rao bound from the Jacobian at the truth;
//   4. per model, from rendered images: Iris's detector and solver, OpenCV's
//      (findChessboardCorners + cornerSubPix, then calibrateCamera or
//      fisheye::calibrate) and the noise floor (Iris's solver on the true
//      corners plus noise at Iris's measured detector accuracy), compared
//      with the true lens over the whole image and over the part the views
//      cover; and, from the same draws at OpenCV's corner accuracy, the
//      chance per set that Iris comes out worse than OpenCV.
//
//   iris_calib_bench [--quick] [--section N]   (N = 1..4; default all)
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <map>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <random>
#include <tuple>
#include <vector>

#include "bench_support.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/calib/quality.h"
#include "iris/drivers/camera_uri.h"
#include "iris/geometry/camera_models.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::bench {
namespace {

using geometry::Camera;
using geometry::ModelId;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// The simulator's exact corners of views 0..count-1, plus N(0, sigma^2) noise.
struct Views {
  std::vector<sim::FrameTruth> truth;
  std::vector<calib::ViewObservations> observed;
};

Views MakeViews(const sim::SimScene& scene, int count, double sigma, std::mt19937* rng) {
  Views views;
  std::normal_distribution<double> noise(0.0, sigma);
  for (int i = 0; i < count; ++i) {
    sim::FrameTruth truth = sim::TruthForFrame(scene, uint64_t(i));
    calib::ViewObservations view;
    view.name = fmt::format("view_{}", i);
    for (const auto& corner : truth.corners) {
      view.corners.push_back({corner.id, Eigen::Vector2d(corner.pixel[0] + noise(*rng),
                                                         corner.pixel[1] + noise(*rng))});
    }
    views.truth.push_back(std::move(truth));
    views.observed.push_back(std::move(view));
  }
  return views;
}

void ToOpenCv(const sim::SimScene& scene, const std::vector<calib::ViewObservations>& views,
              std::vector<std::vector<cv::Point3f>>* object,
              std::vector<std::vector<cv::Point2f>>* image) {
  for (const auto& view : views) {
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> p;
    for (const auto& corner : view.corners) {
      const auto point = scene.target.CornerInBoard(corner.corner_id);
      o.emplace_back(float(point[0]), float(point[1]), float(point[2]));
      p.emplace_back(float(corner.pixel.x()), float(corner.pixel.y()));
    }
    object->push_back(std::move(o));
    image->push_back(std::move(p));
  }
}

struct OpenCvResult {
  Camera camera;
  double rms_px = 0;  // OpenCV's reprojection RMS of its solution
  double seconds = 0;
};

// OpenCV's own calibration of the same corners, with the flags that make it
// fit the same model as Iris.
OpenCvResult OpenCvCalibrate(const sim::SimScene& scene,
                             const std::vector<calib::ViewObservations>& views, ModelId model) {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  ToOpenCv(scene, views, &object, &image);
  const cv::Size size(scene.camera.width, scene.camera.height);
  OpenCvResult result;
  cv::Mat K, D;
  std::vector<cv::Mat> rvecs, tvecs;
  const auto start = std::chrono::steady_clock::now();
  std::vector<double> distortion;
  if (model == ModelId::kKannalaBrandt4) {
    std::vector<std::vector<cv::Point3d>> object_d;
    std::vector<std::vector<cv::Point2d>> image_d;
    for (size_t v = 0; v < object.size(); ++v) {
      object_d.emplace_back(object[v].begin(), object[v].end());
      image_d.emplace_back(image[v].begin(), image[v].end());
    }
    cv::Matx33d k;
    cv::Vec4d d;
    result.rms_px = cv::fisheye::calibrate(
        object_d, image_d, size, k, d, rvecs, tvecs,
        cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-10));
    K = cv::Mat(k);
    distortion = {d[0], d[1], d[2], d[3]};
  } else {
    int flags = 0;
    if (model == ModelId::kPinhole) {
      flags = cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST;
    } else if (model == ModelId::kRadTan8) {
      flags = cv::CALIB_RATIONAL_MODEL;
    }
    result.rms_px = cv::calibrateCamera(object, image, size, K, D, rvecs, tvecs, flags);
    const int n = geometry::NumParams(model) - 4;
    for (int i = 0; i < n; ++i) distortion.push_back(D.at<double>(i));
  }
  result.seconds = Seconds(start);
  auto camera =
      Camera::Create(model, size.width, size.height, K.at<double>(0, 0), K.at<double>(1, 1),
                     K.at<double>(0, 2), K.at<double>(1, 2), distortion);
  result.camera = *camera;
  return result;
}

calib::CalibrationResult IrisCalibrate(const sim::SimScene& scene,
                                       const std::vector<calib::ViewObservations>& views,
                                       ModelId model, bool covariance) {
  calib::CalibrationOptions options;
  options.model = model;
  options.compute_covariance = covariance;
  auto result =
      calib::Calibrate(scene.target, views, scene.camera.width, scene.camera.height, options);
  if (!result.ok()) {
    fmt::print(stderr, "calibration failed: {}\n", std::string(result.status().message()));
    std::exit(1);
  }
  return *result;
}

// RMS and max pixel distance, over a grid of the whole image, between where
// the true lens and the estimated one put the same ray.
struct ProjectionError {
  double rms = 0;
  double max = 0;
};

ProjectionError ImageProjectionError(const Camera& truth, const Camera& estimate) {
  double sum = 0, worst = 0;
  int n = 0;
  for (int v = 0; v <= 20; ++v) {
    for (int u = 0; u <= 20; ++u) {
      const std::array<double, 2> pixel{u * (truth.width - 1) / 20.0,
                                        v * (truth.height - 1) / 20.0};
      auto ray = truth.CamFromImg(pixel);
      if (!ray) continue;
      auto projected = estimate.ImgFromCam({(*ray)[0], (*ray)[1], 1.0});
      if (!projected) continue;
      const double e = std::hypot((*projected)[0] - pixel[0], (*projected)[1] - pixel[1]);
      sum += e * e;
      worst = std::max(worst, e);
      ++n;
    }
  }
  return {std::sqrt(sum / std::max(n, 1)), worst};
}

void SolveTime(bool quick) {
  fmt::print("\n== 1. Solve time on identical corners (radtan5, sigma 0.2 px) ==\n");
  const sim::SimScene scene = SceneOrExit(
      "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=11&max_"
      "tilt=45");
  std::mt19937 rng(1);
  fmt::print("{:>6} {:>8} {:>14} {:>14} {:>14} {:>10} {:>11}\n", "views", "corners", "Iris ms",
             "Iris+cov ms", "OpenCV ms", "ratio", "iterations");
  for (int count : {25, 50, 100, 200, 500}) {
    if (quick && count > 100) break;
    const Views views = MakeViews(scene, count, 0.2, &rng);
    int corners = 0;
    for (const auto& v : views.observed) corners += int(v.corners.size());
    const int repeats = count <= 50 ? 9 : 3;
    std::vector<double> iris, iris_cov, opencv;
    int iterations = 0;
    for (int r = 0; r < repeats; ++r) {
      const calib::CalibrationResult result =
          IrisCalibrate(scene, views.observed, ModelId::kRadTan5, false);
      iris.push_back(result.solve_seconds);
      iterations = result.iterations;
      iris_cov.push_back(
          IrisCalibrate(scene, views.observed, ModelId::kRadTan5, true).solve_seconds);
    }
    const bool run_opencv = count <= 200;
    if (run_opencv) {
      for (int r = 0; r < (count <= 50 ? repeats : 1); ++r) {
        opencv.push_back(OpenCvCalibrate(scene, views.observed, ModelId::kRadTan5).seconds);
      }
    }
    const double ours = Median(iris) * 1e3;
    const double theirs = run_opencv ? Median(opencv) * 1e3 : 0;
    fmt::print("{:>6} {:>8} {:>14.2f} {:>14.2f} {:>14} {:>10} {:>11}\n", count, corners, ours,
               Median(iris_cov) * 1e3, run_opencv ? fmt::format("{:.2f}", theirs) : "-",
               run_opencv ? fmt::format("{:.3f}x", ours / theirs) : "-", iterations);
  }
  fmt::print(
      "ratio = Iris time / cv::calibrateCamera time (lower is faster); iterations = Iris's "
      "Levenberg-Marquardt iterations over its solves\n");
}

// The simulated lenses of sections 2 and 4, one per model (scene URIs without
// a seed); kb4 is a wide fisheye-like lens.
struct Lens {
  ModelId model;
  std::string uri;
};

const std::vector<Lens>& Lenses() {
  static const std::vector<Lens> lenses = {
      {ModelId::kPinhole, "sim:checkerboard?motion=jump&model=pinhole"},
      {ModelId::kRadTan5,
       "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0"},
      {ModelId::kRadTan8,
       "sim:checkerboard?motion=jump&model=radtan8&dist=-0.28,0.09,0.0008,-0.0005,0,0.05,0.01,0"},
      {ModelId::kKannalaBrandt4,
       "sim:checkerboard?motion=jump&model=kb4&fx=500&fy=500&dist=0.05,-0.02,0.004,-0.001&max_tilt="
       "50"},
  };
  return lenses;
}

// How far an estimated lens is from the true one: the intrinsics, and the
// projection error (CompareModels) over the region the views cover and over
// the whole image.
struct LensError {
  std::array<double, 4> intrinsics{};  // |fx - fx_true|, |fy - ..|, |cx - ..|, |cy - ..|
  double covered_rms_px = 0;
  double whole_rms_px = 0;
};

LensError CompareWithTruth(const Camera& truth, const Camera& estimate,
                           const calib::SupportedRegion& covered) {
  const absl::StatusOr<calib::ModelDifference> d = calib::CompareModels(truth, estimate, covered);
  if (!d.ok()) {
    fmt::print(stderr, "CompareModels: {}\n", std::string(d.status().message()));
    std::exit(1);
  }
  LensError error;
  for (int i = 0; i < 4; ++i) error.intrinsics[i] = std::abs(estimate.params[i] - truth.params[i]);
  error.covered_rms_px = d->inside_rms_px;
  const double n = d->samples_inside + d->samples_outside;
  error.whole_rms_px = std::sqrt((d->inside_rms_px * d->inside_rms_px * d->samples_inside +
                                  d->outside_rms_px * d->outside_rms_px * d->samples_outside) /
                                 std::max(n, 1.0));
  return error;
}

void Accuracy(bool quick) {
  fmt::print(
      "\n== 2. Accuracy per model, 25 views, truth corners + N(0, 0.3^2) px, mean over trials "
      "==\n");
  const int trials = quick ? 3 : 10;
  fmt::print("{:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>8} {:>11} {:>12} {:>12}\n", "model", "solver",
             "|dfx|", "|dfy|", "|dcx|", "|dcy|", "fit rms", "covered px", "proj rms px",
             "proj max px");
  for (size_t l = 0; l < Lenses().size(); ++l) {
    const Lens& c = Lenses()[l];
    const sim::SimScene scene = SceneOrExit(fmt::format("{}&seed={}", c.uri, 21 + l));
    std::mt19937 rng(7);
    std::array<double, 8> iris{}, opencv{};
    for (int t = 0; t < trials; ++t) {
      const Views views = MakeViews(scene, 25, 0.3, &rng);
      std::vector<Eigen::Vector2d> corners_seen;
      for (const sim::FrameTruth& truth : views.truth) {
        for (const auto& corner : truth.corners) {
          corners_seen.emplace_back(corner.pixel[0], corner.pixel[1]);
        }
      }
      const calib::SupportedRegion covered = calib::SupportedRegionOf(corners_seen, scene.camera);
      const calib::CalibrationResult our_result =
          IrisCalibrate(scene, views.observed, c.model, false);
      const OpenCvResult their_result = OpenCvCalibrate(scene, views.observed, c.model);
      iris[7] += our_result.rms_px;
      opencv[7] += their_result.rms_px;
      const Camera& ours = our_result.camera;
      const Camera& theirs = their_result.camera;
      for (auto [camera, sums] : {std::pair{&ours, &iris}, std::pair{&theirs, &opencv}}) {
        for (int i = 0; i < 4; ++i)
          (*sums)[i] += std::abs(camera->params[i] - scene.camera.params[i]);
        (*sums)[4] += CompareWithTruth(scene.camera, *camera, covered).covered_rms_px;
        const ProjectionError e = ImageProjectionError(scene.camera, *camera);
        (*sums)[5] += e.rms;
        (*sums)[6] += e.max;
      }
    }
    for (auto [name, sums] : {std::pair{"Iris", &iris}, std::pair{"OpenCV", &opencv}}) {
      fmt::print(
          "{:>8} {:>7} {:>9.3f} {:>9.3f} {:>9.3f} {:>9.3f} {:>8.5f} {:>11.4f} {:>12.4f} "
          "{:>12.4f}\n",
          geometry::ModelName(c.model), name, (*sums)[0] / trials, (*sums)[1] / trials,
          (*sums)[2] / trials, (*sums)[3] / trials, (*sums)[7] / trials, (*sums)[4] / trials,
          (*sums)[5] / trials, (*sums)[6] / trials);
    }
    fmt::print("{:>8} {:>7} ratio Iris/OpenCV: covered {:.3f}, whole image {:.3f}\n", "", "",
               iris[4] / opencv[4], iris[5] / opencv[5]);
  }
  fmt::print(
      "fit rms = each solver's reprojection RMS on the corners (lower = nearer the least-squares "
      "optimum); covered = projection error over the hull of the corners (CompareModels); proj = "
      "over a 21x21 grid of the whole image\n");
}

// Jacobian of every corner's pixel with respect to [intrinsics | poses] at
// the truth, by central differences.
Eigen::MatrixXd JacobianAtTruth(const sim::SimScene& scene, const Views& views) {
  const int n_intrinsics = geometry::NumParams(scene.camera.model);
  const int n_params = n_intrinsics + 6 * int(views.truth.size());
  int n_residuals = 0;
  for (const auto& t : views.truth) n_residuals += 2 * int(t.corners.size());
  std::vector<double> x(n_params);
  for (int i = 0; i < n_intrinsics; ++i) x[i] = scene.camera.params[i];
  for (size_t v = 0; v < views.truth.size(); ++v) {
    const auto aa = views.truth[v].cam_from_board.AngleAxis();
    for (int k = 0; k < 3; ++k) {
      x[n_intrinsics + 6 * v + k] = aa[k];
      x[n_intrinsics + 6 * v + 3 + k] = views.truth[v].cam_from_board.translation[k];
    }
  }
  auto residuals = [&](const std::vector<double>& p) {
    Eigen::VectorXd r(n_residuals);
    Camera camera = scene.camera;
    for (int i = 0; i < n_intrinsics; ++i) camera.params[i] = p[i];
    int row = 0;
    for (size_t v = 0; v < views.truth.size(); ++v) {
      const size_t o = n_intrinsics + 6 * v;
      const auto pose = geometry::Rigid3::FromAngleAxis({p[o], p[o + 1], p[o + 2]},
                                                        {p[o + 3], p[o + 4], p[o + 5]});
      for (const auto& corner : views.truth[v].corners) {
        const auto pixel = camera.ImgFromCam(pose.Apply(scene.target.CornerInBoard(corner.id)));
        r[row++] = (*pixel)[0];
        r[row++] = (*pixel)[1];
      }
    }
    return r;
  };
  Eigen::MatrixXd jacobian(n_residuals, n_params);
  for (int j = 0; j < n_params; ++j) {
    const double h = 1e-6 * std::max(1.0, std::abs(x[j]));
    std::vector<double> plus = x, minus = x;
    plus[j] += h;
    minus[j] -= h;
    jacobian.col(j) = (residuals(plus) - residuals(minus)) / (2 * h);
  }
  return jacobian;
}

void CramerRao(bool quick) {
  const double sigma = 0.3;
  const int trials = quick ? 40 : 200;
  fmt::print(
      "\n== 3. Spread over {} noise draws vs the Cramer-Rao bound (radtan5, 25 views, sigma {} px) "
      "==\n",
      trials, sigma);
  const sim::SimScene scene = SceneOrExit(
      "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=31&max_"
      "tilt=45");
  std::mt19937 rng(3);
  const Views base = MakeViews(scene, 25, 0.0, &rng);
  const Eigen::MatrixXd jacobian = JacobianAtTruth(scene, base);
  const Eigen::MatrixXd fisher = jacobian.transpose() * jacobian / (sigma * sigma);
  const Eigen::MatrixXd bound = fisher.inverse();
  const int n = geometry::NumParams(scene.camera.model);
  std::vector<std::vector<double>> estimates(n);
  for (int t = 0; t < trials; ++t) {
    const Views views = MakeViews(scene, 25, sigma, &rng);
    const Camera camera = IrisCalibrate(scene, views.observed, ModelId::kRadTan5, false).camera;
    for (int i = 0; i < n; ++i) estimates[i].push_back(camera.params[i]);
  }
  const char* names[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  fmt::print("{:>5} {:>14} {:>14} {:>10}\n", "param", "empirical std", "CRB std", "ratio");
  for (int i = 0; i < n; ++i) {
    const auto& e = estimates[i];
    const double mean = std::accumulate(e.begin(), e.end(), 0.0) / e.size();
    double var = 0;
    for (double v : e) var += (v - mean) * (v - mean);
    const double empirical = std::sqrt(var / (e.size() - 1));
    const double crb = std::sqrt(bound(i, i));
    fmt::print("{:>5} {:>14.5g} {:>14.5g} {:>10.3f}\n", names[i], empirical, crb, empirical / crb);
  }
  fmt::print(
      "ratio = empirical / bound: 1 means efficient; the sampling error of a std over {} "
      "draws is about {:.0f}%\n",
      trials, 100.0 / std::sqrt(2.0 * (trials - 1)));
}

// Detected minus true corner positions. A corner more than a pixel off is a
// gross error, left to the solver's outlier rejection: counted, and kept out
// of the accuracy.
struct CornerErrors {
  double sum_squared = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int count = 0;
  int gross = 0;

  void Add(const Eigen::Vector2d& error) {
    if (error.norm() > 1) {
      ++gross;
      return;
    }
    sum_squared += error.squaredNorm();
    sum += error;
    ++count;
  }
  void Add(const CornerErrors& other) {
    sum_squared += other.sum_squared;
    sum += other.sum;
    count += other.count;
    gross += other.gross;
  }
  double Rms() const { return std::sqrt(sum_squared / std::max(count, 1)); }  // 2D
  Eigen::Vector2d Mean() const { return sum / std::max(count, 1); }
};

using TruthById = std::map<int, Eigen::Vector2d>;

TruthById ById(const sim::FrameTruth& truth) {
  TruthById by_id;
  for (const auto& corner : truth.corners) {
    by_id[corner.id] = Eigen::Vector2d(corner.pixel[0], corner.pixel[1]);
  }
  return by_id;
}

// OpenCV's calibration sample: the classic detector, then cornerSubPix in an
// 11x11 window. OpenCV gives the corners row by row from one end of the
// board or the other; the end nearer the truth fixes the ids (the 9x6 board
// looks the same turned by 180 degrees, so either is a valid labelling).
// OpenCV's pixel (0,0) is the centre of the top-left pixel, as Iris's and
// the simulator's (docs/CONVENTIONS.md): no shift.
std::optional<calib::ViewObservations> OpenCvDetect(const drivers::Frame& frame,
                                                    const geometry::CheckerboardSpec& board,
                                                    const TruthById& truth) {
  const cv::Mat image(frame.height, frame.width, CV_8UC1, const_cast<uint8_t*>(frame.data.get()),
                      size_t(frame.stride));
  std::vector<cv::Point2f> found;
  const cv::Size pattern(board.cols, board.rows);
  if (!cv::findChessboardCorners(image, pattern, found,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return std::nullopt;
  }
  cv::cornerSubPix(image, found, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 1e-4));
  const int n = int(found.size());
  double forward = 0, backward = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p(found[i].x, found[i].y);
    forward += (p - truth.at(i)).squaredNorm();
    backward += (p - truth.at(n - 1 - i)).squaredNorm();
  }
  calib::ViewObservations view;
  for (int i = 0; i < n; ++i) {
    view.corners.push_back(
        {forward <= backward ? i : n - 1 - i, Eigen::Vector2d(found[i].x, found[i].y)});
  }
  std::sort(view.corners.begin(), view.corners.end(),
            [](const auto& a, const auto& b) { return a.corner_id < b.corner_id; });
  return view;
}

// Iris's solver on the views and corners Iris detected, put at their true
// positions plus N(0, sigma^2) per axis: the accuracy the detector's noise
// alone allows, averaged over `draws` noise draws.
struct NoiseFloor {
  LensError mean;
  std::vector<double> covered_rms_px;  // per draw
};

NoiseFloor CalibrateAtTheNoiseFloor(const sim::SimScene& scene, ModelId model,
                                    const std::vector<calib::ViewObservations>& views,
                                    const std::vector<TruthById>& truth, double sigma, int draws,
                                    const calib::SupportedRegion& covered, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  NoiseFloor floor;
  for (int d = 0; d < draws; ++d) {
    std::vector<calib::ViewObservations> noisy = views;
    for (size_t v = 0; v < noisy.size(); ++v) {
      for (auto& corner : noisy[v].corners) {
        corner.pixel = truth[v].at(corner.corner_id) + Eigen::Vector2d(noise(rng), noise(rng));
      }
    }
    const LensError e =
        CompareWithTruth(scene.camera, IrisCalibrate(scene, noisy, model, false).camera, covered);
    for (int i = 0; i < 4; ++i) floor.mean.intrinsics[i] += e.intrinsics[i] / draws;
    floor.mean.covered_rms_px += e.covered_rms_px / draws;
    floor.mean.whole_rms_px += e.whole_rms_px / draws;
    floor.covered_rms_px.push_back(e.covered_rms_px);
  }
  return floor;
}

// One rendered image set: every view detected by Iris and by OpenCV, each
// calibrated, and the noise floor of the views Iris used; also the same at
// OpenCV's corner accuracy (on OpenCV's views), which shows how widely a
// calibration from corners that noisy scatters.
struct ImageSet {
  int iris_views = 0;
  int opencv_views = 0;
  CornerErrors iris_corners, opencv_corners;
  double covered_fraction = 0;
  LensError iris, opencv;
  NoiseFloor floor;
  NoiseFloor opencv_noise;
};

ImageSet CalibrateImageSet(const Lens& lens, uint64_t seed, int num_views, int draws) {
  const sim::SimScene scene =
      SceneOrExit(fmt::format("{}&blur=0.7&noise=2&seed={}", lens.uri, seed));
  auto renderer = sim::Renderer::Create(scene);
  if (!renderer.ok()) {
    fmt::print(stderr, "renderer: {}\n", std::string(renderer.status().message()));
    std::exit(1);
  }
  const auto& board = std::get<geometry::CheckerboardSpec>(scene.target.board);
  ImageSet set;
  std::vector<calib::ViewObservations> iris_views, opencv_views;
  std::vector<TruthById> iris_truth, opencv_truth;  // per view of each
  for (int v = 0; v < num_views; ++v) {
    const TruthById truth = ById(sim::TruthForFrame(scene, uint64_t(v)));
    const drivers::Frame frame =
        (*renderer)->Render(uint64_t(v), {scene.exposure_us, scene.gain_db});
    const calib::GreyImage image{frame.width, frame.height, frame.stride, frame.data.get()};
    if (auto found = calib::DetectTarget(scene.target, image); found.ok()) {
      for (const auto& corner : found->corners) {
        set.iris_corners.Add(corner.pixel - truth.at(corner.corner_id));
      }
      iris_views.push_back({fmt::format("view_{}", v), std::move(found->corners)});
      iris_truth.push_back(truth);
    }
    if (auto found = OpenCvDetect(frame, board, truth)) {
      for (const auto& corner : found->corners) {
        set.opencv_corners.Add(corner.pixel - truth.at(corner.corner_id));
      }
      found->name = fmt::format("view_{}", v);
      opencv_views.push_back(*std::move(found));
      opencv_truth.push_back(truth);
    }
  }
  set.iris_views = int(iris_views.size());
  set.opencv_views = int(opencv_views.size());

  // The region covered: the hull of the true positions of the corners used.
  std::vector<Eigen::Vector2d> corners_seen;
  for (size_t v = 0; v < iris_views.size(); ++v) {
    for (const auto& corner : iris_views[v].corners) {
      corners_seen.push_back(iris_truth[v].at(corner.corner_id));
    }
  }
  const calib::SupportedRegion covered = calib::SupportedRegionOf(corners_seen, scene.camera);
  set.covered_fraction = covered.area_fraction;

  set.iris = CompareWithTruth(scene.camera,
                              IrisCalibrate(scene, iris_views, lens.model, false).camera, covered);
  set.opencv = CompareWithTruth(scene.camera,
                                OpenCvCalibrate(scene, opencv_views, lens.model).camera, covered);
  set.floor = CalibrateAtTheNoiseFloor(scene, lens.model, iris_views, iris_truth,
                                       set.iris_corners.Rms() / std::sqrt(2.0), draws, covered, 17);
  set.opencv_noise =
      CalibrateAtTheNoiseFloor(scene, lens.model, opencv_views, opencv_truth,
                               set.opencv_corners.Rms() / std::sqrt(2.0), draws, covered, 23);
  return set;
}

void AddTo(const LensError& e, double weight, LensError* sum) {
  for (int i = 0; i < 4; ++i) sum->intrinsics[i] += weight * e.intrinsics[i];
  sum->covered_rms_px += weight * e.covered_rms_px;
  sum->whole_rms_px += weight * e.whole_rms_px;
}

std::string Ratios(const std::vector<double>& ratios) {
  std::string text;
  for (double r : ratios) text += fmt::format(" {:.2f}", r);
  return text;
}

// One lens's figures over its image sets.
struct LensTally {
  LensError iris, opencv, floor;  // means over the sets
  CornerErrors iris_corners, opencv_corners;
  int iris_views = 0, opencv_views = 0;
  double covered_fraction = 0;
  std::vector<double> to_floor, to_opencv, whole_to_opencv;  // per set, covered (whole) error
  int floor_draws_above = 0;
  double floor_cv = 0;
  // Per set: the chance that a calibration at Iris's corner noise comes out
  // worse than one at OpenCV's (over pairs of floor draws), and the share
  // of draws at OpenCV's noise that do as well as OpenCV did.
  std::vector<double> chance_iris_worse, opencv_luck;
};

void AddSet(const ImageSet& set, int num_sets, int draws, LensTally* t) {
  AddTo(set.iris, 1.0 / num_sets, &t->iris);
  AddTo(set.opencv, 1.0 / num_sets, &t->opencv);
  AddTo(set.floor.mean, 1.0 / num_sets, &t->floor);
  t->iris_corners.Add(set.iris_corners);
  t->opencv_corners.Add(set.opencv_corners);
  t->iris_views += set.iris_views;
  t->opencv_views += set.opencv_views;
  t->covered_fraction += set.covered_fraction / num_sets;
  t->to_floor.push_back(set.iris.covered_rms_px / set.floor.mean.covered_rms_px);
  t->to_opencv.push_back(set.iris.covered_rms_px / set.opencv.covered_rms_px);
  t->whole_to_opencv.push_back(set.iris.whole_rms_px / set.opencv.whole_rms_px);
  const double mean = set.floor.mean.covered_rms_px;
  double sum_squared = 0;
  for (double e : set.floor.covered_rms_px) {
    t->floor_draws_above += e > 1.2 * mean;
    sum_squared += (e - mean) * (e - mean);
  }
  t->floor_cv += std::sqrt(sum_squared / std::max(draws - 1, 1)) / mean / num_sets;
  int worse_pairs = 0, as_good = 0;
  for (double theirs : set.opencv_noise.covered_rms_px) {
    for (double ours : set.floor.covered_rms_px) worse_pairs += ours > theirs;
    as_good += theirs <= set.opencv.covered_rms_px;
  }
  t->chance_iris_worse.push_back(double(worse_pairs) / (draws * draws));
  t->opencv_luck.push_back(double(as_good) / draws);
}

void PrintLens(const std::string& model, const LensTally& t, int num_sets, int draws) {
  for (const auto& [name, views, corners, e] :
       {std::tuple{"Iris", t.iris_views, &t.iris_corners, &t.iris},
        std::tuple{"OpenCV", t.opencv_views, &t.opencv_corners, &t.opencv},
        std::tuple{"floor", t.iris_views, &t.iris_corners, &t.floor}}) {
    fmt::print(
        "{:>8} {:>7} {:>6} {:>10.4f} {:>6} {:>8.3f} {:>8.3f} {:>8.3f} {:>8.3f} {:>11.4f} "
        "{:>11.4f}\n",
        model, name, views, corners->Rms(), e == &t.floor ? "-" : fmt::format("{}", corners->gross),
        e->intrinsics[0], e->intrinsics[1], e->intrinsics[2], e->intrinsics[3], e->covered_rms_px,
        e->whole_rms_px);
  }
  const auto worse = [](const std::vector<double>& ratios) {
    return std::count_if(ratios.begin(), ratios.end(), [](double r) { return r > 1; });
  };
  fmt::print(
      "{:>8} covered ({:.0f}% of the image): Iris/floor {:.3f}, Iris/OpenCV {:.3f}; whole: "
      "Iris/floor {:.3f}, Iris/OpenCV {:.3f}\n",
      "", 100 * t.covered_fraction, t.iris.covered_rms_px / t.floor.covered_rms_px,
      t.iris.covered_rms_px / t.opencv.covered_rms_px, t.iris.whole_rms_px / t.floor.whole_rms_px,
      t.iris.whole_rms_px / t.opencv.whole_rms_px);
  fmt::print("{:>8} per set, covered Iris/floor: {}\n", "", Ratios(t.to_floor));
  fmt::print("{:>8} per set, covered Iris/OpenCV:{}  (Iris worse in {} of {})\n", "",
             Ratios(t.to_opencv), worse(t.to_opencv), num_sets);
  fmt::print("{:>8} per set, whole Iris/OpenCV:  {}  (Iris worse in {} of {})\n", "",
             Ratios(t.whole_to_opencv), worse(t.whole_to_opencv), num_sets);
  fmt::print(
      "{:>8} per set, chance Iris worse (floor draws at each one's corner noise):{}  "
      "(expected sets Iris worse: {:.1f} of {})\n",
      "", Ratios(t.chance_iris_worse),
      std::accumulate(t.chance_iris_worse.begin(), t.chance_iris_worse.end(), 0.0), num_sets);
  fmt::print("{:>8} per set, share of draws at OpenCV's corner noise as good as OpenCV:{}\n", "",
             Ratios(t.opencv_luck));
  fmt::print("{:>8} floor draws: covered error CV {:.2f}, {} of {} above 1.2x their set's mean\n",
             "", t.floor_cv, t.floor_draws_above, num_sets * draws);
  fmt::print(
      "{:>8} mean corner offset from truth: Iris ({:+.4f}, {:+.4f}), OpenCV ({:+.4f}, "
      "{:+.4f}) px\n",
      "", t.iris_corners.Mean().x(), t.iris_corners.Mean().y(), t.opencv_corners.Mean().x(),
      t.opencv_corners.Mean().y());
}

void FromImages(bool quick) {
  // One calibration's error is a single draw of a widely spread quantity
  // (see the floor's spread over its draws): means over sets are compared.
  const int num_sets = quick ? 1 : 10;
  const int num_views = quick ? 8 : 20;
  const int draws = quick ? 3 : 10;
  fmt::print(
      "\n== 4. From rendered images: mean over {} set(s) of {} views (1280x960, blur 0.7, "
      "noise 2); floor = Iris's solver on the true corners + noise at Iris's detector "
      "accuracy, {} draws per set ==\n",
      num_sets, num_views, draws);
  fmt::print("{:>8} {:>7} {:>6} {:>10} {:>6} {:>8} {:>8} {:>8} {:>8} {:>11} {:>11}\n", "model",
             "solver", "views", "corner px", "gross", "|dfx|", "|dfy|", "|dcx|", "|dcy|",
             "covered px", "whole px");
  for (size_t l = 0; l < Lenses().size(); ++l) {
    const Lens& lens = Lenses()[l];
    if (quick && lens.model != ModelId::kRadTan5) continue;
    LensTally tally;
    for (int s = 0; s < num_sets; ++s) {
      AddSet(CalibrateImageSet(lens, 41 + l + 10 * s, num_views, draws), num_sets, draws, &tally);
    }
    PrintLens(std::string(geometry::ModelName(lens.model)), tally, num_sets, draws);
  }
  fmt::print(
      "corner px = 2D RMS of detected - true corners within 1 px (floor: of the noise added); "
      "gross = corners more than 1 px off; covered = the hull of the corners used; views "
      "summed over the sets\n");
}

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  const iris::bench::BenchArgs args = iris::bench::ParseBenchArgs(argc, argv, 4);
  if (args.Runs(1)) iris::bench::SolveTime(args.quick);
  if (args.Runs(2)) iris::bench::Accuracy(args.quick);
  if (args.Runs(3)) iris::bench::CramerRao(args.quick);
  if (args.Runs(4)) iris::bench::FromImages(args.quick);
  return 0;
}
