// irisd's log lines on stderr: as text ("irisd: <message>", as always) or,
// with --log-format json, one JSON object a line for log collectors:
//
//   {"time":"2026-01-02T03:04:05.678Z","level":"info","message":"...",
//    "camera":"cam0","serial":"SIM-0001"}
//
// "camera" and "serial" are there when the line is about a camera.
// Thread-safe: lines from different threads never interleave.
#pragma once

#include <string_view>

#include "absl/status/statusor.h"

namespace iris::service {

struct ManagedCamera;

enum class LogFormat { kText, kJson };
enum class LogLevel { kInfo, kWarning, kError };

// "text" or "json"; InvalidArgument naming the value otherwise.
absl::StatusOr<LogFormat> ParseLogFormat(std::string_view name);

// Before the first line, as irisd starts; text until then. Also routes
// gRPC's own log lines through LogLine, so that a JSON log stays JSON.
void SetLogFormat(LogFormat format);

// `camera` is borrowed for the call; null when the line is about none.
void LogLine(LogLevel level, std::string_view message, const ManagedCamera* camera = nullptr);
inline void LogLine(std::string_view message, const ManagedCamera* camera = nullptr) {
  LogLine(LogLevel::kInfo, message, camera);
}

// A line of a library's own (protobuf, gRPC): as the library wrote it in
// text, its "message" in JSON.
void LogLibraryLine(LogLevel level, std::string_view text);

}  // namespace iris::service
