// The irisd binary as a deployment runs it (free port, token, TLS), and the
// gRPC subcommands of the iris CLI against it. Clients use the CLI's own
// channel helper (iris::client).
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "iris/cli/client.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris::cli {
namespace {

using ::testing::ContainsRegex;
using ::testing::HasSubstr;

constexpr const char* kCamera =
    "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=60&noise=0&shot_noise=0&hold=1000000";

using test_support::IrisdProcess;
using test_support::TempDir;

std::unique_ptr<IrisdProcess> StartIrisd(std::vector<std::string> args) {
  args.insert(args.begin(), {"--camera", kCamera});
  return IrisdProcess::Start(IRISD_PATH, std::move(args));
}

std::unique_ptr<grpc::ClientContext> Context() {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  return context;
}

grpc::Status ListCameras(const ClientOptions& options, v1::ListCamerasResponse* response) {
  std::string error;
  auto channel = MakeChannel(options, &error);
  EXPECT_NE(channel, nullptr) << error;
  if (channel == nullptr) return grpc::Status(grpc::StatusCode::UNKNOWN, error);
  auto context = Context();
  return v1::CameraService::NewStub(channel)->ListCameras(context.get(), {}, response);
}

grpc::Status StreamOneFrame(const ClientOptions& options, v1::Frame* frame) {
  auto channel = MakeChannel(options);
  auto context = Context();
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto reader = v1::CameraService::NewStub(channel)->StreamFrames(context.get(), request);
  if (reader->Read(frame)) {
    context->TryCancel();
    reader->Finish();
    return grpc::Status::OK;
  }
  return reader->Finish();
}

grpc::health::v1::HealthCheckResponse::ServingStatus Health(const ClientOptions& options) {
  auto context = Context();
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status =
      grpc::health::v1::Health::NewStub(MakeChannel(options))->Check(context.get(), {}, &response);
  EXPECT_TRUE(status.ok()) << DescribeStatus(status);
  return response.status();
}

test_support::CommandResult RunIris(const std::string& args) {
  return test_support::RunCommand(std::string(IRIS_CLI_PATH) + " " + args);
}

TEST(Irisd, PrintsThePortItChoseOnItsFirstLine) {
  auto irisd = StartIrisd({});
  ASSERT_NE(irisd, nullptr);
  EXPECT_THAT(irisd->first_line(), HasSubstr("irisd listening on 127.0.0.1:0"));
  EXPECT_GT(irisd->port(), 0);
  v1::ListCamerasResponse response;
  ASSERT_TRUE(ListCameras({.server = irisd->address()}, &response).ok());
  ASSERT_EQ(response.cameras_size(), 1);
  EXPECT_EQ(response.cameras(0).id(), "cam0");
}

TEST(Irisd, ATokenIsRequiredExceptForHealthChecks) {
  TempDir dir;
  const std::string token = dir.File("token", "s3cret-token\n");
  const std::string wrong = dir.File("wrong", "guess\n");
  auto irisd = StartIrisd({"--token-file", token});
  ASSERT_NE(irisd, nullptr);
  EXPECT_THAT(irisd->first_line(), HasSubstr("token required"));

  v1::ListCamerasResponse response;
  grpc::Status status = ListCameras({.server = irisd->address()}, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(status.error_message(), HasSubstr("authorization: Bearer"));
  status = ListCameras({.server = irisd->address(), .token_file = wrong}, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  v1::Frame frame;
  EXPECT_EQ(StreamOneFrame({.server = irisd->address()}, &frame).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);

  const ClientOptions right{.server = irisd->address(), .token_file = token};
  EXPECT_TRUE(ListCameras(right, &response).ok());
  EXPECT_TRUE(StreamOneFrame(right, &frame).ok());
  EXPECT_EQ(frame.width(), 320);
  EXPECT_EQ(Health({.server = irisd->address()}), grpc::health::v1::HealthCheckResponse::SERVING);
  EXPECT_TRUE(ListCameras(right, &response).ok()) << "still serving";
}

TEST(Irisd, ServesTlsToClientsThatTrustItsCertificate) {
  TempDir dir;
  const std::string key = dir.File("key.pem"), cert = dir.File("cert.pem");
  const std::string openssl = fmt::format(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
      "-addext subjectAltName=IP:127.0.0.1,DNS:localhost -keyout {} -out {} 2>/dev/null",
      key, cert);
  ASSERT_EQ(std::system(openssl.c_str()), 0) << openssl;
  auto irisd = StartIrisd({"--tls-cert", cert, "--tls-key", key});
  ASSERT_NE(irisd, nullptr);
  EXPECT_THAT(irisd->first_line(), HasSubstr("TLS"));

  const ClientOptions tls{.server = irisd->address(), .tls_ca_file = cert};
  v1::ListCamerasResponse response;
  grpc::Status status = ListCameras(tls, &response);
  EXPECT_TRUE(status.ok()) << DescribeStatus(status);
  v1::Frame frame;
  EXPECT_TRUE(StreamOneFrame(tls, &frame).ok());
  EXPECT_EQ(Health(tls), grpc::health::v1::HealthCheckResponse::SERVING);
  // Plaintext to a TLS port fails.
  status = ListCameras({.server = irisd->address()}, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);

  const test_support::CommandResult cli =
      RunIris(fmt::format("cameras --server {} --tls-ca {}", irisd->address(), cert));
  EXPECT_EQ(cli.exit_code, 0) << cli.output;
}

TEST(Irisd, StreamQueueOutsideOneToSixtyFourFramesIsRefusedAtStart) {
  for (const char* frames : {"0", "65"}) {
    const test_support::CommandResult result = test_support::RunCommand(
        fmt::format("{} --listen 127.0.0.1:0 --stream-queue-frames {}", IRISD_PATH, frames));
    EXPECT_EQ(result.exit_code, 2) << result.output;
    EXPECT_THAT(result.output, HasSubstr("expected 1 to 64")) << result.output;
  }
}

TEST(Irisd, MakeChannelSaysWhichFileItCannotRead) {
  std::string error;
  EXPECT_EQ(MakeChannel({.token_file = "/nonexistent/token"}, &error), nullptr);
  EXPECT_THAT(error, HasSubstr("/nonexistent/token"));
  EXPECT_EQ(MakeChannel({.tls_ca_file = "/nonexistent/ca.pem"}, &error), nullptr);
  EXPECT_THAT(error, HasSubstr("--tls-ca"));
}

TEST(IrisCli, CamerasAndStreamTalkToIrisd) {
  TempDir dir;
  const std::string token = dir.File("token", "cli-token\n");
  auto irisd = StartIrisd({"--token-file", token});
  ASSERT_NE(irisd, nullptr);
  const std::string connection =
      fmt::format("--server {} --token-file {}", irisd->address(), token);

  test_support::CommandResult result = RunIris("cameras " + connection);
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("cam0"));
  EXPECT_THAT(result.output, HasSubstr("connected"));
  EXPECT_THAT(result.output, HasSubstr("not calibrated"));

  result = RunIris(fmt::format("stream cam0 --count 4 --out {}/frames {}", dir.path(), connection));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("frames   4"));
  const cv::Mat image = cv::imread(dir.path() + "/frames/frame_000003.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(image.empty()) << result.output;
  EXPECT_EQ(image.cols, 320);
  EXPECT_EQ(image.rows, 240);

  result = RunIris(fmt::format("stream cam0 --count 3 --encoding jpeg --out {}/jpeg {}", dir.path(),
                               connection));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_FALSE(cv::imread(dir.path() + "/jpeg/frame_000002.jpg").empty());

  result = RunIris(fmt::format("stream cam0 --count 30 --max-fps 30 {}", connection));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("latency  median"));
  EXPECT_THAT(result.output, HasSubstr("by the stream"));

  result = RunIris(fmt::format("stream cam7 --count 1 {}", connection));
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("NOT_FOUND"));
  result = RunIris(fmt::format("stream cam0 --undistort --count 1 {}", connection));
  EXPECT_NE(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("has no calibration"));
  result = RunIris(fmt::format("cameras --server {}", irisd->address()));
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("UNAUTHENTICATED"));
}

TEST(IrisCli, CameraShowsItsControlsAndSetsThemInTheOrderGiven) {
  auto irisd = StartIrisd({});
  ASSERT_NE(irisd, nullptr);
  const std::string server = "--server " + irisd->address();

  test_support::CommandResult result =
      RunIris(fmt::format("camera cam0 --set gain_db=6 --set exposure_us=5000 {}", server));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("gain_db set to 6 dB"));
  EXPECT_THAT(result.output, HasSubstr("exposure_us set to 5000 us"));
  EXPECT_THAT(result.output, HasSubstr("frames grabbed"));
  EXPECT_THAT(result.output, HasSubstr("reconnects 0"));
  EXPECT_THAT(result.output, ContainsRegex("exposure_us +5000 us"));

  // A refused setting stops the ones after it: exposure stays at 5000.
  result = RunIris(fmt::format("camera cam0 --set gain_db=99 --set exposure_us=7000 {}", server));
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("OUT_OF_RANGE"));
  result = RunIris(fmt::format("camera cam0 {}", server));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, ContainsRegex("exposure_us +5000 us"));
  EXPECT_THAT(result.output, ContainsRegex("gain_db +6 dB"));

  const struct {
    std::string args;
    int exit_code;
    std::string says;
  } kBadInput[] = {
      {"camera cam0 --set gain", 2, "expected NAME=VALUE"},
      {"camera cam0 --set gain_db=loud", 2, "loud is not a number"},
      {"camera cam9", 1, "NOT_FOUND"},
  };
  for (const auto& bad : kBadInput) {
    result = RunIris(bad.args + " " + server);
    EXPECT_EQ(result.exit_code, bad.exit_code) << bad.args << ": " << result.output;
    EXPECT_THAT(result.output, HasSubstr(bad.says)) << bad.args;
  }
}

// As git and kubectl take them: connection flags before the subcommand, or
// the server from $IRIS_SERVER; flags after the subcommand win.
TEST(IrisCli, ConnectionFlagsWorkBeforeTheSubcommandAndFromTheEnvironment) {
  TempDir dir;
  const std::string token = dir.File("token", "cli-token\n");
  auto irisd = StartIrisd({"--token-file", token});
  ASSERT_NE(irisd, nullptr);

  test_support::CommandResult result =
      RunIris(fmt::format("--server {} --token-file {} cameras", irisd->address(), token));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("cam0"));

  result = RunIris(
      fmt::format("--server {} stream cam0 --count 2 --token-file {}", irisd->address(), token));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("frames   2"));

  result = test_support::RunCommand(fmt::format("IRIS_SERVER={} {} cameras --token-file {}",
                                                irisd->address(), IRIS_CLI_PATH, token));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("camera(s) on " + irisd->address()));

  // The subcommand's --server beats the one before it and the environment.
  result = test_support::RunCommand(
      fmt::format("IRIS_SERVER=127.0.0.1:1 {} --server 127.0.0.1:2 cameras --server {} "
                  "--token-file {}",
                  IRIS_CLI_PATH, irisd->address(), token));
  ASSERT_EQ(result.exit_code, 0) << result.output;

  result = test_support::RunCommand(
      fmt::format("IRIS_SERVER=127.0.0.1:1 {} cameras --token-file {}", IRIS_CLI_PATH, token));
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("127.0.0.1:1"));
}

}  // namespace
}  // namespace iris::cli
