// irisd's gRPC server: the iris.v1 services, health checking and reflection
// on one port.
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/codegen/service_type.h>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "auth.h"
#include "camera_manager.h"
#include "iris/geometry/camera_models.h"
#include "iris/store/calibration_store.h"

namespace iris::service {

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // host:port; port 0 picks a free one
  std::string tls_cert_file;               // PEM; TLS when both are set
  std::string tls_key_file;
  std::string token;  // bearer token; empty: no authentication
  // Frames are sent whole, so the message limit is raised from gRPC's 4 MiB
  // default (a 4K BGR frame is 25 MB). Clients must raise theirs likewise.
  int max_message_bytes = 64 << 20;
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
};

class IrisServer {
 public:
  // `services` are registered as given, after health and reflection.
  static absl::StatusOr<std::unique_ptr<IrisServer>> Start(
      const ServerOptions& options, std::vector<std::unique_ptr<grpc::Service>> services);
  ~IrisServer();

  int port() const { return port_; }
  void Wait();
  // Ends every call within `grace` (streams are cancelled) and stops.
  void Shutdown(absl::Duration grace = absl::Seconds(2));

 private:
  IrisServer() = default;
  std::vector<std::unique_ptr<grpc::Service>> services_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool shut_down_ = false;
};

}  // namespace iris::service
