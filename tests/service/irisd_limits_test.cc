// irisd under hostile load: requests without a token are refused before
// their message is read, each method takes requests of its own size only,
// and 64 hostile clients at once leave irisd's memory within its budget.
// Memory is irisd's own: VmRSS and VmHWM (peak) from /proc/PID/status.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "iris/v1/calibration.grpc.pb.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris {
namespace {

using test_support::IrisdProcess;
using test_support::TempDir;
using ::testing::HasSubstr;

constexpr const char* kCamera =
    "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=30&noise=0&shot_noise=0&hold=1000000";
constexpr const char* kToken = "hostile-test-token";

// Under ASan, irisd's freed memory waits in the allocator's quarantine
// (256 MiB by default) before it is reused, so its RSS says nothing about
// what irisd holds: the memory bounds are checked in the normal build only.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kRssMeasuresIrisd = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kRssMeasuresIrisd = false;
#else
constexpr bool kRssMeasuresIrisd = true;
#endif
#else
constexpr bool kRssMeasuresIrisd = true;
#endif

// A field of /proc/PID/status in bytes ("VmRSS", "VmHWM"); -1 if absent.
int64_t ProcStatusBytes(pid_t pid, const std::string& field) {
  std::ifstream status(fmt::format("/proc/{}/status", pid));
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stoll(line.substr(field.size() + 1)) * 1024;
  }
  return -1;
}

std::string Mib(int64_t bytes) { return fmt::format("{:.0f} MiB", bytes / 1048576.0); }

// CreateSession of an image session on a 9x6 checkerboard, with the token.
bool CreateSessionWithToken(v1::CalibrationService::Stub& stub) {
  grpc::ClientContext context;
  context.AddMetadata("authorization", std::string("Bearer ") + kToken);
  v1::CreateSessionRequest request;
  request.mutable_target()->set_target_yaml(test_support::kSimCheckerboardYaml);
  v1::Session session;
  return stub.CreateSession(&context, request, &session).ok();
}

// One serialized AddImageRequest of `image_bytes` bytes, shared (not copied)
// by every call that sends it.
class BigAddImage {
 public:
  explicit BigAddImage(size_t image_bytes) {
    v1::AddImageRequest request;
    request.set_session_id("0123456789abcdef");
    request.set_image(std::string(image_bytes, '\x7f'));
    bytes_ = request.SerializeAsString();
  }
  grpc::ByteBuffer Buffer() const {
    grpc::Slice slice(bytes_.data(), bytes_.size(), grpc::Slice::STATIC_SLICE);
    return grpc::ByteBuffer(&slice, 1);
  }

 private:
  std::string bytes_;
};

// Sends `request` as a unary call of `method` on a channel of its own (a
// client of its own), with `token` unless empty; the status.
grpc::Status SendRaw(const std::string& address, const std::string& method,
                     const grpc::ByteBuffer& request, const std::string& token,
                     std::chrono::milliseconds cancel_after = std::chrono::milliseconds(0)) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  arguments.SetMaxSendMessageSize(-1);
  auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), arguments);
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  if (!token.empty()) context.AddMetadata("authorization", std::string("Bearer ") + token);
  grpc::ByteBuffer response;
  std::mutex mutex;
  std::condition_variable done_cv;
  bool done = false;
  grpc::Status status;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &request, &response, [&](grpc::Status s) {
    std::lock_guard lock(mutex);
    status = std::move(s);
    done = true;
    done_cv.notify_all();
  });
  std::unique_lock lock(mutex);
  if (cancel_after.count() > 0 && !done_cv.wait_for(lock, cancel_after, [&] { return done; })) {
    context.TryCancel();
  }
  done_cv.wait(lock, [&] { return done; });
  return status;
}

struct Irisd {
  TempDir dir{"irisd_limits"};
  std::unique_ptr<IrisdProcess> process;
  int64_t idle_rss = 0;

  explicit Irisd(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"--camera",     kCamera,
                                     "--store",      dir.File("store"),
                                     "--token-file", dir.File("token", std::string(kToken) + "\n")};
    args.insert(args.end(), extra.begin(), extra.end());
    process = IrisdProcess::Start(IRISD_PATH, args);
    if (process == nullptr) return;
    // Idle: after one call has set up what every call uses.
    grpc::ClientContext context;
    context.AddMetadata("authorization", std::string("Bearer ") + kToken);
    v1::ListCamerasResponse cameras;
    v1::CameraService::NewStub(
        grpc::CreateChannel(process->address(), grpc::InsecureChannelCredentials()))
        ->ListCameras(&context, {}, &cameras);
    idle_rss = ProcStatusBytes(process->process().pid(), "VmRSS");
  }
  pid_t pid() const { return process->process().pid(); }
  int64_t Peak() const { return ProcStatusBytes(pid(), "VmHWM"); }
};

TEST(IrisdLimits, RequestsWithoutTheTokenAreRefusedBeforeTheirMessageIsRead) {
  Irisd irisd;
  ASSERT_NE(irisd.process, nullptr);
  constexpr int kClients = 24;
  const BigAddImage request(30 << 20);  // under the receive limit: refused for the token only
  std::vector<grpc::Status> statuses(kClients);
  std::vector<std::thread> clients;
  for (int i = 0; i < kClients; ++i) {
    clients.emplace_back([&, i] {
      statuses[i] = SendRaw(irisd.process->address(), "/iris.v1.CalibrationService/AddImage",
                            request.Buffer(), i % 2 == 0 ? "" : "wrong-token");
    });
  }
  for (std::thread& client : clients) client.join();
  for (int i = 0; i < kClients; ++i) {
    EXPECT_EQ(statuses[i].error_code(), grpc::StatusCode::UNAUTHENTICATED)
        << i << ": " << statuses[i].error_message();
  }
  EXPECT_THAT(statuses[0].error_message(), HasSubstr("authorization: Bearer"));
  const int64_t peak = irisd.Peak();
  std::cout << fmt::format("idle RSS {}, peak {} after {} unauthenticated 30 MiB AddImage calls\n",
                           Mib(irisd.idle_rss), Mib(peak), kClients);
  // Whole messages would be 24 x 30 MiB; refused at their headers they cost
  // the transport's windows only.
  if (kRssMeasuresIrisd) {
    EXPECT_LT(peak - irisd.idle_rss, 64 << 20)
        << "idle " << Mib(irisd.idle_rss) << ", peak " << Mib(peak);
  }
}

TEST(IrisdLimits, MethodsWithoutImagesRefuseLargeRequestsSayingWhy) {
  Irisd irisd;
  ASSERT_NE(irisd.process, nullptr);
  v1::GetCameraRequest request;
  request.set_camera_id(std::string(2 << 20, 'c'));
  grpc::ByteBuffer buffer;
  bool own_buffer = false;
  ASSERT_TRUE(
      grpc::SerializationTraits<v1::GetCameraRequest>::Serialize(request, &buffer, &own_buffer)
          .ok());
  const grpc::Status status =
      SendRaw(irisd.process->address(), "/iris.v1.CameraService/GetCamera", buffer, kToken);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("GetCameraRequest request is 2097"));
  EXPECT_THAT(status.error_message(), HasSubstr("at most 65536"));

  // Beyond AddImage's limit, gRPC itself refuses, for any method.
  const BigAddImage huge(40 << 20);
  const grpc::Status too_big = SendRaw(
      irisd.process->address(), "/iris.v1.CalibrationService/AddImage", huge.Buffer(), kToken);
  EXPECT_EQ(too_big.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << too_big.error_message();
}

// 64 clients at once, each doing one hostile thing, on an irisd with a short
// session lease.
TEST(IrisdLimits, SixtyFourHostileClientsStayWithinTheMemoryBudget) {
  Irisd irisd({"--session-lease-s", "2"});
  ASSERT_NE(irisd.process, nullptr);
  const std::string address = irisd.process->address();
  const BigAddImage big(30 << 20);
  v1::CreateSessionRequest huge_target;
  huge_target.mutable_target()->set_target_yaml(std::string(1 << 20, '#'));
  grpc::ByteBuffer huge_target_buffer;
  bool own = false;
  ASSERT_TRUE(grpc::SerializationTraits<v1::CreateSessionRequest>::Serialize(
                  huge_target, &huge_target_buffer, &own)
                  .ok());

  std::atomic<int> unauthenticated{0}, exhausted{0}, cancelled{0}, sessions{0}, killed{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 64; ++i) {
    clients.emplace_back([&, i] {
      switch (i % 4) {
        case 0:  // oversized, without a token
          if (SendRaw(address, "/iris.v1.CalibrationService/AddImage", big.Buffer(), "")
                  .error_code() == grpc::StatusCode::UNAUTHENTICATED)
            ++unauthenticated;
          break;
        case 1:  // a 1 MiB target spec
          if (SendRaw(address, "/iris.v1.CalibrationService/CreateSession", huge_target_buffer,
                      kToken)
                  .error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED)
            ++exhausted;
          break;
        case 2: {  // a frame stream, cancelled mid-call
          grpc::ClientContext context;
          context.AddMetadata("authorization", std::string("Bearer ") + kToken);
          v1::StreamFramesRequest request;
          request.set_camera_id("cam0");
          auto stream = v1::CameraService::NewStub(
                            grpc::CreateChannel(address, grpc::InsecureChannelCredentials()))
                            ->StreamFrames(&context, request);
          v1::Frame frame;
          stream->Read(&frame);
          context.TryCancel();
          while (stream->Read(&frame)) {
          }
          if (stream->Finish().error_code() == grpc::StatusCode::CANCELLED) ++cancelled;
          break;
        }
        case 3: {
          if (i % 8 == 3) {  // a session, abandoned
            auto stub = v1::CalibrationService::NewStub(
                grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
            if (CreateSessionWithToken(*stub)) ++sessions;
          } else {  // a streaming client, killed
            auto cli = test_support::ChildProcess::Start(
                {"/bin/sh", "-c",
                 fmt::format("exec {} stream cam0 --server {} --token-file {} >/dev/null 2>&1",
                             IRIS_CLI_PATH, address, irisd.dir.File("token"))});
            std::this_thread::sleep_for(std::chrono::milliseconds(500));
            if (cli != nullptr && cli->Stop(SIGKILL) == 128 + SIGKILL) ++killed;
          }
          break;
        }
      }
    });
  }
  for (std::thread& client : clients) client.join();
  const int64_t peak = irisd.Peak();
  const int64_t after = ProcStatusBytes(irisd.pid(), "VmRSS");
  std::cout << fmt::format(
      "64 hostile clients: idle RSS {}, peak {}, after {} ({} unauthenticated, {} too large, {} "
      "streams cancelled, {} sessions, {} killed)\n",
      Mib(irisd.idle_rss), Mib(peak), Mib(after), unauthenticated.load(), exhausted.load(),
      cancelled.load(), sessions.load(), killed.load());
  EXPECT_EQ(unauthenticated, 16);
  EXPECT_EQ(exhausted, 16);
  EXPECT_EQ(cancelled, 16);
  EXPECT_EQ(sessions, 8);  // the session limit
  // The budget (README, "Limits"): twice the idle memory, plus 1 MiB per
  // frame stream (two 320x240 frames and gRPC's buffers) for the 16
  // streams, and 4 MiB per session for the 8 sessions.
  const int64_t budget = 2 * irisd.idle_rss + 16 * (1 << 20) + 8 * (4 << 20);
  if (kRssMeasuresIrisd) {
    EXPECT_LT(peak, budget) << "peak " << Mib(peak) << ", budget " << Mib(budget);
  }

  // The abandoned sessions expire with their lease: the session limit is free again.
  auto stub = v1::CalibrationService::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  EXPECT_TRUE(test_support::Eventually([&] { return CreateSessionWithToken(*stub); },
                                       std::chrono::seconds(10), std::chrono::milliseconds(100)));
}

}  // namespace
}  // namespace iris
