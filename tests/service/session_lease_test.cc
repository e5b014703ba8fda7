// Session leases: a calibration session closes itself, freeing its camera,
// once nobody has used it for the lease; a camera's session can be taken
// over. In process with a manual clock (no waiting out leases), then through
// the binaries: a killed `iris calibrate` gives its camera back.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "iris/backends/backends.h"
#include "iris/drivers/clock.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_manager.h"
#include "iris/server/server.h"
#include "iris/v1/calibration.grpc.pb.h"
#include "test_support.h"

namespace iris::service {
namespace {

using test_support::Eventually;
using ::testing::HasSubstr;

constexpr const char* kCamera =
    "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=30&noise=0&shot_noise=0&hold=1000000";
constexpr const char* kTargetYaml = test_support::kSimCheckerboardYaml;

// CalibrationService in this process on cam0 = kCamera, its leases timed by
// a manual clock.
struct LeaseServer {
  std::shared_ptr<drivers::ManualClock> clock = std::make_shared<drivers::ManualClock>();
  std::unique_ptr<CameraManager> cameras;
  TokenAuth auth{""};
  ShutdownFlag shutdown;
  CalibrationServiceImpl* service = nullptr;  // owned by the server
  std::unique_ptr<IrisServer> server;
  std::unique_ptr<v1::CalibrationService::Stub> stub;

  static std::unique_ptr<LeaseServer> Start() {
    auto test = std::make_unique<LeaseServer>();
    auto cameras = CameraManager::Create(backends::AllBackends(), {.uris = {kCamera}});
    EXPECT_TRUE(cameras.ok()) << cameras.status();
    if (!cameras.ok()) return nullptr;
    test->cameras = *std::move(cameras);
    ServiceContext context{test->cameras.get(), &test->auth};
    context.shutdown = &test->shutdown;
    auto service = std::make_unique<CalibrationServiceImpl>(
        context,
        CalibrationServiceOptions{.session_lease = absl::Seconds(30), .clock = test->clock});
    test->service = service.get();
    std::vector<std::unique_ptr<grpc::Service>> services;
    services.push_back(std::move(service));
    auto server = IrisServer::Start({.listen = "127.0.0.1:0", .shutdown = &test->shutdown},
                                    std::move(services));
    EXPECT_TRUE(server.ok()) << server.status();
    if (!server.ok()) return nullptr;
    test->server = *std::move(server);
    test->stub = v1::CalibrationService::NewStub(grpc::CreateChannel(
        fmt::format("127.0.0.1:{}", test->server->port()), grpc::InsecureChannelCredentials()));
    return test;
  }

  ~LeaseServer() { server.reset(); }

  grpc::Status Create(const std::string& camera_id, bool take_over, v1::Session* session) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::CreateSessionRequest request;
    request.set_camera_id(camera_id);
    request.mutable_target()->set_target_yaml(kTargetYaml);
    request.set_take_over(take_over);
    return stub->CreateSession(&context, request, session);
  }

  // The code of a call naming the session: NOT_FOUND once it is gone
  // (FAILED_PRECONDITION while it lives: it has no views to solve).
  grpc::StatusCode Probe(const v1::Session& session) {
    grpc::ClientContext context;
    v1::SolveRequest request;
    request.set_session_id(session.session_id());
    v1::CalibrationResult result;
    return stub->Solve(&context, request, &result).error_code();
  }

  // Moves the clock, then waits until the lease thread has looked at the
  // sessions at the new time (the expired ones are closed then).
  void Advance(absl::Duration duration) {
    clock->Advance(duration);
    const int64_t now_ns = clock->NowNs();
    ASSERT_TRUE(Eventually([&] {
      if (service->LeasesCheckedAtNs() >= now_ns) return true;
      clock->Advance(absl::ZeroDuration());  // wakes it again, had it been busy
      return false;
    }));
  }
};

TEST(SessionLease, AnIdleCameraSessionExpiresAfterItsLeaseAndFreesTheCamera) {
  auto test = LeaseServer::Start();
  ASSERT_NE(test, nullptr);
  v1::Session first;
  ASSERT_TRUE(test->Create("cam0", false, &first).ok());

  v1::Session second;
  grpc::Status refused = test->Create("cam0", false, &second);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(refused.error_message(), HasSubstr(first.session_id()));
  EXPECT_THAT(refused.error_message(), HasSubstr("expires in 30.0 s"));
  EXPECT_THAT(refused.error_message(), HasSubstr("take_over"));

  test->Advance(absl::Seconds(29));
  EXPECT_EQ(test->Probe(first), grpc::StatusCode::FAILED_PRECONDITION);  // used: lease renewed
  test->Advance(absl::Seconds(29));
  EXPECT_EQ(test->Probe(first), grpc::StatusCode::FAILED_PRECONDITION);
  test->Advance(absl::Seconds(31));
  EXPECT_EQ(test->Probe(first), grpc::StatusCode::NOT_FOUND);
  EXPECT_TRUE(test->Create("cam0", false, &second).ok());
}

TEST(SessionLease, AnOpenWatchKeepsTheSessionUntilItEnds) {
  auto test = LeaseServer::Start();
  ASSERT_NE(test, nullptr);
  v1::Session session;
  ASSERT_TRUE(test->Create("cam0", false, &session).ok());
  grpc::ClientContext watch_context;
  v1::WatchSessionRequest watch_request;
  watch_request.set_session_id(session.session_id());
  auto watch = test->stub->WatchSession(&watch_context, watch_request);
  v1::SessionProgress progress;
  ASSERT_TRUE(watch->Read(&progress));  // the watch is open in irisd

  test->Advance(absl::Minutes(10));
  EXPECT_EQ(test->Probe(session), grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(watch->Read(&progress));  // still streaming

  watch_context.TryCancel();
  while (watch->Read(&progress)) {
  }
  watch->Finish();
  // irisd sees the cancel within ~0.1 s; the lease runs from then.
  ASSERT_TRUE(Eventually([&] {
    v1::Session refused;
    return test->Create("cam0", false, &refused).error_message().find("idle;") != std::string::npos;
  }));
  test->Advance(absl::Seconds(29));
  EXPECT_EQ(test->Probe(session), grpc::StatusCode::FAILED_PRECONDITION);
  test->Advance(absl::Seconds(31));
  EXPECT_EQ(test->Probe(session), grpc::StatusCode::NOT_FOUND);
}

TEST(SessionLease, AbandonedImageSessionsExpireAndFreeTheSessionLimit) {
  auto test = LeaseServer::Start();
  ASSERT_NE(test, nullptr);
  v1::Session session;
  for (int i = 0; i < CalibrationServiceOptions{}.max_sessions; ++i) {
    ASSERT_TRUE(test->Create("", false, &session).ok()) << i;
  }
  EXPECT_EQ(test->Create("", false, &session).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  test->Advance(absl::Seconds(31));
  EXPECT_TRUE(test->Create("", false, &session).ok());
}

TEST(SessionLease, TakeOverClosesTheCamerasSessionAndEndsItsWatchSayingSo) {
  auto test = LeaseServer::Start();
  ASSERT_NE(test, nullptr);
  v1::Session old_session;
  ASSERT_TRUE(test->Create("cam0", false, &old_session).ok());
  grpc::ClientContext watch_context;
  v1::WatchSessionRequest watch_request;
  watch_request.set_session_id(old_session.session_id());
  auto watch = test->stub->WatchSession(&watch_context, watch_request);
  v1::SessionProgress progress;
  ASSERT_TRUE(watch->Read(&progress));

  v1::Session new_session;
  ASSERT_TRUE(test->Create("cam0", true, &new_session).ok());
  while (watch->Read(&progress)) {
  }
  const grpc::Status ended = watch->Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_THAT(ended.error_message(),
              HasSubstr(fmt::format("taken over by session {}", new_session.session_id())));
  EXPECT_EQ(test->Probe(old_session), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(test->Probe(new_session), grpc::StatusCode::FAILED_PRECONDITION);

  v1::Session image_session;
  EXPECT_EQ(test->Create("", true, &image_session).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

// Through the binaries, on real time: irisd with a 2 s lease, and the CLI's
// live calibration as a child process.
std::string WriteTarget(const test_support::TempDir& dir) {
  return dir.File("target.yaml", kTargetYaml);
}

TEST(SessionLeaseBinaries, AKilledCliGivesTheCameraBackOneLeaseLater) {
  test_support::TempDir dir("session_lease");
  auto irisd = test_support::IrisdProcess::Start(
      IRISD_PATH, {"--camera", kCamera, "--store", dir.File("store"), "--session-lease-s", "2"});
  ASSERT_NE(irisd, nullptr);
  // Its stderr into the pipe the test reads (exec: the shell's pid is the CLI's).
  auto cli = test_support::ChildProcess::Start(
      {"/bin/sh", "-c",
       fmt::format("exec {} calibrate --camera cam0 --target {} --server {} --timeout 120 2>&1",
                   IRIS_CLI_PATH, WriteTarget(dir), irisd->address())});
  ASSERT_NE(cli, nullptr);
  ASSERT_THAT(cli->ReadLine(std::chrono::seconds(20)), HasSubstr("on cam0"));
  auto stub = v1::CalibrationService::NewStub(
      grpc::CreateChannel(irisd->address(), grpc::InsecureChannelCredentials()));
  v1::CreateSessionRequest request;
  request.set_camera_id("cam0");
  request.mutable_target()->set_target_yaml(kTargetYaml);
  auto create = [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::Session session;
    return stub->CreateSession(&context, request, &session);
  };
  // The CLI's session holds the camera while the CLI watches it, for longer
  // than the lease (irisd's leases run on real time: this waits one out).
  EXPECT_EQ(create().error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const grpc::Status held = create();
  EXPECT_EQ(held.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(held.error_message(), HasSubstr("in use by 1 call(s)"));

  const auto killed = std::chrono::steady_clock::now();
  EXPECT_EQ(cli->Stop(SIGKILL), 128 + SIGKILL);
  ASSERT_TRUE(Eventually([&] { return create().ok(); }, std::chrono::seconds(10),
                         std::chrono::milliseconds(50)));
  const double freed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  EXPECT_LT(freed_s, 2 + 3) << "the camera came back " << freed_s << " s after the kill";
  std::cout << fmt::format("camera free again {:.2f} s after SIGKILL (lease 2 s)\n", freed_s);
}

TEST(SessionLeaseBinaries, TakeOverFromTheCliEndsTheOtherClientsSession) {
  test_support::TempDir dir("session_lease");
  auto irisd = test_support::IrisdProcess::Start(
      IRISD_PATH, {"--camera", kCamera, "--store", dir.File("store")});
  ASSERT_NE(irisd, nullptr);
  auto stub = v1::CalibrationService::NewStub(
      grpc::CreateChannel(irisd->address(), grpc::InsecureChannelCredentials()));
  v1::CreateSessionRequest request;
  request.set_camera_id("cam0");
  request.mutable_target()->set_target_yaml(kTargetYaml);
  grpc::ClientContext context;
  v1::Session other;
  ASSERT_TRUE(stub->CreateSession(&context, request, &other).ok());

  const std::string command =
      fmt::format("{} calibrate --camera cam0 --target {} --server {} --timeout 1", IRIS_CLI_PATH,
                  WriteTarget(dir), irisd->address());
  test_support::CommandResult refused = test_support::RunCommand(command);
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_THAT(refused.output, HasSubstr("--take-over"));
  EXPECT_THAT(refused.output, HasSubstr("expires in"));

  // It takes the camera (then runs out of --timeout: the board is still).
  test_support::CommandResult took = test_support::RunCommand(command + " --take-over");
  EXPECT_THAT(took.output, HasSubstr("session "));
  EXPECT_THAT(took.output, ::testing::Not(HasSubstr("already has calibration session")));
  grpc::ClientContext solve_context;
  v1::SolveRequest solve;
  solve.set_session_id(other.session_id());
  v1::CalibrationResult result;
  EXPECT_EQ(stub->Solve(&solve_context, solve, &result).error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace iris::service
