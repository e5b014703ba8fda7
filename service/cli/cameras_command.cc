// iris cameras: the cameras an irisd serves, over gRPC.
#include <fmt/format.h>
#include <grpcpp/client_context.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>
#include <memory>

#include "commands.h"
#include "iris/cli/client.h"
#include "iris/v1/camera.grpc.pb.h"

namespace iris::cli {
namespace {

constexpr auto kCallTimeout = std::chrono::seconds(10);

std::string FormatSummary(const v1::Camera& camera) {
  std::string summary;
  for (const auto& f : camera.formats()) {
    std::string name = v1::PixelFormat_Name(f.pixel_format());
    if (name.rfind("PIXEL_FORMAT_", 0) == 0) name = name.substr(13);
    for (char& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
    summary += fmt::format("{}{} {}x{}@{:g}", summary.empty() ? "" : ", ", name, f.width(),
                           f.height(), f.max_fps());
  }
  return summary.empty() ? "-" : summary;
}

int RunCameras(const ClientOptions& client) {
  auto channel = MakeChannel(client);
  if (channel == nullptr) return 2;
  auto stub = v1::CameraService::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kCallTimeout);
  v1::ListCamerasResponse response;
  const grpc::Status status = stub->ListCameras(&context, {}, &response);
  if (!status.ok()) {
    std::cerr << fmt::format("iris cameras: {}: {}\n", client.server, DescribeStatus(status));
    return 1;
  }
  std::cout << fmt::format("{} camera(s) on {}\n", response.cameras_size(), client.server);
  for (const v1::Camera& camera : response.cameras()) {
    std::cout << fmt::format(
        "{}  {}\n  backend {}  serial {}  {}  {}\n  formats {}\n", camera.id(), camera.uri(),
        camera.backend(), camera.serial(), camera.connected() ? "connected" : "LOST (reconnecting)",
        camera.calibrated() ? "calibrated" : "not calibrated", FormatSummary(camera));
  }
  return 0;
}

}  // namespace

void AddCamerasCommand(CLI::App& app, int* exit_code) {
  auto* cameras = app.add_subcommand("cameras", "List the cameras of an irisd (over gRPC)");
  auto client = std::make_shared<ClientOptions>();
  AddClientOptions(cameras, client.get());
  cameras->callback([exit_code, client] { *exit_code = RunCameras(*client); });
}

}  // namespace iris::cli
