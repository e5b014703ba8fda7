// Rig (stereo) calibration beside OpenCV, on identical input in one process.
//
// Sections, each a table and a ratio (Iris / OpenCV, or predicted / measured):
//   1. identical corners of a simulated stereo pair (the true corners plus
//      noise): Iris's CalibrateRig against OpenCV's calibrateCamera for each
//      camera then stereoCalibrate with CALIB_FIX_INTRINSIC, and against a
//      joint stereoCalibrate (CALIB_USE_INTRINSIC_GUESS): RMS and time; and
//      Iris's time as views and cameras grow, up to 4 cameras x 100 views;
//   2. error bars: the predicted standard deviation of the baseline against
//      its spread over repeated noise draws;
//   3. rendered stereo images with truth: Iris's detector and CalibrateRig
//      against OpenCV's pipeline (findChessboardCorners + cornerSubPix,
//      calibrateCamera, stereoCalibrate with CALIB_FIX_INTRINSIC): baseline
//      and rotation errors, and the vertical disparity of the true corners
//      after each one's rectification (cv::stereoRectify, alpha 0).
//
//   iris_rig_bench [--quick] [--section N]   (N = 1..3; default all)
#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "bench_support.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/calib/rig.h"
#include "iris/calib/stereo.h"
#include "iris/drivers/camera_uri.h"
#include "iris/geometry/camera_models.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::bench {
namespace {

constexpr double kDegreesPerRadian = 180 / 3.14159265358979323846;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

sim::SimRig RigOrExit(const std::string& uri) {
  absl::StatusOr<drivers::CameraUri> parsed = drivers::ParseCameraUri(uri);
  absl::StatusOr<sim::SimRig> rig =
      parsed.ok() ? sim::RigFromUri(*parsed) : absl::StatusOr<sim::SimRig>(parsed.status());
  if (!rig.ok()) {
    fmt::print(stderr, "{}: {}\n", uri, rig.status().ToString());
    std::exit(1);
  }
  return *std::move(rig);
}

// Every camera's true corners of frames 0..count-1 plus N(0, sigma^2), as
// the rig's views; with `whole_boards`, only the frames where every camera
// sees every corner (OpenCV's stereoCalibrate needs them).
std::vector<calib::RigCameraViews> ObserveRig(const sim::SimRig& rig, int count, double sigma,
                                              bool whole_boards, std::mt19937* rng) {
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<calib::RigCameraViews> cameras(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const geometry::Camera& lens = rig.cameras[c].camera;
    cameras[c] = {fmt::format("cam{}", c), lens.model, lens.width, lens.height, {}};
  }
  const int num_corners = rig.cameras[0].target.NumCorners();
  for (uint64_t frame = 0; cameras[0].views.size() < size_t(count) && frame < 100000; ++frame) {
    std::vector<sim::FrameTruth> truth;
    bool whole = true;
    for (const sim::SimScene& scene : rig.cameras) {
      truth.push_back(sim::TruthForFrame(scene, frame));
      whole = whole && int(truth.back().corners.size()) == num_corners;
    }
    if (whole_boards && !whole) continue;
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      calib::ViewObservations view;
      view.name = fmt::format("frame_{}", frame);
      for (const sim::CornerTruth& corner : truth[c].corners) {
        view.corners.push_back({corner.id, Eigen::Vector2d(corner.pixel[0] + noise(*rng),
                                                           corner.pixel[1] + noise(*rng))});
      }
      cameras[c].views.push_back(std::move(view));
    }
  }
  return cameras;
}

std::vector<cv::Point3f> ObjectPoints(const geometry::TargetSpec& target,
                                      const calib::ViewObservations& view) {
  std::vector<cv::Point3f> points;
  for (const calib::CornerObservation& corner : view.corners) {
    const std::array<double, 3> p = target.CornerInBoard(corner.corner_id);
    points.emplace_back(float(p[0]), float(p[1]), float(p[2]));
  }
  return points;
}

std::vector<cv::Point2f> ImagePoints(const calib::ViewObservations& view) {
  std::vector<cv::Point2f> points;
  for (const calib::CornerObservation& corner : view.corners) {
    points.emplace_back(float(corner.pixel.x()), float(corner.pixel.y()));
  }
  return points;
}

// OpenCV on two cameras' views of whole boards (same corner order in both).
struct OpenCvStereo {
  cv::Mat k1, d1, k2, d2, rotation, translation;
  // Per corner (the residual vector's length), over both cameras' corners,
  // from perViewErrors (each view's sqrt(sum of squared lengths / corners)).
  double rms_px = 0;
  double seconds = 0;
};

OpenCvStereo OpenCvStereoCalibrate(const geometry::TargetSpec& target,
                                   const std::vector<calib::RigCameraViews>& cameras, bool joint) {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> first, second;
  for (size_t v = 0; v < cameras[0].views.size(); ++v) {
    if (cameras[0].views[v].corners.empty() || cameras[1].views[v].corners.empty()) continue;
    object.push_back(ObjectPoints(target, cameras[0].views[v]));
    first.push_back(ImagePoints(cameras[0].views[v]));
    second.push_back(ImagePoints(cameras[1].views[v]));
  }
  const cv::Size size(cameras[0].width, cameras[0].height);
  OpenCvStereo out;
  const auto start = std::chrono::steady_clock::now();
  std::vector<cv::Mat> rvecs, tvecs;
  cv::calibrateCamera(object, first, size, out.k1, out.d1, rvecs, tvecs);
  cv::calibrateCamera(object, second, size, out.k2, out.d2, rvecs, tvecs);
  cv::Mat essential, fundamental, per_view;
  cv::stereoCalibrate(
      object, first, second, out.k1, out.d1, out.k2, out.d2, size, out.rotation, out.translation,
      essential, fundamental, per_view,
      joint ? cv::CALIB_USE_INTRINSIC_GUESS : cv::CALIB_FIX_INTRINSIC,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-10));
  out.seconds = Seconds(start);
  double squared = 0;
  size_t count = 0;
  for (int v = 0; v < per_view.rows; ++v) {
    const double n = double(object[size_t(v)].size());
    squared +=
        n * (std::pow(per_view.at<double>(v, 0), 2) + std::pow(per_view.at<double>(v, 1), 2));
    count += 2 * object[size_t(v)].size();
  }
  out.rms_px = std::sqrt(squared / double(count));
  return out;
}

calib::RigCalibrationResult RigOrExit(const geometry::TargetSpec& target,
                                      const std::vector<calib::RigCameraViews>& cameras,
                                      bool covariance = true) {
  calib::RigCalibrationOptions options;
  options.solve.compute_covariance = covariance;
  absl::StatusOr<calib::RigCalibrationResult> rig = calib::CalibrateRig(target, cameras, options);
  if (!rig.ok()) {
    fmt::print(stderr, "CalibrateRig: {}\n", rig.status().ToString());
    std::exit(1);
  }
  return *std::move(rig);
}

constexpr char kStereoUri[] =
    "sim:rig?cameras=2&baseline=0.12&toe_in_deg=2&width=1280&height=960&fx=900&fy=900"
    "&motion=jump&seed=";

void IdenticalCorners(bool quick) {
  fmt::print("## 1. Identical corners: a stereo pair, true corners + N(0, 0.2 px)\n\n");
  fmt::print(
      "| views | Iris rms | OpenCV fixed-intrinsics rms | OpenCV joint rms | Iris s (without "
      "covariance) | OpenCV fixed s | OpenCV joint s | time Iris/fixed | time Iris/joint | the "
      "same without covariance |\n");
  fmt::print("|---|---|---|---|---|---|---|---|---|---|\n");
  std::mt19937 rng(1);
  for (int views : quick ? std::vector<int>{15} : std::vector<int>{15, 30, 60}) {
    const sim::SimRig rig = RigOrExit(std::string(kStereoUri) + "1");
    const std::vector<calib::RigCameraViews> cameras = ObserveRig(rig, views, 0.2, true, &rng);
    // Each timed three times, the fastest kept (the first call also warms up).
    calib::RigCalibrationResult iris;
    double iris_seconds = 1e9, bare_seconds = 1e9;
    OpenCvStereo fixed, joint;
    fixed.seconds = joint.seconds = 1e9;
    for (int repeat = 0; repeat < 3; ++repeat) {
      auto start = std::chrono::steady_clock::now();
      iris = RigOrExit(rig.cameras[0].target, cameras);
      iris_seconds = std::min(iris_seconds, Seconds(start));
      start = std::chrono::steady_clock::now();
      RigOrExit(rig.cameras[0].target, cameras, /*covariance=*/false);
      bare_seconds = std::min(bare_seconds, Seconds(start));
      OpenCvStereo run = OpenCvStereoCalibrate(rig.cameras[0].target, cameras, false);
      if (run.seconds < fixed.seconds) fixed = run;
      run = OpenCvStereoCalibrate(rig.cameras[0].target, cameras, true);
      if (run.seconds < joint.seconds) joint = run;
    }
    const double iris_rms = iris.rms_px;
    fmt::print(
        "| {} | {:.5f} | {:.5f} ({:+.2f}%) | {:.5f} ({:+.2f}%) | {:.4f} ({:.4f}) | {:.4f} | "
        "{:.4f} | {:.3f} | {:.3f} | {:.3f}, {:.3f} |\n",
        views, iris_rms, fixed.rms_px, 100 * (iris_rms / fixed.rms_px - 1), joint.rms_px,
        100 * (iris_rms / joint.rms_px - 1), iris_seconds, bare_seconds, fixed.seconds,
        joint.seconds, iris_seconds / fixed.seconds, iris_seconds / joint.seconds,
        bare_seconds / fixed.seconds, bare_seconds / joint.seconds);
  }
  fmt::print(
      "\nRMS per corner over both cameras; the percentages are Iris against each. Iris's time "
      "includes both cameras alone and the joint solve, and (first figure) the covariance, "
      "which OpenCV does not compute; OpenCV's fixed-intrinsics time includes its two "
      "calibrateCamera calls. Fastest of 3 runs each.\n\n");

  fmt::print("Iris's time as the rig grows (views where a camera misses the board included):\n\n");
  fmt::print(
      "| cameras | views | corners | seconds | ms per 1000 corners |\n|---|---|---|---|---|\n");
  std::vector<std::pair<int, int>> sizes = {{2, 25}, {2, 50}, {2, 100}, {4, 25}, {4, 50}, {4, 100}};
  if (quick) sizes = {{2, 25}, {4, 25}};
  for (const auto& [num_cameras, views] : sizes) {
    const sim::SimRig rig = RigOrExit(fmt::format(
        "sim:rig?cameras={}&baseline=0.08&width=1280&height=960&motion=jump&seed=2", num_cameras));
    const std::vector<calib::RigCameraViews> cameras = ObserveRig(rig, views, 0.2, false, &rng);
    int corners = 0;
    for (const auto& camera : cameras) {
      for (const auto& view : camera.views) corners += int(view.corners.size());
    }
    const auto start = std::chrono::steady_clock::now();
    RigOrExit(rig.cameras[0].target, cameras);
    const double seconds = Seconds(start);
    fmt::print("| {} | {} | {} | {:.3f} | {:.2f} |\n", num_cameras, views, corners, seconds,
               1e6 * seconds / corners);
  }
  fmt::print("\n");
}

void ErrorBars(bool quick) {
  fmt::print("## 2. Error bars: predicted sigma of the baseline against its spread\n\n");
  const int draws = quick ? 10 : 60;
  const sim::SimRig rig = RigOrExit(std::string(kStereoUri) + "4");
  std::vector<double> baselines;
  double predicted = 0;
  for (int draw = 0; draw < draws; ++draw) {
    std::mt19937 rng(uint32_t(100 + draw));
    const calib::RigCalibrationResult result =
        RigOrExit(rig.cameras[0].target, ObserveRig(rig, 20, 0.3, false, &rng));
    baselines.push_back(result.cameras[1].baseline_m * 1e3);
    predicted += result.cameras[1].baseline_std_mm / draws;
  }
  double mean = 0, variance = 0;
  for (double b : baselines) mean += b / draws;
  for (double b : baselines) variance += (b - mean) * (b - mean) / (draws - 1);
  const double measured = std::sqrt(variance);
  fmt::print(
      "| draws | views | noise px | mean baseline mm | predicted sigma mm | measured sigma "
      "mm | predicted / measured |\n|---|---|---|---|---|---|---|\n");
  fmt::print("| {} | 20 | 0.3 | {:.4f} | {:.5f} | {:.5f} | {:.3f} |\n\n", draws, mean, predicted,
             measured, predicted / measured);
}

// Rotation and translation of cam1_from_cam0 against the truth.
struct PoseError {
  double baseline_mm = 0;  // |estimated t| - |true t|, absolute
  double translation_mm = 0;
  double rotation_deg = 0;
};

PoseError ErrorOf(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation,
                  const geometry::Rigid3& truth) {
  const Eigen::Matrix3d true_rotation =
      Eigen::Matrix<double, 3, 3, Eigen::RowMajor>(truth.rotation.data());
  const Eigen::Vector3d true_translation(truth.translation.data());
  const Eigen::AngleAxisd difference(true_rotation.transpose() * rotation);
  return {std::abs(translation.norm() - true_translation.norm()) * 1e3,
          (translation - true_translation).norm() * 1e3, difference.angle() * kDegreesPerRadian};
}

// RMS of the rows between the rectified first and second true corners.
double VerticalDisparityRms(const std::vector<calib::RigCameraViews>& truth, const cv::Mat& k1,
                            const cv::Mat& d1, const cv::Mat& k2, const cv::Mat& d2,
                            const cv::Mat& rotation, const cv::Mat& translation) {
  const cv::Size size(truth[0].width, truth[0].height);
  cv::Mat r1, r2, p1, p2, q;
  cv::stereoRectify(k1, d1, k2, d2, size, rotation, translation, r1, r2, p1, p2, q,
                    cv::CALIB_ZERO_DISPARITY, 0, size);
  double squared = 0;
  size_t count = 0;
  for (size_t v = 0; v < truth[0].views.size(); ++v) {
    std::map<int, cv::Point2f> second;
    for (const auto& corner : truth[1].views[v].corners) {
      second[corner.corner_id] = cv::Point2f(float(corner.pixel.x()), float(corner.pixel.y()));
    }
    std::vector<cv::Point2f> a, b;
    for (const auto& corner : truth[0].views[v].corners) {
      const auto it = second.find(corner.corner_id);
      if (it == second.end()) continue;
      a.emplace_back(float(corner.pixel.x()), float(corner.pixel.y()));
      b.push_back(it->second);
    }
    if (a.empty()) continue;
    std::vector<cv::Point2f> ra, rb;
    cv::undistortPoints(a, ra, k1, d1, r1, p1);
    cv::undistortPoints(b, rb, k2, d2, r2, p2);
    for (size_t i = 0; i < ra.size(); ++i) {
      squared += std::pow(double(ra[i].y - rb[i].y), 2);
      ++count;
    }
  }
  return std::sqrt(squared / double(std::max<size_t>(count, 1)));
}

cv::Mat DistortionOf(const geometry::Camera& camera) {
  return cv::Mat(calib::OpenCvDistortion(camera), true).reshape(1, 1);
}

void RenderedStereo(bool quick) {
  fmt::print("## 3. Rendered stereo images with truth (640x480, blur 0.7, noise 2)\n\n");
  fmt::print(
      "Each figure for: Iris | Iris's solver on OpenCV's corners | OpenCV, intrinsics "
      "fixed | OpenCV, joint. Baseline error = | |t| - |t_true| |; vertical disparity = RMS "
      "of the rows between the true corners of both images after rectification.\n\n");
  fmt::print(
      "| seed | views | baseline err mm (4) | | | | rotation err deg (4) | | | | vertical "
      "disparity px (4) | | | |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  const int views = quick ? 10 : 20;
  const std::vector<int> seeds =
      quick ? std::vector<int>{1} : std::vector<int>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  // Per pipeline (Iris, Iris's solver on OpenCV's corners, OpenCV fixed, OpenCV joint).
  std::vector<std::vector<double>> baseline(4), rotation_errors(4), disparity(4);
  int opencv_misdetections = 0;
  for (int seed : seeds) {
    const sim::SimRig rig = RigOrExit(
        fmt::format("sim:rig?cameras=2&baseline=0.1&toe_in_deg=3&width=640&height=480&fx=520&fy=520"
                    "&dist=-0.25,0.08,0.0005,-0.0003,0&motion=jump&blur=0.7&noise=2&seed={}",
                    seed));
    const geometry::TargetSpec& target = rig.cameras[0].target;
    std::vector<std::unique_ptr<sim::Renderer>> renderers;
    for (const sim::SimScene& scene : rig.cameras) {
      absl::StatusOr<std::unique_ptr<sim::Renderer>> renderer = sim::Renderer::Create(scene);
      if (!renderer.ok()) std::exit(1);
      renderers.push_back(*std::move(renderer));
    }
    std::vector<calib::RigCameraViews> iris_views(2), opencv_views(2), truth_views(2);
    for (int c = 0; c < 2; ++c) {
      const geometry::Camera& lens = rig.cameras[size_t(c)].camera;
      iris_views[size_t(c)] = opencv_views[size_t(c)] = truth_views[size_t(c)] = {
          fmt::format("cam{}", c), lens.model, lens.width, lens.height, {}};
    }
    for (uint64_t frame = 0; frame < uint64_t(views); ++frame) {
      for (size_t c = 0; c < 2; ++c) {
        const drivers::Frame rendered = renderers[c]->Render(frame, {});
        const cv::Mat image(rendered.height, rendered.width, CV_8UC1,
                            const_cast<uint8_t*>(rendered.data.get()), size_t(rendered.stride));
        const sim::FrameTruth truth = sim::TruthForFrame(rig.cameras[c], frame);
        calib::ViewObservations truth_view{fmt::format("frame_{}", frame), {}};
        for (const auto& corner : truth.corners) {
          truth_view.corners.push_back(
              {corner.id, Eigen::Vector2d(corner.pixel[0], corner.pixel[1])});
        }
        truth_views[c].views.push_back(truth_view);
        // Iris: its detector, the corners under their ids.
        calib::ViewObservations iris_view{truth_view.name, {}};
        std::vector<Found> found;
        if (DetectWithIris(target, {}, image, &found)) {
          for (const Found& f : found)
            iris_view.corners.push_back({f.id, Eigen::Vector2d(f.x, f.y)});
        }
        iris_views[c].views.push_back(iris_view);
        // OpenCV: classic + cornerSubPix; ids from the nearest true corner,
        // so that both cameras number the corners alike.
        calib::ViewObservations opencv_view{truth_view.name, {}};
        std::vector<cv::Point2f> corners;
        if (cv::findChessboardCorners(
                image, cv::Size(9, 6), corners,
                cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
          cv::cornerSubPix(
              image, corners, cv::Size(11, 11), cv::Size(-1, -1),
              cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.001));
          std::vector<std::pair<int, cv::Point2f>> by_id;
          bool one_to_one = true;
          for (const cv::Point2f& corner : corners) {
            const sim::CornerTruth* nearest = NearestTruth(truth, corner.x, corner.y);
            one_to_one = one_to_one && nearest != nullptr &&
                         std::hypot(nearest->pixel[0] - corner.x, nearest->pixel[1] - corner.y) < 2;
            if (nearest != nullptr) by_id.emplace_back(nearest->id, corner);
          }
          std::sort(by_id.begin(), by_id.end(),
                    [](const auto& a, const auto& b) { return a.first < b.first; });
          for (size_t k = 1; k < by_id.size(); ++k) {
            one_to_one = one_to_one && by_id[k].first != by_id[k - 1].first;
          }
          // A misdetection (a corner 2 px or more from any true one) is left
          // out, in OpenCV's favour: its own pipeline could not tell.
          for (const auto& [id, corner] : by_id) {
            if (!one_to_one) {
              ++opencv_misdetections;
              break;
            }
            opencv_view.corners.push_back({id, Eigen::Vector2d(corner.x, corner.y)});
          }
        }
        opencv_views[c].views.push_back(opencv_view);
      }
    }
    // OpenCV's stereoCalibrate takes only views both cameras saw whole.
    for (size_t v = 0; v < opencv_views[0].views.size(); ++v) {
      const size_t whole = size_t(target.NumCorners());
      if (opencv_views[0].views[v].corners.size() != whole ||
          opencv_views[1].views[v].corners.size() != whole) {
        opencv_views[0].views[v].corners.clear();
        opencv_views[1].views[v].corners.clear();
      }
    }
    const calib::RigCalibrationResult iris = RigOrExit(target, iris_views);
    const geometry::Rigid3& truth = rig.cam_from_rig[1];
    // Iris (its corners, its solver), Iris's solver on OpenCV's corners, and
    // OpenCV's pipeline with the intrinsics fixed and joint.
    struct Row {
      PoseError error;
      double dy = 0;
    };
    const auto iris_row = [&](const calib::RigCalibrationResult& result) {
      const geometry::Rigid3& estimate = result.cameras[1].cam_from_rig;
      const Eigen::Matrix3d r =
          Eigen::Matrix<double, 3, 3, Eigen::RowMajor>(estimate.rotation.data());
      const Eigen::Vector3d t(estimate.translation.data());
      cv::Mat k1, k2, rotation, translation;
      cv::eigen2cv(calib::CameraMatrix(result.cameras[0].camera), k1);
      cv::eigen2cv(calib::CameraMatrix(result.cameras[1].camera), k2);
      cv::eigen2cv(r, rotation);
      cv::eigen2cv(t, translation);
      return Row{
          ErrorOf(r, t, truth),
          VerticalDisparityRms(truth_views, k1, DistortionOf(result.cameras[0].camera), k2,
                               DistortionOf(result.cameras[1].camera), rotation, translation)};
    };
    const auto opencv_row = [&](const OpenCvStereo& result) {
      Eigen::Matrix3d r;
      Eigen::Vector3d t;
      cv::cv2eigen(result.rotation, r);
      cv::cv2eigen(result.translation, t);
      return Row{ErrorOf(r, t, truth),
                 VerticalDisparityRms(truth_views, result.k1, result.d1, result.k2, result.d2,
                                      result.rotation, result.translation)};
    };
    const std::vector<Row> rows = {iris_row(iris), iris_row(RigOrExit(target, opencv_views)),
                                   opencv_row(OpenCvStereoCalibrate(target, opencv_views, false)),
                                   opencv_row(OpenCvStereoCalibrate(target, opencv_views, true))};
    std::string line = fmt::format("| {} | {} |", seed, views);
    for (const Row& row : rows) line += fmt::format(" {:.4f} |", row.error.baseline_mm);
    for (const Row& row : rows) line += fmt::format(" {:.4f} |", row.error.rotation_deg);
    for (const Row& row : rows) line += fmt::format(" {:.4f} |", row.dy);
    fmt::print("{}\n", line);
    for (size_t k = 0; k < rows.size(); ++k) {
      baseline[k].push_back(rows[k].error.baseline_mm);
      rotation_errors[k].push_back(rows[k].error.rotation_deg);
      disparity[k].push_back(rows[k].dy);
    }
  }
  const auto rms = [](const std::vector<double>& values) {
    double squared = 0;
    for (double v : values) squared += v * v;
    return std::sqrt(squared / double(values.size()));
  };
  // Against the better of OpenCV's two pipelines, per figure.
  const auto ratio = [&](const std::vector<std::vector<double>>& figure) {
    return rms(figure[0]) / std::min(rms(figure[2]), rms(figure[3]));
  };
  fmt::print(
      "\nOver the seeds (RMS), Iris against the better of OpenCV's two: baseline error {:.3f}, "
      "rotation error {:.3f}, vertical disparity {:.3f}. Iris's solver on OpenCV's corners: "
      "baseline error {:.4f} mm, rotation {:.4f} deg, vertical disparity {:.4f} px (OpenCV "
      "fixed: {:.4f} mm, {:.4f} deg, {:.4f} px). OpenCV's misdetections left out: {}.\n\n",
      ratio(baseline), ratio(rotation_errors), ratio(disparity), rms(baseline[1]),
      rms(rotation_errors[1]), rms(disparity[1]), rms(baseline[2]), rms(rotation_errors[2]),
      rms(disparity[2]), opencv_misdetections);
}

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  const iris::bench::BenchArgs args = iris::bench::ParseBenchArgs(argc, argv, 3);
  if (args.Runs(1)) iris::bench::IdenticalCorners(args.quick);
  if (args.Runs(2)) iris::bench::ErrorBars(args.quick);
  if (args.Runs(3)) iris::bench::RenderedStereo(args.quick);
  return 0;
}
