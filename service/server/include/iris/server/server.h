// irisd's gRPC server: the iris.v1 services, health checking and reflection
// on one port.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/geometry/camera_models.h"
#include "iris/server/camera_manager.h"
#include "iris/store/calibration_store.h"

// gRPC's own types, used here by pointer only: the services that include
// their generated headers bring the definitions.
namespace grpc {
class Server;
class ServerCredentials;
class Service;
}  // namespace grpc

namespace iris::service {

class Metrics;  // --metrics; private to the server (metrics.h)

// Bearer-token authentication: when irisd has a token, every call must carry
// the metadata "authorization: Bearer <token>" or gets UNAUTHENTICATED.
// Health checks and reflection stay open so that probes and generic clients
// can find the server.
class TokenAuth {
 public:
  explicit TokenAuth(std::string token) : token_(std::move(token)) {}

  bool enabled() const { return !token_.empty(); }
  // Whether the value of a call's "authorization" metadata is
  // "Bearer <token>", compared in constant time so that the token cannot be
  // guessed byte by byte.
  bool Accepts(std::string_view authorization) const;

 private:
  std::string token_;
};

// Raised once, when the server begins to shut down. Handlers that wait in a
// loop poll it, so that their calls end at once (UNAVAILABLE) instead of at
// the shutdown deadline. Thread-safe.
class ShutdownFlag {
 public:
  void Raise() { raised_.store(true); }
  bool raised() const { return raised_.load(); }

 private:
  std::atomic<bool> raised_{false};
};

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // host:port; port 0 picks a free one
  std::string tls_cert_file;               // PEM; TLS when both are set
  std::string tls_key_file;
  std::string token;  // bearer token; empty: no authentication
  // Frames are sent whole, so the send limit is raised from gRPC's 4 MiB
  // default (a 4K BGR frame is 25 MB). Clients must raise their receive
  // limit likewise.
  int max_message_bytes = 64 << 20;
  // What any request may weigh: an AddImage's 32 MiB image and the rest of
  // its message. Smaller per method (64 KiB but for AddImage), checked by
  // the handlers; larger ones are RESOURCE_EXHAUSTED before a handler runs.
  int max_receive_message_bytes = (32 << 20) + (64 << 10);
  // Raised first by IrisServer::Shutdown; borrowed, outlives the server.
  ShutdownFlag* shutdown = nullptr;
  // Counts every call (method, status code, latency); null: metrics are off.
  // Borrowed, outlives the server.
  Metrics* metrics = nullptr;
};

// The calibration a camera has now (from the intrinsics store, for the
// resolution it streams), or nullopt when it has none. Called from any
// handler thread at any time: must be thread-safe.
using CalibrationLookup = std::function<std::optional<geometry::Camera>(const ManagedCamera&)>;

// What every service handler shares. Borrowed; outlives the server.
struct ServiceContext {
  CameraManager* cameras = nullptr;
  const TokenAuth* auth = nullptr;
  // Filled by the owner of the intrinsics store; empty: no camera is
  // calibrated (undistorted frames are FAILED_PRECONDITION).
  CalibrationLookup current_calibration;
  // The intrinsics store (sessions commit to it); null: nothing is stored
  // and Commit is FAILED_PRECONDITION.
  store::CalibrationStore* store = nullptr;
  // The server's (ServerOptions::shutdown); null: never raised.
  const ShutdownFlag* shutdown = nullptr;
  // What the handlers count (frames sent, sessions, commits); null: metrics
  // are off.
  Metrics* metrics = nullptr;

  bool ShuttingDown() const { return shutdown != nullptr && shutdown->raised(); }
};

class IrisServer {
 public:
  // `services` are registered as given, after health and reflection.
  static absl::StatusOr<std::unique_ptr<IrisServer>> Start(
      const ServerOptions& options, std::vector<std::unique_ptr<grpc::Service>> services);
  ~IrisServer();
  IrisServer(const IrisServer&) = delete;
  IrisServer& operator=(const IrisServer&) = delete;

  int port() const { return port_; }
  void Wait();
  // Raises ServerOptions::shutdown, so that streams end at once, then ends
  // every other call within `grace` (they are cancelled) and stops.
  void Shutdown(absl::Duration grace = absl::Seconds(2));

 private:
  IrisServer() = default;
  std::vector<std::unique_ptr<grpc::Service>> services_;
  // Outlive server_: gRPC core's token check borrows them.
  std::shared_ptr<const TokenAuth> auth_;
  std::shared_ptr<grpc::ServerCredentials> credentials_;
  std::unique_ptr<grpc::Server> server_;
  ShutdownFlag* shutdown_ = nullptr;
  int port_ = 0;
  bool shut_down_ = false;
};

}  // namespace iris::service
