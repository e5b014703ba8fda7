// irisd --metrics and --log-format json, through the binary: a scrape over
// plain HTTP on loopback shows the counters move with frames and calls, a
// bad address stops irisd at start, and a JSON log is JSON on every line.
#include <arpa/inet.h>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/codegen/client_unary_call.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "iris/v1/calibration.grpc.pb.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris {
namespace {

using test_support::ChildProcess;
using test_support::Eventually;
using test_support::TempDir;
using ::testing::HasSubstr;

constexpr const char* kCamera =
    "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=60&noise=0&shot_noise=0&hold=1000000";
constexpr const char* kTargetYaml = test_support::kSimCheckerboardYaml;

// irisd with `args`, its stderr to `stderr_path`, and the ports it printed.
struct Irisd {
  std::unique_ptr<ChildProcess> process;
  int port = 0;
  int metrics_port = 0;  // 0 without --metrics
  std::shared_ptr<grpc::Channel> channel;
};

int PortOn(const std::string& line) {
  const size_t at = line.find("(port ");
  return at == std::string::npos ? 0 : std::stoi(line.substr(at + 6));
}

std::optional<Irisd> StartIrisd(const std::vector<std::string>& args,
                                const std::string& stderr_path) {
  std::string command =
      fmt::format("exec '{}' --listen 127.0.0.1:0 --camera '{}'", IRISD_PATH, kCamera);
  for (const std::string& arg : args) command += fmt::format(" '{}'", arg);
  command += fmt::format(" 2>'{}'", stderr_path);
  Irisd irisd;
  irisd.process = ChildProcess::Start({"/bin/sh", "-c", command});
  if (irisd.process == nullptr) return std::nullopt;
  irisd.port = PortOn(irisd.process->ReadLine(std::chrono::seconds(60)));
  EXPECT_NE(irisd.port, 0) << "irisd did not start";
  if (irisd.port == 0) return std::nullopt;
  // The banner: the cameras, then the metrics' port.
  for (std::string line = irisd.process->ReadLine(std::chrono::seconds(10)); !line.empty();
       line = irisd.process->ReadLine(std::chrono::milliseconds(500))) {
    if (line.find("metrics on") != std::string::npos) {
      irisd.metrics_port = PortOn(line);
      break;
    }
  }
  irisd.channel = grpc::CreateChannel(fmt::format("127.0.0.1:{}", irisd.port),
                                      grpc::InsecureChannelCredentials());
  return irisd;
}

std::unique_ptr<grpc::ClientContext> Context() {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  return context;
}

// The body of GET `path` on 127.0.0.1:`port` (HTTP/1.0: the server closes
// the connection after the response); "" when the connection failed.
std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(uint16_t(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)) == 0) {
    const std::string request = fmt::format("GET {} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n", path);
    if (write(fd, request.data(), request.size()) == ssize_t(request.size())) {
      char buffer[4096];
      for (ssize_t n; (n = read(fd, buffer, sizeof(buffer))) > 0;) response.append(buffer, n);
    }
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

// The value of the sample of `name` whose labels include every one of
// `labels`, in a Prometheus text exposition; nullopt when there is none.
std::optional<double> Sample(const std::string& scrape, const std::string& name,
                             const std::map<std::string, std::string>& labels = {}) {
  std::istringstream lines(scrape);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind(name + "{", 0) != 0 && line.rfind(name + " ", 0) != 0) continue;
    bool matches = true;
    for (const auto& [key, value] : labels) {
      matches = matches && line.find(fmt::format("{}=\"{}\"", key, value)) != std::string::npos;
    }
    if (matches) return std::stod(line.substr(line.rfind(' ') + 1));
  }
  return std::nullopt;
}

v1::Camera FirstCamera(const std::shared_ptr<grpc::Channel>& channel) {
  v1::ListCamerasResponse cameras;
  auto context = Context();
  const grpc::Status status =
      v1::CameraService::NewStub(channel)->ListCameras(context.get(), {}, &cameras);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return cameras.cameras_size() > 0 ? cameras.cameras(0) : v1::Camera();
}

int StreamFrames(const std::shared_ptr<grpc::Channel>& channel, int count) {
  auto context = Context();
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto reader = v1::CameraService::NewStub(channel)->StreamFrames(context.get(), request);
  int read = 0;
  for (v1::Frame frame; read < count && reader->Read(&frame);) ++read;
  context->TryCancel();
  reader->Finish();
  return read;
}

TEST(IrisdMetrics, CountFramesBytesAndCallsAsAClientStreams) {
  TempDir dir("irisd_metrics");
  std::optional<Irisd> irisd =
      StartIrisd({"--store", dir.path(), "--metrics", "127.0.0.1:0"}, dir.File("stderr.log"));
  ASSERT_TRUE(irisd.has_value());
  ASSERT_NE(irisd->metrics_port, 0) << "no metrics port in the banner";
  const v1::Camera camera = FirstCamera(irisd->channel);
  const std::map<std::string, std::string> cam0 = {{"camera", "cam0"}, {"serial", camera.serial()}};

  ASSERT_EQ(StreamFrames(irisd->channel, 5), 5);
  const std::string before = HttpGet(irisd->metrics_port, "/metrics");
  ASSERT_THAT(before, HasSubstr("iris_camera_frames_total"));
  ASSERT_EQ(StreamFrames(irisd->channel, 10), 10);
  v1::GetCameraRequest unknown;
  unknown.set_camera_id("no-such-camera");
  v1::CameraDescription description;
  auto context = Context();
  EXPECT_EQ(v1::CameraService::NewStub(irisd->channel)
                ->GetCamera(context.get(), unknown, &description)
                .error_code(),
            grpc::StatusCode::NOT_FOUND);

  const std::map<std::string, std::string> list_ok = {
      {"method", "/iris.v1.CameraService/ListCameras"}, {"code", "OK"}};
  const std::map<std::string, std::string> get_not_found = {
      {"method", "/iris.v1.CameraService/GetCamera"}, {"code", "NOT_FOUND"}};
  // A call is counted once gRPC has sent its status, just after the client has it.
  std::string after;
  EXPECT_TRUE(Eventually([&] {
    after = HttpGet(irisd->metrics_port, "/metrics");
    return Sample(after, "iris_grpc_requests_total", get_not_found).has_value();
  })) << after;

  EXPECT_GT(Sample(after, "iris_camera_frames_total", cam0).value_or(0),
            Sample(before, "iris_camera_frames_total", cam0).value_or(0));
  EXPECT_GE(Sample(after, "iris_stream_frames_sent_total", cam0).value_or(0),
            Sample(before, "iris_stream_frames_sent_total", cam0).value_or(0) + 10);
  // Ten frames of 320x240 pixels, at least a byte each.
  EXPECT_GE(Sample(after, "iris_stream_bytes_sent_total", cam0).value_or(0),
            Sample(before, "iris_stream_bytes_sent_total", cam0).value_or(0) + 10 * 320 * 240);
  EXPECT_EQ(Sample(after, "iris_grpc_requests_total", list_ok), 1);
  EXPECT_EQ(Sample(after, "iris_grpc_requests_total", get_not_found), 1);
  EXPECT_EQ(Sample(after, "iris_grpc_request_duration_seconds_count", get_not_found), 1);
  EXPECT_EQ(Sample(after, "iris_camera_connected", cam0), 1);
  // A 60 fps camera: a frame every 17 ms, so a second is a generous bound.
  const std::optional<double> age = Sample(after, "iris_camera_last_frame_age_seconds", cam0);
  ASSERT_TRUE(age.has_value()) << after;
  EXPECT_GE(*age, 0);
  EXPECT_LT(*age, 1.0);
  EXPECT_EQ(irisd->process->Stop(SIGTERM), 0);
}

TEST(IrisdMetrics, CallsToMethodsIrisdDoesNotHaveAreCountedUnderOneLabel) {
  TempDir dir("irisd_metrics");
  std::optional<Irisd> irisd =
      StartIrisd({"--store", dir.path(), "--metrics", "127.0.0.1:0"}, dir.File("stderr.log"));
  ASSERT_TRUE(irisd.has_value());
  static const char kEmptyString[] = {0x0a, 0x00};  // field 1, ""
  grpc::Slice slice(kEmptyString, sizeof(kEmptyString));
  const grpc::ByteBuffer request(&slice, 1);
  for (int i = 0; i < 3; ++i) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::ByteBuffer response;
    grpc::internal::BlockingUnaryCall<grpc::ByteBuffer, grpc::ByteBuffer>(
        irisd->channel.get(),
        grpc::internal::RpcMethod(fmt::format("/made.up.Service/Method{}", i).c_str(),
                                  grpc::internal::RpcMethod::NORMAL_RPC),
        &context, request, &response);
  }
  std::string scrape;
  EXPECT_TRUE(Eventually([&] {
    scrape = HttpGet(irisd->metrics_port, "/metrics");
    return Sample(scrape, "iris_grpc_requests_total", {{"method", "unknown"}}) == 3;
  })) << scrape;
  EXPECT_THAT(scrape, ::testing::Not(HasSubstr("made.up")));
}

TEST(IrisdMetrics, ABadMetricsAddressStopsIrisdAtStartSayingWhy) {
  TempDir dir("irisd_metrics");
  for (const auto& [address, error] : {
           std::pair("9464", "metrics = '9464': expected host:port"),
           std::pair("127.0.0.1:99999", "metrics = '127.0.0.1:99999': expected host:port"),
           // TEST-NET-1: an address of no host here.
           std::pair("192.0.2.1:9464", "metrics = '192.0.2.1:9464': cannot listen there"),
       }) {
    const test_support::CommandResult result = test_support::RunCommand(
        fmt::format("timeout 30 '{}' --listen 127.0.0.1:0 --camera '{}' --store '{}' --metrics {}",
                    IRISD_PATH, kCamera, dir.path(), address));
    EXPECT_EQ(result.exit_code, 2) << result.output;
    EXPECT_THAT(result.output, HasSubstr(error));
  }
}

// With metrics on too: its server must not write to stderr either.
TEST(IrisdLogs, InJsonEveryStderrLineIsAnObjectAndCameraLinesNameTheCamera) {
  TempDir dir("irisd_logs");
  const std::string log = dir.File("stderr.log");
  std::optional<Irisd> irisd =
      StartIrisd({"--store", dir.path(), "--log-format", "json", "--metrics", "127.0.0.1:0"}, log);
  ASSERT_TRUE(irisd.has_value());
  const v1::Camera camera = FirstCamera(irisd->channel);
  // A session on the camera is created and closed: two lines about cam0.
  auto stub = v1::CalibrationService::NewStub(irisd->channel);
  v1::CreateSessionRequest create;
  create.set_camera_id("cam0");
  create.mutable_target()->set_target_yaml(kTargetYaml);
  v1::Session session;
  auto context = Context();
  ASSERT_TRUE(stub->CreateSession(context.get(), create, &session).ok());
  v1::CloseSessionRequest close;
  close.set_session_id(session.session_id());
  v1::CloseSessionResponse closed;
  context = Context();
  ASSERT_TRUE(stub->CloseSession(context.get(), close, &closed).ok());
  const std::string scrape = HttpGet(irisd->metrics_port, "/metrics");
  EXPECT_EQ(Sample(scrape, "iris_calibration_sessions_total", {{"event", "created"}}), 1);
  EXPECT_EQ(Sample(scrape, "iris_calibration_sessions_total", {{"event", "closed"}}), 1);
  EXPECT_EQ(Sample(scrape, "iris_calibration_session_duration_seconds_count"), 1);
  EXPECT_EQ(irisd->process->Stop(SIGTERM), 0);

  std::ifstream in(log);
  int lines = 0, camera_lines = 0;
  for (std::string line; std::getline(in, line); ++lines) {
    const nlohmann::json object = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    ASSERT_TRUE(object.is_object()) << "not a JSON object: " << line;
    EXPECT_TRUE(object.contains("time")) << line;
    EXPECT_TRUE(object.contains("level")) << line;
    ASSERT_TRUE(object.contains("message")) << line;
    if (object["message"].get<std::string>().find("calibration session") == std::string::npos) {
      continue;
    }
    ++camera_lines;
    EXPECT_EQ(object.value("camera", ""), "cam0") << line;
    EXPECT_EQ(object.value("serial", ""), camera.serial()) << line;
  }
  EXPECT_EQ(camera_lines, 2);
  EXPECT_GE(lines, camera_lines);
}

}  // namespace
}  // namespace iris
