// irisd's settings: the defaults, overridden by its config file (YAML),
// overridden by its command line.
//
//   DaemonFlags flags;                       // filled by the command line
//   flags.config_path = "/etc/iris/irisd.yaml";
//   flags.listen = "0.0.0.0:50051";
//   absl::StatusOr<DaemonConfig> config = LoadDaemonConfig(flags);
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_service.h"

namespace iris::service {

// A stream's queue beyond this buys latency, not smoothness (and 64 frames
// of 4K BGR are 1.6 GB).
inline constexpr int kMaxStreamQueueFrames = 64;

struct DaemonConfig {
  std::string listen = "127.0.0.1:50051";  // host:port
  std::vector<std::string> cameras;        // URIs, opened in this order
  bool discover = false;                   // also open every camera found
  std::string store_dir = "iris-store";    // folder of the calibration store
  std::string tls_cert_file;               // PEM; TLS when both are set
  std::string tls_key_file;
  std::string token_file;  // first line: the bearer token; empty: none
  int max_streams_per_camera = CameraServiceOptions{}.max_streams_per_camera;  // >= 1
  int stream_queue_frames = CameraServiceOptions{}.stream_queue_frames;  // 1..kMaxStreamQueueFrames
  // >= 1, at most max_streams_per_camera
  int max_streams_per_client = CameraServiceOptions{}.max_streams_per_client;
  // Seconds, >= 0; 0: never
  double stream_idle_timeout_s = absl::ToDoubleSeconds(CameraServiceOptions{}.stream_idle_timeout);
  // Seconds a calibration session outlives its last call (calibration_service.h); > 0.
  double session_lease_s = 30;
  // AddImage: the largest image a session without a size takes, and the
  // memory every AddImage at once may use (CalibrationServiceOptions).
  int max_image_megapixels = int(CalibrationServiceOptions{}.max_image_pixels / 1'000'000);  // >= 1
  int image_memory_mib = int(CalibrationServiceOptions{}.image_memory_bytes >> 20);          // >= 1
  // host:port to serve Prometheus metrics on (/metrics); empty: off.
  std::string metrics;
  std::string log_format = "text";  // "text" or "json" (one object a line)
};

// What the command line gave; nullopt keeps the config file's value, or the
// default.
struct DaemonFlags {
  std::string config_path;  // empty: no config file
  std::optional<std::string> listen;
  std::optional<std::vector<std::string>> cameras;
  std::optional<bool> discover;
  std::optional<std::string> store_dir;
  std::optional<std::string> tls_cert_file;
  std::optional<std::string> tls_key_file;
  std::optional<std::string> token_file;
  std::optional<int> max_streams_per_camera;
  std::optional<int> stream_queue_frames;
  std::optional<int> max_streams_per_client;
  std::optional<double> stream_idle_timeout_s;
  std::optional<double> session_lease_s;
  std::optional<int> max_image_megapixels;
  std::optional<int> image_memory_mib;
  std::optional<std::string> metrics;
  std::optional<std::string> log_format;
};

// The defaults, then the config file at `flags.config_path` (when given),
// then the flags. The file is a YAML map with the flags' names: listen,
// cameras (a list), discover, store, tls_cert, tls_key, token_file,
// max_streams_per_camera, stream_queue_frames, max_streams_per_client,
// stream_idle_timeout_s, session_lease_s, max_image_megapixels,
// image_memory_mib, metrics, log_format. Other keys are ignored.
//
// Errors (InvalidArgument):
// - "config <path>: ..." for a file that cannot be read, is not YAML or not
//   a map, or has a value of the wrong type (naming its key);
// - "<setting> = <value>: expected ..." for max_streams_per_camera,
//   max_image_megapixels or image_memory_mib below 1, stream_queue_frames
//   outside 1..kMaxStreamQueueFrames, max_streams_per_client outside
//   1..max_streams_per_camera, stream_idle_timeout_s negative or not finite,
//   session_lease_s not a positive number of seconds (at most a day), or
//   log_format neither text nor json, from the file or the flags.
absl::StatusOr<DaemonConfig> LoadDaemonConfig(const DaemonFlags& flags);

// The bearer token on the first line of the file at `path`, without
// trailing white space; "" for an empty path. NotFound when the file cannot
// be read, InvalidArgument when the token is empty; both name the file.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path);

}  // namespace iris::service
