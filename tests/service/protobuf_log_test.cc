// Protobuf's log lines in irisd: the limiter on its own (times given), and
// irisd's log after a thousand requests protobuf refuses to parse.
#include "protobuf_log.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/codegen/client_unary_call.h>
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <string>
#include <vector>

#include "test_support.h"

namespace iris::service {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

constexpr int64_t kMinute = 60'000'000'000;

TEST(LogLimiter, PrintsTheFirstLinesOfAWindowThenCountsTheRest) {
  LogLimiter limiter(2, kMinute);
  EXPECT_THAT(limiter.Admit(0, "a"), ElementsAre("a"));
  EXPECT_THAT(limiter.Admit(1, "b"), ElementsAre("b"));
  EXPECT_THAT(limiter.Admit(2, "c"), IsEmpty());
  EXPECT_THAT(limiter.Admit(kMinute - 1, "d"), IsEmpty());
  EXPECT_EQ(limiter.suppressed_total(), 2);
  // The next window opens with the count of the last one.
  EXPECT_THAT(limiter.Admit(kMinute, "e"),
              ElementsAre("2 more line(s) like the above suppressed in 60 s", "e"));
  EXPECT_THAT(limiter.Admit(kMinute + 1, "f"), ElementsAre("f"));
}

TEST(LogLimiter, AWindowStartsAtTheFirstLineAfterAQuietSpell) {
  LogLimiter limiter(1, kMinute);
  EXPECT_THAT(limiter.Admit(5 * kMinute, "a"), ElementsAre("a"));
  EXPECT_THAT(limiter.Admit(6 * kMinute - 1, "b"), IsEmpty());
  EXPECT_THAT(limiter.Admit(6 * kMinute, "c"), ElementsAre(HasSubstr("1 more line"), "c"));
  EXPECT_THAT(limiter.Admit(7 * kMinute - 1, "d"), IsEmpty());
}

// GetCameraRequest with camera_id (field 1, length-delimited) = 0xff 0xfe:
// not UTF-8, which proto3 refuses in a string field, and logs.
grpc::ByteBuffer NotUtf8GetCameraRequest() {
  static const char kBytes[] = {0x0a, 0x02, char(0xff), char(0xfe)};
  grpc::Slice slice(kBytes, sizeof(kBytes));
  return grpc::ByteBuffer(&slice, 1);
}

TEST(Irisd, AThousandRequestsThatAreNotUtf8WriteABoundedNumberOfLogLines) {
  test_support::TempDir dir("irisd_log");
  const std::string log = dir.File("stderr.log");
  // stderr to a file, the first line (the port) on stdout as usual.
  auto irisd = test_support::ChildProcess::Start(
      {"/bin/sh", "-c",
       fmt::format("exec '{}' --listen 127.0.0.1:0 --camera "
                   "'sim:checkerboard?width=160&height=120&fx=100&fy=100' 2>'{}'",
                   IRISD_PATH, log)});
  ASSERT_NE(irisd, nullptr);
  const std::string first = irisd->ReadLine(std::chrono::seconds(60));
  const size_t port_at = first.find("(port ");
  ASSERT_NE(port_at, std::string::npos) << first;
  const int port = std::stoi(first.substr(port_at + 6));
  auto channel =
      grpc::CreateChannel(fmt::format("127.0.0.1:{}", port), grpc::InsecureChannelCredentials());

  constexpr int kRequests = 1000;
  int refused = 0;
  for (int i = 0; i < kRequests; ++i) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::ByteBuffer response;
    const grpc::Status status =
        grpc::internal::BlockingUnaryCall<grpc::ByteBuffer, grpc::ByteBuffer>(
            channel.get(),
            grpc::internal::RpcMethod("/iris.v1.CameraService/GetCamera",
                                      grpc::internal::RpcMethod::NORMAL_RPC),
            &context, NotUtf8GetCameraRequest(), &response);
    if (!status.ok() && status.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) ++refused;
  }
  EXPECT_EQ(refused, kRequests);
  EXPECT_EQ(irisd->Stop(SIGTERM), 0);

  std::ifstream in(log);
  int utf8_lines = 0, lines = 0;
  for (std::string line; std::getline(in, line); ++lines) {
    if (line.find("invalid UTF-8") != std::string::npos) ++utf8_lines;
  }
  // Protobuf says it (the limiter keeps the first 20 of a minute), but not
  // once per request.
  EXPECT_GE(utf8_lines, 1);
  EXPECT_LE(utf8_lines, 20);
  EXPECT_LE(lines, 40);
}

}  // namespace
}  // namespace iris::service
