#include "protobuf_log.h"

#include <fmt/format.h>
#include <google/protobuf/stubs/logging.h>

#include <mutex>

#include "iris/drivers/clock.h"
#include "log.h"

namespace iris::service {

std::vector<std::string> LogLimiter::Admit(int64_t now_ns, std::string_view line) {
  std::vector<std::string> out;
  if (!window_open_ || now_ns - window_start_ns_ >= window_ns_) {
    if (suppressed_in_window_ > 0) {
      out.push_back(fmt::format("{} more line(s) like the above suppressed in {} s",
                                suppressed_in_window_, window_ns_ / 1'000'000'000));
    }
    window_open_ = true;
    window_start_ns_ = now_ns;
    printed_in_window_ = 0;
    suppressed_in_window_ = 0;
  }
  if (printed_in_window_ < max_per_window_) {
    ++printed_in_window_;
    out.emplace_back(line);
  } else {
    ++suppressed_in_window_;
    ++suppressed_total_;
  }
  return out;
}

namespace {

std::mutex log_mutex;
LogLimiter* log_limiter = nullptr;  // set once by LimitProtobufLog, never freed

LogLevel LevelOf(google::protobuf::LogLevel level) {
  switch (level) {
    case google::protobuf::LOGLEVEL_INFO:
      return LogLevel::kInfo;
    case google::protobuf::LOGLEVEL_WARNING:
      return LogLevel::kWarning;
    case google::protobuf::LOGLEVEL_ERROR:
    case google::protobuf::LOGLEVEL_FATAL:
      return LogLevel::kError;
  }
  return LogLevel::kError;
}

const char* LevelName(google::protobuf::LogLevel level) {
  switch (level) {
    case google::protobuf::LOGLEVEL_INFO:
      return "INFO";
    case google::protobuf::LOGLEVEL_WARNING:
      return "WARNING";
    case google::protobuf::LOGLEVEL_ERROR:
      return "ERROR";
    case google::protobuf::LOGLEVEL_FATAL:
      return "FATAL";
  }
  return "?";
}

void HandleProtobufLog(google::protobuf::LogLevel level, const char* filename, int line,
                       const std::string& message) {
  // The format of protobuf's default handler, so that log readers see the
  // same lines as before.
  const std::string text =
      fmt::format("[libprotobuf {} {}:{}] {}", LevelName(level), filename, line, message);
  std::vector<std::string> lines;
  {
    std::lock_guard<std::mutex> lock(log_mutex);
    // FATAL is followed by an abort: never hold it back.
    if (level == google::protobuf::LOGLEVEL_FATAL) {
      lines.push_back(text);
    } else {
      lines = log_limiter->Admit(drivers::MonotonicNowNs(), text);
    }
    for (const std::string& out : lines) LogLibraryLine(LevelOf(level), out);
  }
}

}  // namespace

void LimitProtobufLog(int max_per_minute) {
  {
    std::lock_guard<std::mutex> lock(log_mutex);
    if (log_limiter == nullptr) log_limiter = new LogLimiter(max_per_minute, 60'000'000'000);
  }
  google::protobuf::SetLogHandler(&HandleProtobufLog);
}

}  // namespace iris::service
