// End-to-end frame streaming over loopback: irisd's CameraService (in this
// process) serving a simulated 1280x960 Mono8 camera at 240 fps to gRPC
// clients, raw and undistorted, 1 and 8 clients. Per run: frames per second
// per client, latency from the frame's host_timestamp_ns (when it reached
// irisd) to the client's receipt (same host, CLOCK_MONOTONIC), and frames
// dropped. Targets: >= 200 fps raw to one client, median latency < 5 ms.
//
// BM_CaptureUnderLoad: 32 raw streams (the most a camera allows) of one
// simulated 30 fps camera that renders every frame (noise on), with the
// grabber at normal priority (the baseline) and raised (irisd's default,
// CameraManagerOptions::capture_realtime_priority). Serving must not slow
// capture: the camera keeps >= 95% of its 30 fps, and the clients share what
// is left (min and max rate per client).
//
// BM_ServeUnderLoad: what serving costs, apart from capture. 32 streams (raw,
// PNG or JPEG) of one 30 fps 1280x960 simulated camera whose capture is
// cheap (noise-free and held still, so it delivers the same frame again
// without rendering), grabber at irisd's default priority. Per run: the
// camera's rate as a fraction of its native 30 fps (target >= 0.95), the
// clients' rates (min / mean / max) and the fairness min/max (target >= 0.7
// when the CPU cannot serve every client at the camera's rate). Clients with
// gRPC's default channel, and with a frame-sized receive window (as the iris
// CLI's): with the default, each connection's window grows from its own
// estimate, and streams whose window stays small wait longest in Write.
//
// BM_StalledClientMemory: a client in another process opens a stream and
// never reads, while one here reads at full rate; irisd's RSS must not grow.
//
//   streaming_bench [--duration_s=3] [--stall_s=60] [benchmark flags]
//
// The baseline it beats: a client that cannot keep up must cost the server
// nothing; a naive per-client queue would grow by 290 MB/s at 240 fps.
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "iris/backends/backends.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame.h"
#include "iris/server/camera_manager.h"
#include "iris/server/camera_service.h"
#include "iris/server/server.h"
#include "iris/sim/scene.h"
#include "iris/v1/camera.grpc.pb.h"

namespace iris::service {
namespace {

// Held still and noise-free, the sim reuses its frame: it feeds 240 fps.
constexpr const char* kCameraUri =
    "sim:checkerboard?width=1280&height=960&fps=240&noise=0&shot_noise=0&hold=1000000000";

// Renders every frame (noise): the capture has work of its own to do.
constexpr const char* kRenderingCameraUri = "sim:checkerboard?width=1280&height=960&fps=30";
constexpr double kRenderingCameraFps = 30;

// Cheap capture at 30 fps: the frame is rendered once and delivered again.
constexpr const char* kCheapCameraUri =
    "sim:checkerboard?width=1280&height=960&fps=30&noise=0&shot_noise=0&hold=1000000000";
constexpr double kCheapCameraFps = 30;

double g_duration_s = 3;  // per streaming run
double g_stall_s = 60;    // BM_StalledClientMemory

// `frame_window`: a fixed HTTP/2 receive window that holds a whole frame,
// as the iris CLI sets (service/cli/client.cc), instead of gRPC's default,
// which grows each connection's window from its own estimate.
std::shared_ptr<grpc::Channel> NewChannel(const std::string& address, bool frame_window = false) {
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(64 << 20);
  // One TCP connection per client, as separate client processes would have.
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  if (frame_window) {
    arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 4 << 20);
  }
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), arguments);
}

struct Server {
  std::unique_ptr<CameraManager> cameras;
  TokenAuth auth{""};
  std::unique_ptr<IrisServer> server;
  std::string address;

  // The server of kCameraUri, started once for every benchmark.
  static Server& Get() {
    static Server* instance = Start(kCameraUri, CameraManagerOptions{}).release();
    return *instance;
  }

  static std::unique_ptr<Server> Start(const char* uri, CameraManagerOptions options) {
    return std::unique_ptr<Server>([&] {
      auto* s = new Server;
      options.uris = {uri};
      auto cameras = CameraManager::Create(backends::AllBackends(), options);
      if (!cameras.ok()) {
        fmt::print(stderr, "streaming_bench: {}\n", std::string(cameras.status().message()));
        std::exit(1);
      }
      s->cameras = *std::move(cameras);
      const geometry::Camera lens = sim::SceneFromUri(*drivers::ParseCameraUri(uri))->camera;
      ServiceContext context{s->cameras.get(), &s->auth,
                             [lens](const ManagedCamera&) { return std::optional(lens); }};
      std::vector<std::unique_ptr<grpc::Service>> services;
      services.push_back(std::make_unique<CameraServiceImpl>(context));
      ServerOptions server_options;
      server_options.listen = "127.0.0.1:0";
      auto server = IrisServer::Start(server_options, std::move(services));
      if (!server.ok()) {
        fmt::print(stderr, "streaming_bench: {}\n", std::string(server.status().message()));
        std::exit(1);
      }
      s->server = *std::move(server);
      s->address = fmt::format("127.0.0.1:{}", s->server->port());
      return s;
    }());
  }
};

struct ClientResult {
  uint64_t frames = 0;
  uint64_t dropped = 0;
  std::vector<double> latency_ms;
  double seconds = 0;
};

// Reads a stream for `duration_s` after its first frame.
ClientResult RunClient(const std::string& address, const v1::FrameOptions& options,
                       double duration_s, bool frame_window = false) {
  auto stub = v1::CameraService::NewStub(NewChannel(address, frame_window));
  grpc::ClientContext context;
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  *request.mutable_options() = options;
  auto reader = stub->StreamFrames(&context, request);
  ClientResult result;
  v1::Frame frame;
  if (!reader->Read(&frame)) {
    fmt::print(stderr, "stream failed: {}\n", reader->Finish().error_message());
    return result;
  }
  result.latency_ms.reserve(size_t(300 * duration_s));
  const auto start = std::chrono::steady_clock::now();
  const auto end = start + std::chrono::duration<double>(duration_s);
  while (std::chrono::steady_clock::now() < end && reader->Read(&frame)) {
    const int64_t now = drivers::MonotonicNowNs();
    ++result.frames;
    result.dropped += frame.dropped_before();
    result.latency_ms.push_back(double(now - frame.host_timestamp_ns()) / 1e6);
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  context.TryCancel();
  reader->Finish();
  return result;
}

ClientResult RunClient(const std::string& address, bool undistort, double duration_s) {
  v1::FrameOptions options;
  options.set_undistort(undistort);
  return RunClient(address, options, duration_s);
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, size_t(p * double(values.size() - 1)));
  std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(k), values.end());
  return values[k];
}

// Args: {undistort (0/1), clients}.
void BM_Stream(benchmark::State& state) {
  const bool undistort = state.range(0) != 0;
  const int clients = int(state.range(1));
  Server& server = Server::Get();
  for (auto _ : state) {
    std::vector<ClientResult> results(static_cast<size_t>(clients));
    std::vector<std::thread> threads;
    for (int i = 0; i < clients; ++i) {
      threads.emplace_back(
          [&, i] { results[size_t(i)] = RunClient(server.address, undistort, g_duration_s); });
    }
    for (auto& thread : threads) thread.join();
    uint64_t frames = 0, dropped = 0;
    double seconds = 0;
    std::vector<double> latencies;
    for (const ClientResult& r : results) {
      frames += r.frames;
      dropped += r.dropped;
      seconds = std::max(seconds, r.seconds);
      latencies.insert(latencies.end(), r.latency_ms.begin(), r.latency_ms.end());
    }
    state.SetIterationTime(seconds);
    const double fps = seconds > 0 ? double(frames) / seconds : 0;
    state.counters["fps_per_client"] = fps / clients;
    state.counters["fps_total"] = fps;
    state.counters["MB_per_s"] = fps * 1280 * 960 / 1e6;
    state.counters["latency_p50_ms"] = Percentile(latencies, 0.5);
    state.counters["latency_p99_ms"] = Percentile(latencies, 0.99);
    state.counters["dropped_frac"] =
        frames + dropped > 0 ? double(dropped) / double(frames + dropped) : 0;
  }
  state.SetLabel(
      fmt::format("{} 1280x960 mono8, {} client(s)", undistort ? "undistorted" : "raw", clients));
}
BENCHMARK(BM_Stream)
    ->ArgNames({"undistort", "clients"})
    ->Args({0, 1})
    ->Args({0, 8})
    ->Args({1, 1})
    ->Args({1, 8})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// Runs `clients` clients at once (each `run_client`, which reads for
// g_duration_s) and sets the run's time and counters: the camera's rate, as
// frames/s and as a fraction of `native_fps`, and the clients' rates (min,
// mean, max) and fairness (min / max).
void MeasureCameraAndClients(benchmark::State& state, const drivers::Grabber& grabber, int clients,
                             double native_fps, const std::function<ClientResult()>& run_client) {
  std::vector<ClientResult> results(static_cast<size_t>(clients));
  std::vector<std::thread> threads;
  const uint64_t grabbed_before = grabber.Stats().frames_grabbed;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] { results[size_t(i)] = run_client(); });
  }
  for (auto& thread : threads) thread.join();
  if (clients == 0) std::this_thread::sleep_for(std::chrono::duration<double>(g_duration_s));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double camera_fps = double(grabber.Stats().frames_grabbed - grabbed_before) / seconds;
  double min_fps = clients > 0 ? 1e9 : 0, max_fps = 0, total = 0;
  for (const ClientResult& r : results) {
    const double fps = r.seconds > 0 ? double(r.frames) / r.seconds : 0;
    min_fps = std::min(min_fps, fps);
    max_fps = std::max(max_fps, fps);
    total += fps;
  }
  state.SetIterationTime(seconds);
  state.counters["camera_fps"] = camera_fps;
  state.counters["camera_frac"] = camera_fps / native_fps;
  state.counters["client_fps_min"] = min_fps;
  state.counters["client_fps_mean"] = clients > 0 ? total / clients : 0;
  state.counters["client_fps_max"] = max_fps;
  state.counters["fairness"] = max_fps > 0 ? min_fps / max_fps : 0;
}

// Args: {clients, capture priority (GrabberOptions::realtime_priority)}.
void BM_CaptureUnderLoad(benchmark::State& state) {
  const int clients = int(state.range(0));
  CameraManagerOptions options;
  options.capture_realtime_priority = int(state.range(1));
  // Its own server, stopped after the run: its camera renders all the time.
  std::unique_ptr<Server> server = Server::Start(kRenderingCameraUri, options);
  const drivers::Grabber& grabber = *server->cameras->cameras()[0]->grabber;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the grabber has started
  for (auto _ : state) {
    MeasureCameraAndClients(state, grabber, clients, kRenderingCameraFps,
                            [&] { return RunClient(server->address, false, g_duration_s); });
  }
  state.SetLabel(fmt::format("{} clients, grabber {}", clients, grabber.Stats().priority));
  server->server->Shutdown(absl::Seconds(1));
}
BENCHMARK(BM_CaptureUnderLoad)
    ->ArgNames({"clients", "priority"})
    ->Args({0, 0})  // the camera alone: its rate on this machine now
    ->Args({0, 10})
    ->Args({32, 0})
    ->Args({32, 10})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// Args: {encoding (iris.v1.Encoding: 1 raw, 2 PNG, 3 JPEG), clients,
// frame_window (0: gRPC's default client channel; 1: as the iris CLI's)}.
void BM_ServeUnderLoad(benchmark::State& state) {
  v1::FrameOptions options;
  options.set_encoding(v1::Encoding(state.range(0)));
  const int clients = int(state.range(1));
  const bool frame_window = state.range(2) != 0;
  std::unique_ptr<Server> server = Server::Start(kCheapCameraUri, CameraManagerOptions{});
  const drivers::Grabber& grabber = *server->cameras->cameras()[0]->grabber;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the grabber has started
  for (auto _ : state) {
    MeasureCameraAndClients(state, grabber, clients, kCheapCameraFps, [&] {
      return RunClient(server->address, options, g_duration_s, frame_window);
    });
  }
  const char* encoding = options.encoding() == v1::ENCODING_PNG    ? "PNG"
                         : options.encoding() == v1::ENCODING_JPEG ? "JPEG"
                                                                   : "raw";
  state.SetLabel(fmt::format("{} clients, {}, {} window, grabber {}", clients, encoding,
                             frame_window ? "frame-sized" : "default", grabber.Stats().priority));
  server->server->Shutdown(absl::Seconds(1));
}
BENCHMARK(BM_ServeUnderLoad)
    ->ArgNames({"encoding", "clients", "frame_window"})
    ->Args({v1::ENCODING_RAW, 0, 0})  // the camera alone
    ->Args({v1::ENCODING_RAW, 32, 0})
    ->Args({v1::ENCODING_RAW, 32, 1})
    ->Args({v1::ENCODING_PNG, 32, 0})
    ->Args({v1::ENCODING_PNG, 32, 1})
    ->Args({v1::ENCODING_JPEG, 32, 0})
    ->Args({v1::ENCODING_JPEG, 32, 1})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// Resident memory of this process, MB (VmRSS).
double RssMb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024;
  }
  return 0;
}

void BM_StalledClientMemory(benchmark::State& state) {
  Server& server = Server::Get();
  for (auto _ : state) {
    // Warm up: pools and gRPC buffers reach their steady size.
    RunClient(server.address, false, 0.5);
    // The stalled client is another process, as it would be: this process's
    // RSS is then the server's alone (plus the reading client's few frames).
    pid_t stalled = 0;
    std::string self = "streaming_bench", flag = "--stalled_client", address = server.address;
    char* child_argv[] = {self.data(), flag.data(), address.data(), nullptr};
    if (posix_spawn(&stalled, "/proc/self/exe", nullptr, nullptr, child_argv, environ) != 0) {
      state.SkipWithError("cannot start the stalled client");
      return;
    }
    std::this_thread::sleep_for(std::chrono::seconds(1));  // it subscribed, its buffers filled
    // RSS four times a second. The allocator settles over the first seconds
    // (per-thread arenas keep freed frame buffers), so growth is judged
    // after that: the slope of a line fitted to the rest.
    std::vector<std::pair<double, double>> samples;  // seconds, MB
    std::atomic<bool> done{false};
    const auto start = std::chrono::steady_clock::now();
    std::thread sampler([&] {
      while (!done) {
        samples.emplace_back(
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
            RssMb());
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
      }
    });
    // Meanwhile another client streams at full rate.
    const ClientResult fast = RunClient(server.address, false, g_stall_s);
    done = true;
    sampler.join();
    kill(stalled, SIGKILL);
    waitpid(stalled, nullptr, 0);
    const double settle_s = std::min(10.0, g_stall_s / 6);
    double max_mb = 0, settled_mb = 0, n = 0, st = 0, sm = 0, stt = 0, stm = 0;
    for (const auto& [t, mb] : samples) {
      max_mb = std::max(max_mb, mb);
      if (t < settle_s) continue;
      if (n == 0) settled_mb = mb;
      n += 1, st += t, sm += mb, stt += t * t, stm += t * mb;
    }
    const double slope = n >= 2 ? (n * stm - st * sm) / (n * stt - st * st) : 0;
    state.SetIterationTime(fast.seconds);
    state.counters["rss_start_MB"] = samples.empty() ? 0 : samples.front().second;
    state.counters["rss_settled_MB"] = settled_mb;
    state.counters["rss_end_MB"] = samples.empty() ? 0 : samples.back().second;
    state.counters["rss_max_MB"] = max_mb;
    state.counters["rss_slope_MB_per_min"] = slope * 60;
    state.counters["other_client_fps"] = fast.seconds > 0 ? double(fast.frames) / fast.seconds : 0;
  }
  state.SetLabel(fmt::format("a client stalled for {:g} s", g_stall_s));
}
BENCHMARK(BM_StalledClientMemory)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

// --stalled_client ADDR: open a stream, read one frame, then never again.
int RunStalledClient(const std::string& address) {
  auto stub = v1::CameraService::NewStub(NewChannel(address));
  grpc::ClientContext context;
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto reader = stub->StreamFrames(&context, request);
  v1::Frame frame;
  if (!reader->Read(&frame)) return 1;
  while (true) pause();  // killed by the benchmark
}

}  // namespace
}  // namespace iris::service

int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--stalled_client") {
    return iris::service::RunStalledClient(argv[2]);
  }
  signal(SIGPIPE, SIG_IGN);
  // Our flags, taken out before Google Benchmark sees the rest.
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--duration_s=", 0) == 0) {
      iris::service::g_duration_s = std::stod(arg.substr(13));
    } else if (arg.rfind("--stall_s=", 0) == 0) {
      iris::service::g_stall_s = std::stod(arg.substr(10));
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
