// What irisd --metrics adds to each frame it streams, beside the work the
// frame costs without it: StreamFrames copies the shared encoded message
// and gRPC serializes it, then the metrics count the frame and its bytes
// (the camera counters are read from the grabber when scraped, so they cost
// nothing per frame).
//
// Each run reports `core_share_at_240fps`: the fraction of one core this
// work takes for a 240 fps stream. The target: metrics under 1% of the
// frame work they sit beside.
//
//   metrics_bench [--benchmark_min_time=0.5]
#include <benchmark/benchmark.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/registry.h>

#include <chrono>
#include <string>

#include "iris/v1/camera.pb.h"
#include "metrics.h"

namespace iris::bench {
namespace {

constexpr double kFps = 240;

// A raw frame as StreamFrames sends it.
v1::Frame RawFrame(int width, int height, int channels) {
  v1::Frame frame;
  frame.set_sequence(1234);
  frame.set_width(width);
  frame.set_height(height);
  frame.set_stride(width * channels);
  frame.set_pixel_format(channels == 1 ? v1::PIXEL_FORMAT_MONO8 : v1::PIXEL_FORMAT_BGR8);
  frame.set_encoding(v1::ENCODING_RAW);
  frame.set_data(std::string(size_t(width) * height * channels, '\x7f'));
  return frame;
}

void ReportShare(benchmark::State& state, std::chrono::steady_clock::duration elapsed) {
  const double seconds_per_frame =
      std::chrono::duration<double>(elapsed).count() / double(state.iterations());
  state.counters["core_share_at_240fps"] = seconds_per_frame * kFps;
}

// The baseline: the copy of the shared message and its serialization.
void BM_FrameWork(benchmark::State& state) {
  const v1::Frame shared = RawFrame(int(state.range(0)), int(state.range(1)), 1);
  v1::Frame message;
  std::string wire;
  const auto start = std::chrono::steady_clock::now();
  for (auto _ : state) {
    message = shared;
    message.set_dropped_before(0);
    message.SerializeToString(&wire);
    benchmark::DoNotOptimize(wire.data());
  }
  ReportShare(state, std::chrono::steady_clock::now() - start);
}
BENCHMARK(BM_FrameWork)->Args({640, 480})->Args({1280, 960})->Unit(benchmark::kMicrosecond);

// What --metrics adds per frame: the message's size and StreamMetrics::FrameSent.
void BM_FrameMetrics(benchmark::State& state) {
  prometheus::Registry registry;
  const prometheus::Labels labels = {{"camera", "cam0"}, {"serial", "SIM-0001"}};
  service::StreamMetrics metrics(
      &prometheus::BuildCounter().Name("frames").Register(registry).Add(labels),
      &prometheus::BuildCounter().Name("bytes").Register(registry).Add(labels),
      &prometheus::BuildCounter().Name("dropped").Register(registry).Add(labels),
      &prometheus::BuildGauge().Name("clients").Register(registry).Add(labels));
  const v1::Frame message = RawFrame(int(state.range(0)), int(state.range(1)), 1);
  const auto start = std::chrono::steady_clock::now();
  for (auto _ : state) metrics.FrameSent(message.ByteSizeLong(), message.dropped_before());
  ReportShare(state, std::chrono::steady_clock::now() - start);
}
BENCHMARK(BM_FrameMetrics)->Args({640, 480})->Args({1280, 960})->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace iris::bench

BENCHMARK_MAIN();
