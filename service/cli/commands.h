// Subcommands of the `iris` command line tool. Each Add*Command registers
// its options on `app`; when it runs it stores its exit code in `*exit_code`
// (0 success, 1 failure while running, 2 bad input).
#pragma once

namespace CLI {
class App;
}

namespace iris::cli {

void AddListCommand(CLI::App& app, int* exit_code);
void AddGrabCommand(CLI::App& app, int* exit_code);
// Over gRPC, to an irisd (client.h): `iris cameras` and `iris camera ID`,
// `iris stream`.
void AddCamerasCommand(CLI::App& app, int* exit_code);
void AddStreamCommand(CLI::App& app, int* exit_code);
void AddCalibrateCommand(CLI::App& app, int* exit_code);
// `iris rectify RIG.json`: rectified image pairs of two cameras of a rig.
void AddRectifyCommand(CLI::App& app, int* exit_code);
// `iris intrinsics ID`: a camera's stored calibration, over gRPC.
void AddIntrinsicsCommand(CLI::App& app, int* exit_code);

}  // namespace iris::cli
