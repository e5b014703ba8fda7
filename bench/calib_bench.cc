// Calibration accuracy and speed, Iris beside OpenCV on identical input.
//
// Each section prints a table and a ratio (Iris / OpenCV, or empirical / bound):
//   1. solve time on identical corners, 25 views x 54 corners, and growth with views;
//   2. accuracy per model on simulated corners with known truth: intrinsics
//      and the projection error over the whole image (true vs estimated lens);
//   3. the spread of the estimates over repeated noise draws against the
//      Cramer-Rao bound from the Jacobian at the truth.
//
//   iris_calib_bench [--quick]
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cstring>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <random>
#include <vector>

#include "iris/calib/calibrate.h"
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

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

sim::SimScene Scene(const std::string& uri) {
  auto parsed = drivers::ParseCameraUri(uri);
  auto scene = sim::SceneFromUri(*parsed);
  if (!scene.ok()) {
    fmt::print(stderr, "bad scene {}: {}\n", uri, std::string(scene.status().message()));
    std::exit(1);
  }
  return *scene;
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
    cv::fisheye::calibrate(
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
    cv::calibrateCamera(object, image, size, K, D, rvecs, tvecs, flags);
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
  const sim::SimScene scene =
      Scene("sim:checkerboard?model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=11&max_tilt=45");
  std::mt19937 rng(1);
  fmt::print("{:>6} {:>8} {:>14} {:>14} {:>14} {:>10}\n", "views", "corners", "Iris ms",
             "Iris+cov ms", "OpenCV ms", "ratio");
  for (int count : {25, 50, 100, 200, 500}) {
    if (quick && count > 100) break;
    const Views views = MakeViews(scene, count, 0.2, &rng);
    int corners = 0;
    for (const auto& v : views.observed) corners += int(v.corners.size());
    const int repeats = count <= 50 ? 9 : 3;
    std::vector<double> iris, iris_cov, opencv;
    for (int r = 0; r < repeats; ++r) {
      iris.push_back(IrisCalibrate(scene, views.observed, ModelId::kRadTan5, false).solve_seconds);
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
    fmt::print("{:>6} {:>8} {:>14.2f} {:>14.2f} {:>14} {:>10}\n", count, corners, ours,
               Median(iris_cov) * 1e3, run_opencv ? fmt::format("{:.2f}", theirs) : "-",
               run_opencv ? fmt::format("{:.3f}x", ours / theirs) : "-");
  }
  fmt::print("ratio = Iris time / cv::calibrateCamera time (lower is faster)\n");
}

void Accuracy(bool quick) {
  fmt::print(
      "\n== 2. Accuracy per model, 25 views, truth corners + N(0, 0.3^2) px, mean over trials "
      "==\n");
  struct Case {
    ModelId model;
    std::string uri;
  };
  const std::vector<Case> cases = {
      {ModelId::kPinhole, "sim:checkerboard?model=pinhole&seed=21"},
      {ModelId::kRadTan5,
       "sim:checkerboard?model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=22"},
      {ModelId::kRadTan8,
       "sim:checkerboard?model=radtan8&dist=-0.28,0.09,0.0008,-0.0005,0,0.05,0.01,0&seed=23"},
      {ModelId::kKannalaBrandt4,
       "sim:checkerboard?model=kb4&fx=500&fy=500&dist=0.05,-0.02,0.004,-0.001&seed=24&max_tilt=50"},
  };
  const int trials = quick ? 3 : 10;
  fmt::print("{:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>12} {:>12}\n", "model", "solver", "|dfx|",
             "|dfy|", "|dcx|", "|dcy|", "proj rms px", "proj max px");
  for (const Case& c : cases) {
    const sim::SimScene scene = Scene(c.uri);
    std::mt19937 rng(7);
    std::array<double, 6> iris{}, opencv{};
    for (int t = 0; t < trials; ++t) {
      const Views views = MakeViews(scene, 25, 0.3, &rng);
      const Camera ours = IrisCalibrate(scene, views.observed, c.model, false).camera;
      const Camera theirs = OpenCvCalibrate(scene, views.observed, c.model).camera;
      for (auto [camera, sums] : {std::pair{&ours, &iris}, std::pair{&theirs, &opencv}}) {
        for (int i = 0; i < 4; ++i)
          (*sums)[i] += std::abs(camera->params[i] - scene.camera.params[i]);
        const ProjectionError e = ImageProjectionError(scene.camera, *camera);
        (*sums)[4] += e.rms;
        (*sums)[5] += e.max;
      }
    }
    for (auto [name, sums] : {std::pair{"Iris", &iris}, std::pair{"OpenCV", &opencv}}) {
      fmt::print("{:>8} {:>7} {:>9.3f} {:>9.3f} {:>9.3f} {:>9.3f} {:>12.4f} {:>12.4f}\n",
                 geometry::ModelName(c.model), name, (*sums)[0] / trials, (*sums)[1] / trials,
                 (*sums)[2] / trials, (*sums)[3] / trials, (*sums)[4] / trials,
                 (*sums)[5] / trials);
    }
    fmt::print("{:>8} {:>7} projection rms ratio Iris/OpenCV {:.3f}\n", "", "",
               iris[4] / opencv[4]);
  }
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
  const sim::SimScene scene =
      Scene("sim:checkerboard?model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=31&max_tilt=45");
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

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  bool quick = false;
  for (int i = 1; i < argc; ++i) quick = quick || std::strcmp(argv[i], "--quick") == 0;
  iris::bench::SolveTime(quick);
  iris::bench::Accuracy(quick);
  iris::bench::CramerRao(quick);
  return 0;
}
