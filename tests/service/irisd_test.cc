// The irisd binary as a deployment runs it (free port, token, TLS), and the
// gRPC subcommands of the iris CLI against it. Clients use the CLI's own
// channel helper (service/cli/client.h).
#include <fcntl.h>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <string>
#include <vector>

#include "client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "iris/v1/camera.grpc.pb.h"

namespace iris::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr const char* kCamera =
    "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=60&noise=0&shot_noise=0&hold=1000000";

class TempDir {
 public:
  TempDir() {
    char pattern[] = "/tmp/irisd_test_XXXXXX";
    path_ = mkdtemp(pattern);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string File(const std::string& name, const std::string& text = "") const {
    const std::string path = path_ + "/" + name;
    if (!text.empty()) std::ofstream(path) << text;
    return path;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// irisd on 127.0.0.1 with port 0: the port it chose is on its first line,
// "irisd listening on ... (port N)". Stopped with SIGTERM.
class Irisd {
 public:
  static std::unique_ptr<Irisd> Start(std::vector<std::string> args) {
    args.insert(args.begin(), {IRISD_PATH, "--listen", "127.0.0.1:0", "--camera", kCamera});
    int out[2];
    if (pipe(out) != 0) return nullptr;
    const pid_t pid = fork();
    if (pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      std::vector<char*> argv;
      for (auto& arg : args) argv.push_back(arg.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    auto irisd = std::unique_ptr<Irisd>(new Irisd(pid, out[0]));
    irisd->first_line_ = irisd->ReadLine(std::chrono::seconds(20));
    std::smatch match;
    if (!std::regex_search(irisd->first_line_, match, std::regex(R"(\(port (\d+)\))"))) {
      ADD_FAILURE() << "irisd said: '" << irisd->first_line_ << "'";
      return nullptr;
    }
    irisd->port_ = std::stoi(match[1]);
    return irisd;
  }

  ~Irisd() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    close(stdout_);
  }

  int port() const { return port_; }
  std::string address() const { return fmt::format("127.0.0.1:{}", port_); }
  const std::string& first_line() const { return first_line_; }

 private:
  Irisd(pid_t pid, int stdout_fd) : pid_(pid), stdout_(stdout_fd) {}

  std::string ReadLine(std::chrono::milliseconds timeout) {
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd fd{stdout_, POLLIN, 0};
      if (poll(&fd, 1, 100) <= 0) continue;
      char c;
      if (read(stdout_, &c, 1) != 1) break;
      if (c == '\n') break;
      line.push_back(c);
    }
    return line;
  }

  pid_t pid_;
  int stdout_;
  int port_ = 0;
  std::string first_line_;
};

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

struct Result {
  int exit_code = -1;
  std::string output;
};

Result RunIris(const std::string& args) {
  const std::string command = std::string(IRIS_CLI_PATH) + " " + args + " 2>&1";
  Result result;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  std::array<char, 4096> chunk;
  size_t n;
  while ((n = fread(chunk.data(), 1, chunk.size(), pipe)) > 0)
    result.output.append(chunk.data(), n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

TEST(Irisd, PrintsThePortItChoseOnItsFirstLine) {
  auto irisd = Irisd::Start({});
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
  auto irisd = Irisd::Start({"--token-file", token});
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
  auto irisd = Irisd::Start({"--tls-cert", cert, "--tls-key", key});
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

  const Result cli =
      RunIris(fmt::format("cameras --server {} --tls-ca {}", irisd->address(), cert));
  EXPECT_EQ(cli.exit_code, 0) << cli.output;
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
  auto irisd = Irisd::Start({"--token-file", token});
  ASSERT_NE(irisd, nullptr);
  const std::string connection =
      fmt::format("--server {} --token-file {}", irisd->address(), token);

  Result result = RunIris("cameras " + connection);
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

}  // namespace
}  // namespace iris::cli
