// The simulated camera's cost per frame at 1280x960: a full render (the
// renderer's default scene: blur, read and shot noise, vignetting) of a
// checkerboard and of an aprilgrid, beside the noise-free held view that the
// sim camera serves again without rendering. The render time bounds the
// frame rate a sim: camera with noise can deliver.
//
// Each iteration is one frame: the time column is per frame, in real time.
//
//   sim_render_bench [--benchmark_filter=Render] [--benchmark_min_time=0.5]
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"
#include "iris/sim/sim_camera.h"

namespace iris::bench {
namespace {

sim::SimScene SceneOrExit(const std::string& uri) {
  auto parsed = drivers::ParseCameraUri(uri);
  auto scene = parsed.ok() ? sim::SceneFromUri(*parsed) : parsed.status();
  if (!scene.ok()) {
    fmt::print(stderr, "{}: {}\n", uri, std::string(scene.status().message()));
    std::exit(1);
  }
  return *scene;
}

// One full render per iteration, a new pose each time (motion=jump).
void BM_Render(benchmark::State& state, const std::string& uri) {
  auto renderer = sim::Renderer::Create(SceneOrExit(uri));
  if (!renderer.ok()) {
    state.SkipWithError(std::string(renderer.status().message()).c_str());
    return;
  }
  auto pool = drivers::BufferPool::Create();
  (*renderer)->Render(0, {}, pool.get());  // warm up the per-thread scratch images
  uint64_t sequence = 1;
  for (auto _ : state) {
    drivers::Frame frame = (*renderer)->Render(sequence++, {}, pool.get());
    benchmark::DoNotOptimize(frame.data.get());
  }
}
BENCHMARK_CAPTURE(BM_Render, checkerboard, std::string("sim:checkerboard?motion=jump"))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Render, aprilgrid, std::string("sim:aprilgrid?motion=jump"))
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The sim camera's Grab of a held, noise-free view: the last frame's pixels
// again, no render. Its clock moves 5 ms per grab (more than a 240 fps
// period), so a frame is always due and what is timed is the work, not the
// pacing.
void BM_SimCameraHeldNoiseFreeGrab(benchmark::State& state) {
  auto clock = std::make_shared<drivers::ManualClock>();
  auto camera = sim::OpenSimCamera("sim:checkerboard?fps=240&noise=0&shot_noise=0&hold=1000000",
                                   {.clock = clock});
  if (!camera.ok() || !(*camera)->Start({}).ok()) {
    state.SkipWithError("cannot open and start the sim camera");
    return;
  }
  (void)(*camera)->Grab(absl::ZeroDuration());  // the one render
  for (auto _ : state) {
    clock->Advance(absl::Milliseconds(5));
    auto frame = (*camera)->Grab(absl::ZeroDuration());
    if (!frame.ok()) {
      state.SkipWithError(std::string(frame.status().message()).c_str());
      return;
    }
    benchmark::DoNotOptimize(frame->data.get());
  }
}
BENCHMARK(BM_SimCameraHeldNoiseFreeGrab)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace iris::bench

BENCHMARK_MAIN();
