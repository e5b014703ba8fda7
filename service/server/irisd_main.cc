// irisd: serves the cameras of this host over gRPC.
//
//   irisd --listen 127.0.0.1:50051 --camera 'sim:checkerboard' --store /var/lib/iris
//         [--config irisd.yaml] [--discover] [--token-file F] [--tls-cert F --tls-key F]
//         [--max-streams-per-camera N]
//
// Flags override the config file. SIGINT/SIGTERM shut down cleanly.
#include <fmt/format.h>
#include <signal.h>
#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "iris/drivers/backends.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_manager.h"
#include "iris/server/camera_service.h"
#include "iris/server/current_calibration.h"
#include "iris/server/intrinsics_service.h"
#include "iris/server/server.h"

namespace iris::service {
namespace {

// A stream's queue beyond this buys latency, not smoothness (and 64 frames
// of 4K BGR are 1.6 GB).
constexpr int kMaxStreamQueueFrames = 64;

struct DaemonConfig {
  std::string listen = "127.0.0.1:50051";
  std::vector<std::string> cameras;
  bool discover = false;
  std::string store_dir = "iris-store";
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string token_file;
  int max_streams_per_camera = CameraServiceOptions{}.max_streams_per_camera;
  int stream_queue_frames = CameraServiceOptions{}.stream_queue_frames;
};

// The config file has the flags' names: listen, cameras (list), discover,
// store, tls_cert, tls_key, token_file, max_streams_per_camera,
// stream_queue_frames.
absl::Status LoadConfig(const std::string& path, DaemonConfig* config) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("config {}: {}", path, e.what()));
  }
  try {
    if (root["listen"]) config->listen = root["listen"].as<std::string>();
    if (root["cameras"]) config->cameras = root["cameras"].as<std::vector<std::string>>();
    if (root["discover"]) config->discover = root["discover"].as<bool>();
    if (root["store"]) config->store_dir = root["store"].as<std::string>();
    if (root["tls_cert"]) config->tls_cert_file = root["tls_cert"].as<std::string>();
    if (root["tls_key"]) config->tls_key_file = root["tls_key"].as<std::string>();
    if (root["token_file"]) config->token_file = root["token_file"].as<std::string>();
    if (root["max_streams_per_camera"]) {
      config->max_streams_per_camera = root["max_streams_per_camera"].as<int>();
    }
    if (root["stream_queue_frames"]) {
      config->stream_queue_frames = root["stream_queue_frames"].as<int>();
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("config {}: {}", path, e.what()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadToken(const std::string& path) {
  if (path.empty()) return std::string();
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot read token file {}", path));
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  if (token.empty()) return absl::InvalidArgumentError(fmt::format("token file {} is empty", path));
  return token;
}

int Run(int argc, char** argv) {
  CLI::App app{"irisd: camera acquisition and calibration service"};
  std::string config_path;
  DaemonConfig flags;
  app.add_option("--config", config_path, "YAML config file (flags override it)");
  auto* listen = app.add_option("--listen", flags.listen, "Address to listen on, host:port");
  auto* cameras = app.add_option("--camera", flags.cameras, "Camera URI to open (repeatable)");
  auto* discover = app.add_flag("--discover", flags.discover, "Also open every camera found");
  auto* store = app.add_option("--store", flags.store_dir, "Folder of the calibration store");
  auto* cert = app.add_option("--tls-cert", flags.tls_cert_file, "PEM certificate: serve TLS");
  auto* key = app.add_option("--tls-key", flags.tls_key_file, "PEM private key for --tls-cert");
  auto* token = app.add_option("--token-file", flags.token_file,
                               "File holding the bearer token clients must send");
  auto* max_streams =
      app.add_option("--max-streams-per-camera", flags.max_streams_per_camera,
                     "Frame streams one camera serves at once; more are RESOURCE_EXHAUSTED")
          ->check(CLI::PositiveNumber);
  auto* queue_frames =
      app.add_option("--stream-queue-frames", flags.stream_queue_frames,
                     "Frames a stream holds while its client is busy (1: newest only)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }

  DaemonConfig config;
  if (!config_path.empty()) {
    if (auto s = LoadConfig(config_path, &config); !s.ok()) {
      std::cerr << "irisd: " << s.message() << "\n";
      return 2;
    }
  }
  if (listen->count()) config.listen = flags.listen;
  if (cameras->count()) config.cameras = flags.cameras;
  if (discover->count()) config.discover = flags.discover;
  if (store->count()) config.store_dir = flags.store_dir;
  if (cert->count()) config.tls_cert_file = flags.tls_cert_file;
  if (key->count()) config.tls_key_file = flags.tls_key_file;
  if (token->count()) config.token_file = flags.token_file;
  if (max_streams->count()) config.max_streams_per_camera = flags.max_streams_per_camera;
  if (queue_frames->count()) config.stream_queue_frames = flags.stream_queue_frames;
  if (config.stream_queue_frames < 1 || config.stream_queue_frames > kMaxStreamQueueFrames) {
    std::cerr << "irisd: stream_queue_frames = " << config.stream_queue_frames << ": expected 1 to "
              << kMaxStreamQueueFrames << "\n";
    return 2;
  }
  if (config.max_streams_per_camera < 1) {
    std::cerr << "irisd: max_streams_per_camera = " << config.max_streams_per_camera
              << ": expected at least 1\n";
    return 2;
  }

  auto token_text = ReadToken(config.token_file);
  if (!token_text.ok()) {
    std::cerr << "irisd: " << token_text.status().message() << "\n";
    return 2;
  }

  // Signals are taken by one thread (sigwait), so block them everywhere first.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  CameraManagerOptions camera_options;
  camera_options.uris = config.cameras;
  camera_options.discover = config.discover;
  auto manager = CameraManager::Create(drivers::AllBackends(), camera_options);
  if (!manager.ok()) {
    std::cerr << "irisd: " << manager.status().message() << "\n";
    return 2;
  }
  const TokenAuth auth(*token_text);
  ShutdownFlag shutdown;
  ServiceContext context{manager->get(), &auth};
  context.shutdown = &shutdown;
  // The intrinsics store: a file it cannot read is skipped (and said), never fatal.
  std::vector<std::string> store_problems;
  auto calibrations = store::CalibrationStore::Open(config.store_dir, &store_problems);
  for (const std::string& problem : store_problems) {
    std::cerr << fmt::format("irisd: store {}: {}\n", config.store_dir, problem);
  }
  if (!calibrations.ok()) {
    std::cerr << "irisd: " << calibrations.status().message() << "\n";
    return 2;
  }
  context.store = calibrations->get();
  context.current_calibration = [calibration_store = context.store](const ManagedCamera& camera) {
    return CurrentCalibration(*calibration_store, camera);
  };

  std::vector<std::unique_ptr<grpc::Service>> services;
  services.push_back(std::make_unique<CameraServiceImpl>(
      context, CameraServiceOptions{.max_streams_per_camera = config.max_streams_per_camera,
                                    .stream_queue_frames = config.stream_queue_frames}));
  services.push_back(std::make_unique<CalibrationServiceImpl>(context));
  services.push_back(std::make_unique<IntrinsicsServiceImpl>(context));

  ServerOptions server_options;
  server_options.listen = config.listen;
  server_options.tls_cert_file = config.tls_cert_file;
  server_options.tls_key_file = config.tls_key_file;
  server_options.token = *token_text;
  server_options.shutdown = &shutdown;
  auto server = IrisServer::Start(server_options, std::move(services));
  if (!server.ok()) {
    std::cerr << "irisd: " << server.status().message() << "\n";
    return 1;
  }
  std::cout << fmt::format("irisd listening on {} (port {}), {} camera(s){}{}\n", config.listen,
                           (*server)->port(), (*manager)->cameras().size(),
                           auth.enabled() ? ", token required" : "",
                           config.tls_cert_file.empty() ? "" : ", TLS")
            << std::flush;
  for (const auto& camera : (*manager)->cameras()) {
    std::cout << fmt::format("  {}  {}  serial {}\n", camera->id, camera->uri, camera->info.serial);
  }
  std::cout << std::flush;

  std::thread waiter([&] {
    int signal_number = 0;
    sigwait(&signals, &signal_number);
    std::cout << fmt::format("irisd: signal {}, shutting down\n", signal_number) << std::flush;
    (*server)->Shutdown();
  });
  (*server)->Wait();
  waiter.join();
  return 0;
}

}  // namespace
}  // namespace iris::service

int main(int argc, char** argv) { return iris::service::Run(argc, argv); }
