// irisd: serves the cameras of this host over gRPC.
//
//   irisd --listen 127.0.0.1:50051 --camera 'sim:checkerboard' --store /var/lib/iris
//         [--config irisd.yaml] [--discover] [--token-file F] [--tls-cert F --tls-key F]
//         [--max-streams-per-camera N] [--session-lease-s S] [--max-image-megapixels N]
//         [--image-memory-mib N] [--metrics 127.0.0.1:9464] [--log-format text|json]
//   irisd --version
//
// Flags override the config file (daemon_config.h). SIGINT/SIGTERM shut down
// cleanly.
#include <fmt/format.h>
#include <signal.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <optional>
#include <thread>

#include "iris/backends/backends.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_manager.h"
#include "iris/server/camera_service.h"
#include "iris/server/current_calibration.h"
#include "iris/server/daemon_config.h"
#include "iris/server/intrinsics_service.h"
#include "iris/server/server.h"
#include "log.h"
#include "metrics.h"
#include "protobuf_log.h"
#include "systemd_notify.h"

namespace iris::service {
namespace {

// Fills `*flags` from the command line. Returns the exit code when irisd
// must stop at once: 0 after --help, 2 for a bad flag (said on stderr).
std::optional<int> ParseCommandLine(int argc, char** argv, DaemonFlags* flags) {
  CLI::App app{"irisd: camera acquisition and calibration service"};
  app.set_version_flag("--version", "irisd " IRIS_VERSION);
  app.add_option("--config", flags->config_path, "YAML config file (flags override it)");
  app.add_option("--listen", flags->listen, "Address to listen on, host:port");
  app.add_option("--camera", flags->cameras, "Camera URI to open (repeatable)");
  // A flag function runs only when the flag is given (--discover=false included).
  app.add_flag_function(
      "--discover", [flags](std::int64_t count) { flags->discover = count > 0; },
      "Also open every camera found");
  app.add_option("--store", flags->store_dir, "Folder of the calibration store");
  app.add_option("--tls-cert", flags->tls_cert_file, "PEM certificate: serve TLS");
  app.add_option("--tls-key", flags->tls_key_file, "PEM private key for --tls-cert");
  app.add_option("--token-file", flags->token_file,
                 "File holding the bearer token clients must send");
  app.add_option("--max-streams-per-camera", flags->max_streams_per_camera,
                 "Frame streams one camera serves at once; more are RESOURCE_EXHAUSTED")
      ->check(CLI::PositiveNumber);
  app.add_option("--stream-queue-frames", flags->stream_queue_frames,
                 "Frames a stream holds while its client is busy (1: newest only)");
  app.add_option("--max-streams-per-client", flags->max_streams_per_client,
                 "Frame calls one connection has open on one camera; more are "
                 "RESOURCE_EXHAUSTED")
      ->check(CLI::PositiveNumber);
  app.add_option("--stream-idle-timeout", flags->stream_idle_timeout_s,
                 "Seconds a stream's client may take no frame before the stream ends (0: never)");
  app.add_option("--session-lease-s", flags->session_lease_s,
                 "Seconds a calibration session outlives its last call (watch, solve, ...) "
                 "before it closes itself and frees its camera");
  app.add_option("--max-image-megapixels", flags->max_image_megapixels,
                 "AddImage: larger images are RESOURCE_EXHAUSTED before decoding (default 50)")
      ->check(CLI::PositiveNumber);
  app.add_option("--image-memory-mib", flags->image_memory_mib,
                 "AddImage: memory all uploads at once may use to decode and detect; beyond, "
                 "RESOURCE_EXHAUSTED at once")
      ->check(CLI::PositiveNumber);
  app.add_option("--metrics", flags->metrics,
                 "host:port to serve Prometheus metrics on, at /metrics (default: off)");
  app.add_option("--log-format", flags->log_format,
                 "stderr lines as text (default) or json (one object a line)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  return std::nullopt;
}

int Fail(const absl::Status& status, int exit_code) {
  LogLine(LogLevel::kError, std::string(status.message()));
  return exit_code;
}

// SIGINT and SIGTERM, blocked in every thread (call before any starts) so
// that one thread takes them with sigwait.
sigset_t BlockShutdownSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);
  return signals;
}

// The intrinsics store: a file it cannot read is skipped (and said), never fatal.
absl::StatusOr<std::unique_ptr<store::CalibrationStore>> OpenStore(const std::string& dir) {
  std::vector<std::string> problems;
  auto calibrations = store::CalibrationStore::Open(dir, &problems);
  for (const std::string& problem : problems) {
    LogLine(LogLevel::kWarning, fmt::format("store {}: {}", dir, problem));
  }
  return calibrations;
}

std::vector<std::unique_ptr<grpc::Service>> MakeServices(const ServiceContext& context,
                                                         const DaemonConfig& config) {
  std::vector<std::unique_ptr<grpc::Service>> services;
  services.push_back(std::make_unique<CameraServiceImpl>(
      context,
      CameraServiceOptions{.max_streams_per_camera = config.max_streams_per_camera,
                           .max_streams_per_client = config.max_streams_per_client,
                           .stream_idle_timeout = absl::Seconds(config.stream_idle_timeout_s),
                           .stream_queue_frames = config.stream_queue_frames}));
  services.push_back(std::make_unique<CalibrationServiceImpl>(
      context, CalibrationServiceOptions{
                   .session_lease = absl::Seconds(config.session_lease_s),
                   .max_image_pixels = int64_t(config.max_image_megapixels) * 1'000'000,
                   .image_memory_bytes = int64_t(config.image_memory_mib) << 20}));
  services.push_back(std::make_unique<IntrinsicsServiceImpl>(context));
  return services;
}

void PrintBanner(const DaemonConfig& config, const IrisServer& server, const CameraManager& cameras,
                 const TokenAuth& auth) {
  std::cout << fmt::format("irisd listening on {} (port {}), {} camera(s){}{}\n", config.listen,
                           server.port(), cameras.cameras().size(),
                           auth.enabled() ? ", token required" : "",
                           config.tls_cert_file.empty() ? "" : ", TLS")
            << std::flush;
  for (const auto& camera : cameras.cameras()) {
    std::cout << fmt::format("  {}  {}  serial {}\n", camera->id, camera->uri, camera->info.serial);
  }
  std::cout << std::flush;
}

// Serves until SIGINT or SIGTERM (in `signals`, blocked), then shuts down.
void ServeUntilSignal(IrisServer* server, const sigset_t& signals, SystemdNotifier* systemd) {
  std::thread waiter([&] {
    int signal_number = 0;
    sigwait(&signals, &signal_number);
    std::cout << fmt::format("irisd: signal {}, shutting down\n", signal_number) << std::flush;
    systemd->Stopping();
    server->Shutdown();
  });
  server->Wait();
  waiter.join();
}

int Run(int argc, char** argv) {
  // Before any request is parsed: a bad one must not write a line each.
  LimitProtobufLog();
  DaemonFlags flags;
  if (std::optional<int> exit_code = ParseCommandLine(argc, argv, &flags)) return *exit_code;
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig(flags);
  if (!config.ok()) return Fail(config.status(), 2);
  SetLogFormat(*ParseLogFormat(config->log_format));  // checked by LoadDaemonConfig
  absl::StatusOr<std::string> token = ReadTokenFile(config->token_file);
  if (!token.ok()) return Fail(token.status(), 2);

  const sigset_t signals = BlockShutdownSignals();
  auto cameras = CameraManager::Create(backends::AllBackends(),
                                       {.uris = config->cameras, .discover = config->discover});
  if (!cameras.ok()) return Fail(cameras.status(), 2);
  auto calibrations = OpenStore(config->store_dir);
  if (!calibrations.ok()) return Fail(calibrations.status(), 2);
  std::unique_ptr<Metrics> metrics;
  if (!config->metrics.empty()) {
    absl::StatusOr<std::unique_ptr<Metrics>> served = Metrics::Serve(config->metrics, **cameras);
    if (!served.ok()) return Fail(served.status(), 2);
    metrics = *std::move(served);
  }

  const TokenAuth auth(*token);
  ShutdownFlag shutdown;
  ServiceContext context{cameras->get(), &auth};
  context.shutdown = &shutdown;
  context.store = calibrations->get();
  context.metrics = metrics.get();
  context.current_calibration = [calibration_store = context.store](const ManagedCamera& camera) {
    return CurrentCalibration(*calibration_store, camera);
  };
  auto server = IrisServer::Start({.listen = config->listen,
                                   .tls_cert_file = config->tls_cert_file,
                                   .tls_key_file = config->tls_key_file,
                                   .token = *token,
                                   .shutdown = &shutdown,
                                   .metrics = metrics.get()},
                                  MakeServices(context, *config));
  if (!server.ok()) return Fail(server.status(), 1);
  PrintBanner(*config, **server, **cameras, auth);
  if (metrics != nullptr) {
    std::cout << fmt::format("  metrics on {} (port {}), at /metrics\n", config->metrics,
                             metrics->port())
              << std::flush;
  }
  SystemdNotifier systemd;
  systemd.Ready();
  ServeUntilSignal(server->get(), signals, &systemd);
  return 0;
}

}  // namespace
}  // namespace iris::service

int main(int argc, char** argv) { return iris::service::Run(argc, argv); }
