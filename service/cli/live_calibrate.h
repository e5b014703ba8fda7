// `iris calibrate --camera ID`: a live calibration session on an irisd's
// camera over gRPC (CalibrationService), beside the offline
// `iris calibrate --images DIR` of calibrate_command.cc, whose subcommand it
// shares: --target, --model, --json, --out, --ros and the --fix-* flags mean
// the same in both.
//
//   iris calibrate --camera cam0 --target target.yaml [--model radtan5]
//                  [--views 15] [--no-commit] [--take-over] [--json F] [--server host:port]
//
// Progress (views, coverage, rejections) goes to stderr, redrawn with '\r'
// on a terminal; the result summary to stdout. Ctrl-C closes the session.
// The open WatchSession keeps the session's lease while views are collected,
// and Solve and Commit follow at once, so a session in use never expires.
#pragma once

#include <string>
#include <vector>

#include "iris/cli/client.h"

namespace CLI {
class App;
}

namespace iris::cli {

struct LiveCalibrateOptions {
  std::string camera_id;  // set: the live path
  int views = 15;
  bool no_commit = false;
  bool take_over = false;  // close the camera's current session first
  double timeout_s = 300;  // for collecting the views
  ClientOptions client;
};

// What the offline command's options give the live one.
struct SharedCalibrateOptions {
  std::string target_path;
  std::string model = "radtan5";
  std::string out_json;
  std::string out_yaml;
  std::string out_ros;
  bool fix_principal_point = false;
  bool fix_aspect_ratio = false;
  std::vector<std::string> fixed_terms;  // "k1", "p1", ...
};

// Adds --camera (excluding --images, when `calibrate` has it), --views,
// --no-commit, --timeout and the client options to `calibrate`.
void AddLiveCalibrateOptions(CLI::App* calibrate, LiveCalibrateOptions* options);

// Runs the session; the exit code: 0 done, 1 failed while running, 2 bad
// input, 130 interrupted.
int RunLiveCalibrate(const LiveCalibrateOptions& live, const SharedCalibrateOptions& shared);

}  // namespace iris::cli
