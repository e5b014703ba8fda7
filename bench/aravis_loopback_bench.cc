// GigE Vision over loopback: frames per second of 512x512 Mono8 from the
// GigE Vision fake (aravis::FakeGvCamera, in process on 127.0.0.1) through
// the aravis: backend, at the fake's full rate, without packet loss and at 1%
// loss with the fake resending what the receiver asks for. The fake sends
// from one thread, which is the limit on loopback.
//
// Reports `frames_per_s`, `MB_per_s`, `missed` (sequence gaps) and
// `resent_packets` (the receiver's count).
//
//   aravis_loopback_bench [--benchmark_min_time=2]
#include <benchmark/benchmark.h>

#include <cstdint>
#include <memory>
#include <string>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "iris/drivers/aravis/aravis_backend.h"
#include "iris/drivers/aravis/testing/fake_gv_camera.h"

namespace iris::bench {
namespace {

// Another process listing cameras may hold the fake for a moment.
absl::StatusOr<std::unique_ptr<drivers::FrameSource>> OpenWithRetry(const std::string& uri) {
  const absl::Time deadline = absl::Now() + absl::Seconds(8);
  while (true) {
    auto source = drivers::aravis::OpenAravisCamera(uri);
    if (source.ok() || !absl::IsUnavailable(source.status()) || absl::Now() >= deadline) {
      return source;
    }
    absl::SleepFor(absl::Milliseconds(200));
  }
}

// state.range(0): GVSP packets lost per 1000.
void BM_GvLoopbackFullRate(benchmark::State& state) {
  auto fake =
      drivers::aravis::FakeGvCamera::Create({.lost_packet_ratio = double(state.range(0)) / 1000});
  if (!fake.ok()) {
    state.SkipWithError(std::string(fake.status().message()).c_str());
    return;
  }
  auto source = OpenWithRetry((*fake)->Uri());
  if (!source.ok() ||
      !(*source)->Start({.format = drivers::PixelFormat::kMono8, .fps = 1000}).ok()) {
    state.SkipWithError("cannot open and start the fake camera");
    return;
  }
  for (int i = 0; i < 10; ++i) (void)(*source)->Grab(absl::Seconds(2));  // warm up
  uint64_t first = 0, last = 0, frames = 0, bytes = 0;
  for (auto _ : state) {
    auto frame = (*source)->Grab(absl::Seconds(2));
    if (!frame.ok()) {
      state.SkipWithError(std::string(frame.status().message()).c_str());
      return;
    }
    if (frames == 0) first = frame->sequence;
    last = frame->sequence;
    ++frames;
    bytes += frame->size_bytes;
  }
  state.counters["frames_per_s"] = benchmark::Counter(double(frames), benchmark::Counter::kIsRate);
  state.counters["MB_per_s"] = benchmark::Counter(double(bytes) / 1e6, benchmark::Counter::kIsRate);
  state.counters["missed"] = double(frames > 0 ? last - first + 1 - frames : 0);
  state.counters["resent_packets"] = double((*source)->Statistics()["resent_packets"]);
}
BENCHMARK(BM_GvLoopbackFullRate)
    ->ArgName("lost_per_1000")
    ->Arg(0)
    ->Arg(10)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace iris::bench

BENCHMARK_MAIN();
