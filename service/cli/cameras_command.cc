// iris cameras: the cameras an irisd serves; iris camera ID: one camera's
// controls and statistics, and setting its controls. Over gRPC.
#include <fmt/format.h>
#include <grpcpp/client_context.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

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

struct CameraArgs {
  ClientOptions client;
  std::string camera_id;
  std::vector<std::string> settings;  // "name=value", in the order given
};

// "gain_db=6" as a SetControlRequest; InvalidArgument-style message otherwise.
bool ParseSetting(const std::string& setting, v1::SetControlRequest* request, std::string* error) {
  const size_t equals = setting.find('=');
  if (equals == std::string::npos || equals == 0) {
    *error = fmt::format("--set {}: expected NAME=VALUE, e.g. --set gain_db=6", setting);
    return false;
  }
  const std::string value = setting.substr(equals + 1);
  size_t used = 0;
  double number = 0;
  try {
    number = std::stod(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != value.size()) {
    *error = fmt::format("--set {}: {} is not a number", setting, value);
    return false;
  }
  request->set_name(setting.substr(0, equals));
  request->set_value(number);
  return true;
}

void PrintDescription(const v1::CameraDescription& description) {
  const v1::Camera& camera = description.camera();
  const v1::StreamStatistics& stats = description.statistics();
  std::cout << fmt::format("{}  {}\n  backend {}  model {}  serial {}  {}\n", camera.id(),
                           camera.uri(), camera.backend(), camera.model(), camera.serial(),
                           camera.connected() ? "connected" : "LOST (reconnecting)");
  std::cout << fmt::format(
      "  frames grabbed {}  missed at the camera {}  reconnects {}  {:.1f} fps\n"
      "  readers {}  frame calls {}\n",
      stats.frames_grabbed(), stats.frames_missed(), stats.reconnects(), stats.fps(),
      stats.subscribers(), stats.streams());
  // After a reconnect the camera came back with its defaults: these settings
  // it refused again, so its frames differ from what was set.
  for (const std::string& control : stats.controls_not_restored()) {
    std::cout << fmt::format("  WARNING: not restored after the reconnect: {}\n", control);
  }
  std::cout << "  controls\n";
  for (const v1::Control& control : description.controls()) {
    std::cout << fmt::format("    {:<16} {:>12g} {:<4} range {:g}..{:g}{}  default {:g}\n",
                             control.name(), control.value(), control.unit(), control.min(),
                             control.max(),
                             control.step() > 0 ? fmt::format(" step {:g}", control.step()) : "",
                             control.default_value());
  }
}

int RunCamera(const CameraArgs& args) {
  std::vector<v1::SetControlRequest> settings;
  for (const std::string& setting : args.settings) {
    v1::SetControlRequest request;
    std::string error;
    if (!ParseSetting(setting, &request, &error)) {
      std::cerr << "iris camera: " << error << "\n";
      return 2;
    }
    request.set_camera_id(args.camera_id);
    settings.push_back(std::move(request));
  }
  auto channel = MakeChannel(args.client);
  if (channel == nullptr) return 2;
  auto stub = v1::CameraService::NewStub(channel);
  // Each setting in turn; the first refused stops the rest, so that what
  // was set is a prefix of what was asked.
  for (const v1::SetControlRequest& request : settings) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + kCallTimeout);
    v1::Control control;
    const grpc::Status status = stub->SetControl(&context, request, &control);
    if (!status.ok()) {
      std::cerr << fmt::format("iris camera: {} = {:g}: {}\n", request.name(), request.value(),
                               DescribeStatus(status));
      return 1;
    }
    std::cerr << fmt::format("iris camera: {} set to {:g} {}\n", control.name(), control.value(),
                             control.unit());
  }
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + kCallTimeout);
  v1::GetCameraRequest request;
  request.set_camera_id(args.camera_id);
  v1::CameraDescription description;
  const grpc::Status status = stub->GetCamera(&context, request, &description);
  if (!status.ok()) {
    std::cerr << fmt::format("iris camera: {}: {}\n", args.client.server, DescribeStatus(status));
    return 1;
  }
  PrintDescription(description);
  return 0;
}

}  // namespace

void AddCamerasCommand(CLI::App& app, int* exit_code) {
  auto* cameras = app.add_subcommand("cameras", "List the cameras of an irisd (over gRPC)");
  auto client = std::make_shared<ClientOptions>();
  AddClientOptions(cameras, client.get());
  cameras->callback([exit_code, client] { *exit_code = RunCameras(*client); });

  auto* camera = app.add_subcommand(
      "camera", "One camera of an irisd: its statistics and controls, and setting them");
  auto args = std::make_shared<CameraArgs>();
  camera->add_option("id", args->camera_id, "Camera id, as `iris cameras` lists it")->required();
  camera->add_option("--set", args->settings,
                     "NAME=VALUE: set a control first (repeatable, in order), e.g. "
                     "--set exposure_us=8000");
  AddClientOptions(camera, &args->client);
  camera->callback([exit_code, args] { *exit_code = RunCamera(*args); });
}

}  // namespace iris::cli
