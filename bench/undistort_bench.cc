// Undistortion per frame: Iris's UndistortMap::Apply beside cv::remap with
// precomputed CV_16SC2 maps (cv::convertMaps of initUndistortRectifyMap), on
// the same 1920x1080 frames through the same radtan5 lens and new camera, at
// the same thread count.
//
// Each Iris run reports `ms_per_frame`, `opencv_ms_per_frame` and
// `ratio_vs_opencv` (OpenCV's time / Iris's: > 1 is faster); a summary table
// follows the benchmark output.
//
//   undistort_bench [--benchmark_filter=Mono8] [--benchmark_min_time=0.5]
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <array>
#include <chrono>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "iris/calib/undistort.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"

namespace iris::bench {
namespace {

constexpr int kWidth = 1920;
constexpr int kHeight = 1080;
constexpr int kFrames = 4;  // cycled, so no run sees one frame only

geometry::Camera Lens() {
  const std::array<double, 5> distortion{-0.28, 0.09, 1e-4, -2e-4, 0};
  return *geometry::Camera::Create(geometry::ModelId::kRadTan5, kWidth, kHeight, 1100, 1100, 961.3,
                                   538.2, distortion);
}

// Textured frames with detail at every scale: blurred noise of three sizes
// and a few hard edges, like a scene rather than a flat test card.
std::vector<cv::Mat> MakeFrames(int channels) {
  std::mt19937 rng(7);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < kFrames; ++i) {
    cv::Mat sum(kHeight, kWidth, CV_32FC(channels), cv::Scalar::all(0));
    for (double sigma : {1.0, 4.0, 16.0}) {
      cv::Mat noise(kHeight, kWidth, CV_32FC(channels));
      cv::randn(noise, 0, 1);
      cv::GaussianBlur(noise, noise, cv::Size(), sigma);
      cv::normalize(noise, noise, -40, 40, cv::NORM_MINMAX);
      sum += noise;
    }
    sum += cv::Scalar::all(128);
    for (int k = 0; k < 20; ++k) {
      std::uniform_int_distribution<int> x(0, kWidth - 1), y(0, kHeight - 1);
      cv::rectangle(sum, cv::Rect(x(rng), y(rng), 200, 120), cv::Scalar::all(k % 2 ? 30 : 220),
                    cv::FILLED);
    }
    cv::Mat frame;
    sum.convertTo(frame, CV_8UC(channels));
    frames.push_back(frame);
  }
  return frames;
}

struct Setup {
  geometry::Camera lens = Lens();
  calib::UndistortMap map;
  cv::Mat map1, map2;  // CV_16SC2 and CV_16UC1
  std::vector<cv::Mat> mono, bgr;

  static Setup& Get() {
    static Setup* setup = new Setup(Make());
    return *setup;
  }

 private:
  explicit Setup(calib::UndistortMap m) : map(std::move(m)) {}
  static calib::UndistortMap Make() {
    auto map = calib::UndistortMap::Create(Lens(), calib::UndistortedCameraOptions{});
    if (!map.ok()) {
      fmt::print(stderr, "UndistortMap::Create: {}\n", std::string(map.status().message()));
      std::abort();
    }
    return *std::move(map);
  }
};

Setup& Init() {
  Setup& setup = Setup::Get();
  if (setup.mono.empty()) {
    const auto& p = setup.lens.params;
    const auto& q = setup.map.output().params;
    const cv::Matx33d k(p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1);
    const cv::Matx33d new_k(q[0], 0, q[2], 0, q[1], q[3], 0, 0, 1);
    const std::vector<double> d(p.begin() + 4, p.begin() + 9);
    cv::Mat map_x, map_y;
    cv::initUndistortRectifyMap(k, d, cv::noArray(), new_k, cv::Size(kWidth, kHeight), CV_32FC1,
                                map_x, map_y);
    cv::convertMaps(map_x, map_y, setup.map1, setup.map2, CV_16SC2);
    setup.mono = MakeFrames(1);
    setup.bgr = MakeFrames(3);
  }
  return setup;
}

enum Format { kMono8 = 0, kBgr8 = 1 };
const char* FormatName(int format) { return format == kMono8 ? "Mono8" : "BGR8"; }

// ms per frame by (library, format, threads), for the ratios and summary.
std::map<std::tuple<std::string, int, int>, double>& Results() {
  static auto* results = new std::map<std::tuple<std::string, int, int>, double>;
  return *results;
}

double MsPerFrame(std::chrono::steady_clock::duration elapsed, int64_t frames) {
  return std::chrono::duration<double, std::milli>(elapsed).count() / double(frames);
}

void BM_OpenCvRemap(benchmark::State& state) {
  const int format = int(state.range(0));
  const int threads = int(state.range(1));
  Setup& setup = Init();
  const auto& frames = format == kMono8 ? setup.mono : setup.bgr;
  cv::setNumThreads(threads);
  cv::Mat out;
  int64_t n = 0;
  const auto start = std::chrono::steady_clock::now();
  for (auto _ : state) {
    cv::remap(frames[size_t(n++ % kFrames)], out, setup.map1, setup.map2, cv::INTER_LINEAR,
              cv::BORDER_CONSTANT);
    benchmark::DoNotOptimize(out.data);
  }
  const double ms = MsPerFrame(std::chrono::steady_clock::now() - start, n);
  Results()[{"opencv", format, threads}] = ms;
  state.counters["ms_per_frame"] = ms;
  state.SetLabel(fmt::format("{} {} thread(s)", FormatName(format), threads));
}

void RunIris(benchmark::State& state, bool use_simd) {
  const int format = int(state.range(0));
  const int threads = int(state.range(1));
  Setup& setup = Init();
  const auto& mats = format == kMono8 ? setup.mono : setup.bgr;
  std::vector<drivers::Frame> frames;
  for (const cv::Mat& mat : mats) {
    frames.push_back(*drivers::Frame::FromBytes(
        kWidth, kHeight,
        format == kMono8 ? drivers::PixelFormat::kMono8 : drivers::PixelFormat::kBgr8,
        {mat.data, mat.total() * mat.elemSize()}));
  }
  auto pool = drivers::BufferPool::Create();
  const calib::UndistortApplyOptions options{
      .threads = threads, .pool = pool.get(), .use_simd = use_simd};
  int64_t n = 0;
  const auto start = std::chrono::steady_clock::now();
  for (auto _ : state) {
    auto out = setup.map.Apply(frames[size_t(n++ % kFrames)], options);
    if (!out.ok()) {
      state.SkipWithError(std::string(out.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(out->data.get());
  }
  const double ms = MsPerFrame(std::chrono::steady_clock::now() - start, n);
  Results()[{use_simd ? "iris" : "iris_scalar", format, threads}] = ms;
  state.counters["ms_per_frame"] = ms;
  const auto opencv = Results().find({"opencv", format, threads});
  if (opencv != Results().end()) {
    state.counters["opencv_ms_per_frame"] = opencv->second;
    state.counters["ratio_vs_opencv"] = opencv->second / ms;
  }
  state.SetLabel(fmt::format("{} {} thread(s)", FormatName(format), threads));
}

void BM_IrisUndistort(benchmark::State& state) { RunIris(state, true); }
void BM_IrisUndistortScalar(benchmark::State& state) { RunIris(state, false); }

void BM_IrisBuildMap(benchmark::State& state) {
  const geometry::Camera lens = Lens();
  for (auto _ : state) {
    auto map = calib::UndistortMap::Create(lens, calib::UndistortedCameraOptions{});
    benchmark::DoNotOptimize(map);
  }
}

// OpenCV first for each configuration, so the Iris run can quote it.
void Args(benchmark::internal::Benchmark* b) {
  for (int format : {kMono8, kBgr8}) {
    for (int threads : {1, 2}) b->Args({format, threads});
  }
}
BENCHMARK(BM_OpenCvRemap)
    ->Apply(Args)
    ->ArgNames({"bgr", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_IrisUndistort)
    ->Apply(Args)
    ->ArgNames({"bgr", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_IrisUndistortScalar)
    ->Apply(Args)
    ->ArgNames({"bgr", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_IrisBuildMap)->Unit(benchmark::kMillisecond)->Iterations(3);

void PrintSummary() {
  const auto& results = Results();
  if (results.empty()) return;
  fmt::print("\nUndistortion of {}x{} frames, ms per frame (ratio = OpenCV / Iris)\n", kWidth,
             kHeight);
  fmt::print("{:<6} {:>7} {:>10} {:>10} {:>7} {:>12}\n", "format", "threads", "opencv", "iris",
             "ratio", "iris scalar");
  for (int format : {kMono8, kBgr8}) {
    for (int threads : {1, 2}) {
      auto get = [&](const char* name) {
        const auto it = results.find({name, format, threads});
        return it == results.end() ? 0.0 : it->second;
      };
      const double opencv = get("opencv"), iris = get("iris"), scalar = get("iris_scalar");
      if (opencv == 0 && iris == 0 && scalar == 0) continue;
      fmt::print("{:<6} {:>7} {:>10.3f} {:>10.3f} {:>7.2f} {:>12.3f}\n", FormatName(format),
                 threads, opencv, iris, iris > 0 ? opencv / iris : 0.0, scalar);
    }
  }
}

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  iris::bench::PrintSummary();
  return 0;
}
