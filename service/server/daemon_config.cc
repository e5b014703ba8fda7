#include "iris/server/daemon_config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cmath>
#include <fstream>

#include "log.h"

namespace iris::service {
namespace {

// Sets `*value` from `root[key]` when the file has the key.
template <typename T>
absl::Status ReadSetting(YAML::Node& root, const char* key, const std::string& path, T* value) {
  try {
    const YAML::Node node = root[key];
    if (node) *value = node.as<T>();
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("config {}: {}: {}", path, key, e.what()));
  }
  return absl::OkStatus();
}

absl::Status ReadConfigFile(const std::string& path, DaemonConfig* config) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(fmt::format("config {}: {}", path, e.what()));
  }
  if (!root.IsNull() && !root.IsMap()) {
    return absl::InvalidArgumentError(
        fmt::format("config {}: expected a map of settings (key: value)", path));
  }
  for (absl::Status status : {
           ReadSetting(root, "listen", path, &config->listen),
           ReadSetting(root, "cameras", path, &config->cameras),
           ReadSetting(root, "discover", path, &config->discover),
           ReadSetting(root, "store", path, &config->store_dir),
           ReadSetting(root, "tls_cert", path, &config->tls_cert_file),
           ReadSetting(root, "tls_key", path, &config->tls_key_file),
           ReadSetting(root, "token_file", path, &config->token_file),
           ReadSetting(root, "max_streams_per_camera", path, &config->max_streams_per_camera),
           ReadSetting(root, "stream_queue_frames", path, &config->stream_queue_frames),
           ReadSetting(root, "max_streams_per_client", path, &config->max_streams_per_client),
           ReadSetting(root, "stream_idle_timeout_s", path, &config->stream_idle_timeout_s),
           ReadSetting(root, "session_lease_s", path, &config->session_lease_s),
           ReadSetting(root, "max_image_megapixels", path, &config->max_image_megapixels),
           ReadSetting(root, "image_memory_mib", path, &config->image_memory_mib),
           ReadSetting(root, "metrics", path, &config->metrics),
           ReadSetting(root, "log_format", path, &config->log_format),
       }) {
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

template <typename T>
void Override(const std::optional<T>& flag, T* value) {
  if (flag) *value = *flag;
}

}  // namespace

absl::StatusOr<DaemonConfig> LoadDaemonConfig(const DaemonFlags& flags) {
  DaemonConfig config;
  if (!flags.config_path.empty()) {
    if (absl::Status status = ReadConfigFile(flags.config_path, &config); !status.ok()) {
      return status;
    }
  }
  Override(flags.listen, &config.listen);
  Override(flags.cameras, &config.cameras);
  Override(flags.discover, &config.discover);
  Override(flags.store_dir, &config.store_dir);
  Override(flags.tls_cert_file, &config.tls_cert_file);
  Override(flags.tls_key_file, &config.tls_key_file);
  Override(flags.token_file, &config.token_file);
  Override(flags.max_streams_per_camera, &config.max_streams_per_camera);
  Override(flags.stream_queue_frames, &config.stream_queue_frames);
  Override(flags.max_streams_per_client, &config.max_streams_per_client);
  Override(flags.stream_idle_timeout_s, &config.stream_idle_timeout_s);
  Override(flags.session_lease_s, &config.session_lease_s);
  if (!(config.session_lease_s > 0 && config.session_lease_s <= 86400)) {
    return absl::InvalidArgumentError(
        fmt::format("session_lease_s = {}: expected seconds, more than 0 and at most 86400",
                    config.session_lease_s));
  }
  Override(flags.max_image_megapixels, &config.max_image_megapixels);
  Override(flags.image_memory_mib, &config.image_memory_mib);
  Override(flags.metrics, &config.metrics);
  Override(flags.log_format, &config.log_format);
  if (absl::StatusOr<LogFormat> format = ParseLogFormat(config.log_format); !format.ok()) {
    return format.status();
  }
  if (config.stream_queue_frames < 1 || config.stream_queue_frames > kMaxStreamQueueFrames) {
    return absl::InvalidArgumentError(fmt::format("stream_queue_frames = {}: expected 1 to {}",
                                                  config.stream_queue_frames,
                                                  kMaxStreamQueueFrames));
  }
  if (config.max_streams_per_camera < 1) {
    return absl::InvalidArgumentError(fmt::format(
        "max_streams_per_camera = {}: expected at least 1", config.max_streams_per_camera));
  }
  if (config.max_streams_per_client < 1 ||
      config.max_streams_per_client > config.max_streams_per_camera) {
    return absl::InvalidArgumentError(
        fmt::format("max_streams_per_client = {}: expected 1 to max_streams_per_camera ({})",
                    config.max_streams_per_client, config.max_streams_per_camera));
  }
  if (!(config.stream_idle_timeout_s >= 0 && std::isfinite(config.stream_idle_timeout_s))) {
    return absl::InvalidArgumentError(
        fmt::format("stream_idle_timeout_s = {}: expected seconds >= 0 (0: never)",
                    config.stream_idle_timeout_s));
  }
  for (const auto& [name, value] : {std::pair("max_image_megapixels", config.max_image_megapixels),
                                    std::pair("image_memory_mib", config.image_memory_mib)}) {
    if (value < 1) {
      return absl::InvalidArgumentError(fmt::format("{} = {}: expected at least 1", name, value));
    }
  }
  return config;
}

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  if (path.empty()) return std::string();
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot read token file {}", path));
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  if (token.empty()) return absl::InvalidArgumentError(fmt::format("token file {} is empty", path));
  return token;
}

}  // namespace iris::service
