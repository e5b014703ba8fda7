// iris intrinsics: a camera's stored calibration, from irisd's
// IntrinsicsService, printed to stdout as OpenCV YAML, ROS camera_info YAML
// or JSON.
#include <fmt/format.h>
#include <grpcpp/client_context.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>
#include <memory>

#include "commands.h"
#include "iris/cli/client.h"
#include "iris/v1/calibration.grpc.pb.h"

namespace iris::cli {
namespace {

struct IntrinsicsOptions {
  std::string camera_id;
  std::string format = "opencv";
  int version = 0;
  int width = 0;
  int height = 0;
  ClientOptions client;
};

int RunIntrinsics(const IntrinsicsOptions& options) {
  v1::ExportCalibrationRequest request;
  request.mutable_which()->set_camera_id(options.camera_id);
  request.mutable_which()->set_version(options.version);
  request.mutable_which()->set_width(options.width);
  request.mutable_which()->set_height(options.height);
  if (options.format == "opencv") {
    request.set_format(v1::EXPORT_FORMAT_OPENCV_YAML);
  } else if (options.format == "ros") {
    request.set_format(v1::EXPORT_FORMAT_ROS_YAML);
  } else {
    request.set_format(v1::EXPORT_FORMAT_JSON);
  }
  auto channel = MakeChannel(options.client);
  if (channel == nullptr) return 2;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::ExportCalibrationResponse response;
  const grpc::Status status =
      v1::IntrinsicsService::NewStub(channel)->ExportCalibration(&context, request, &response);
  if (!status.ok()) {
    std::cerr << fmt::format("iris intrinsics: {}: {}\n", options.client.server,
                             DescribeStatus(status));
    const auto code = status.error_code();
    return code == grpc::StatusCode::NOT_FOUND || code == grpc::StatusCode::INVALID_ARGUMENT ? 2
                                                                                             : 1;
  }
  std::cout << response.text() << std::flush;
  return 0;
}

}  // namespace

void AddIntrinsicsCommand(CLI::App& app, int* exit_code) {
  auto* command = app.add_subcommand("intrinsics",
                                     "Print a camera's stored calibration from irisd (over gRPC)");
  auto options = std::make_shared<IntrinsicsOptions>();
  command->add_option("camera", options->camera_id, "Camera id, e.g. cam0 (see `iris cameras`)")
      ->required();
  command
      ->add_option("--format", options->format,
                   "opencv (cv::FileStorage calib.yaml), ros (camera_info YAML) or json (the "
                   "store's record)")
      ->check(CLI::IsMember({"opencv", "ros", "json"}))
      ->capture_default_str();
  command->add_option("--version", options->version, "A version of its history (0: the newest)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  command->add_option("--width", options->width, "Image size, when it has several")
      ->check(CLI::NonNegativeNumber);
  command->add_option("--height", options->height)->check(CLI::NonNegativeNumber);
  AddClientOptions(command, &options->client);
  command->callback([exit_code, options] { *exit_code = RunIntrinsics(*options); });
}

}  // namespace iris::cli
