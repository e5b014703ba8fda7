#include <glog/logging.h>

#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "commands.h"

int main(int argc, char** argv) {
  // Ceres reports through glog, e.g. a rank-deficient covariance as a
  // warning; the commands report that themselves (a standard deviation of inf).
  FLAGS_minloglevel = google::GLOG_ERROR;
  CLI::App app{"iris: camera acquisition and calibration"};
  app.set_version_flag("--version", "iris " IRIS_VERSION);
  app.require_subcommand(1);
  int exit_code = 0;
  iris::cli::AddListCommand(app, &exit_code);
  iris::cli::AddGrabCommand(app, &exit_code);
  iris::cli::AddCamerasCommand(app, &exit_code);
  iris::cli::AddStreamCommand(app, &exit_code);
  iris::cli::AddCalibrateCommand(app, &exit_code);
  iris::cli::AddRectifyCommand(app, &exit_code);
  iris::cli::AddIntrinsicsCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const std::exception& e) {  // a library's (OpenCV, the allocator): never a crash
    std::cerr << "iris: " << e.what() << "\n";
    return 1;
  }
  return exit_code;
}
