#include "log.h"

#include <fmt/format.h>
#include <grpc/support/log.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "iris/server/camera_manager.h"

namespace iris::service {
namespace {

std::atomic<LogFormat> log_format{LogFormat::kText};
std::mutex write_mutex;

const char* LevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
  }
  return "info";
}

// One write per line, so that lines of different threads never mix.
void Write(const std::string& line) {
  std::lock_guard lock(write_mutex);
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

std::string JsonLine(LogLevel level, std::string_view message, const ManagedCamera* camera) {
  nlohmann::ordered_json line;
  line["time"] = absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(), absl::UTCTimeZone());
  line["level"] = LevelName(level);
  line["message"] = std::string(message);
  if (camera != nullptr) {
    line["camera"] = camera->id;
    line["serial"] = camera->info.serial;
  }
  // Bytes that are not UTF-8 (a client's echoed id) are replaced, not thrown on.
  return line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

void LogGrpcLine(gpr_log_func_args* args) {
  const LogLevel level = args->severity == GPR_LOG_SEVERITY_ERROR  ? LogLevel::kError
                         : args->severity == GPR_LOG_SEVERITY_INFO ? LogLevel::kInfo
                                                                   : LogLevel::kWarning;
  LogLibraryLine(level, fmt::format("[grpc {}:{}] {}", args->file, args->line, args->message));
}

}  // namespace

absl::StatusOr<LogFormat> ParseLogFormat(std::string_view name) {
  if (name == "text") return LogFormat::kText;
  if (name == "json") return LogFormat::kJson;
  return absl::InvalidArgumentError(
      fmt::format("log_format = {}: expected text or json", std::string(name)));
}

void SetLogFormat(LogFormat format) {
  log_format = format;
  // In text, gRPC keeps its own format, as before.
  if (format == LogFormat::kJson) gpr_set_log_function(&LogGrpcLine);
}

void LogLine(LogLevel level, std::string_view message, const ManagedCamera* camera) {
  if (log_format == LogFormat::kJson) {
    Write(JsonLine(level, message, camera));
  } else {
    Write(fmt::format("irisd: {}\n", message));
  }
}

void LogLibraryLine(LogLevel level, std::string_view text) {
  if (log_format == LogFormat::kJson) {
    Write(JsonLine(level, text, nullptr));
  } else {
    Write(fmt::format("{}\n", text));
  }
}

}  // namespace iris::service
