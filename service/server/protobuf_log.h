// Protobuf's own log lines, rate-limited.
//
// Protobuf logs one ERROR line per message it refuses to parse (a string
// field that is not UTF-8, say), and every request's bytes are parsed: left
// alone, each hostile request would add a line to irisd's log, so a client
// would decide how large the log grows. irisd keeps the first lines of each
// minute and then counts the rest, said in one line when the next minute's
// first line comes.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace iris::service {

// Decides which of a stream of log lines are printed: at most
// `max_per_window` per window of `window_ns` (windows start at the first
// line after the previous one ended). Not thread-safe; the caller locks.
class LogLimiter {
 public:
  LogLimiter(int max_per_window, int64_t window_ns)
      : max_per_window_(max_per_window), window_ns_(window_ns) {}

  // The lines to print for `line` logged at `now_ns` (a monotonic clock):
  // none when it is suppressed; before it, when lines of the previous
  // window were suppressed, one saying how many.
  std::vector<std::string> Admit(int64_t now_ns, std::string_view line);

  int64_t suppressed_total() const { return suppressed_total_; }

 private:
  const int max_per_window_;
  const int64_t window_ns_;
  bool window_open_ = false;
  int64_t window_start_ns_ = 0;
  int printed_in_window_ = 0;
  int64_t suppressed_in_window_ = 0;
  int64_t suppressed_total_ = 0;
};

// Sends protobuf's log lines to stderr through a LogLimiter of
// `max_per_minute` lines a minute (on the monotonic clock). Call once, early
// in main; it replaces protobuf's default handler for the whole process.
void LimitProtobufLog(int max_per_minute = 20);

}  // namespace iris::service
