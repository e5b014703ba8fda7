// Commit over gRPC when the store's disk fails: CalibrationService in
// process on a store whose writes fail with ENOSPC or EIO. The client gets
// RESOURCE_EXHAUSTED or INTERNAL with the system's reason, nothing is
// stored, and the same Commit succeeds once the disk is back.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "fmt/format.h"
#include "iris/backends/backends.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_manager.h"
#include "iris/server/intrinsics_service.h"
#include "iris/server/server.h"
#include "iris/store/store_syscalls.h"
#include "test_support.h"

namespace iris::service {
namespace {

namespace fs = std::filesystem;

// The kernel's calls, but every write fails with `error` while it is not 0.
class FailingWrites : public store::StoreSyscalls {
 public:
  std::atomic<int> error{0};

  int MakeFolder(const char* path, mode_t mode) override { return kernel_->MakeFolder(path, mode); }
  int CreateTemp(char* path_template) override { return kernel_->CreateTemp(path_template); }
  ssize_t Write(int fd, const void* data, size_t size) override {
    if (const int failing = error.load(); failing != 0) {
      errno = failing;
      return -1;
    }
    return kernel_->Write(fd, data, size);
  }
  int Chmod(int fd, mode_t mode) override { return kernel_->Chmod(fd, mode); }
  int Fsync(int fd) override { return kernel_->Fsync(fd); }
  int Close(int fd) override { return kernel_->Close(fd); }
  int OpenFolder(const char* path) override { return kernel_->OpenFolder(path); }
  int RenameNoReplace(const char* from, const char* to) override {
    return kernel_->RenameNoReplace(from, to);
  }
  int Link(const char* from, const char* to) override { return kernel_->Link(from, to); }
  int Unlink(const char* path) override { return kernel_->Unlink(path); }

 private:
  const std::shared_ptr<store::StoreSyscalls> kernel_ = store::KernelStoreSyscalls();
};

struct Context : grpc::ClientContext {
  Context() { set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30)); }
};

int FilesUnder(const std::string& root) {
  int count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    count += entry.is_regular_file();
  }
  return count;
}

TEST(CalibrationService, CommitOnAFailingDiskSaysWhyStoresNothingAndCanBeRetried) {
  test_support::TempDir dir("commit_faults");
  auto syscalls = std::make_shared<FailingWrites>();
  auto calibrations = store::CalibrationStore::Open(dir.path(), nullptr, syscalls);
  ASSERT_TRUE(calibrations.ok()) << calibrations.status();
  auto cameras = CameraManager::Create(backends::AllBackends(), {});
  ASSERT_TRUE(cameras.ok()) << cameras.status();
  TokenAuth auth("");
  ServiceContext context{cameras->get(), &auth};
  context.store = calibrations->get();
  std::vector<std::unique_ptr<grpc::Service>> services;
  services.push_back(std::make_unique<CalibrationServiceImpl>(context));
  services.push_back(std::make_unique<IntrinsicsServiceImpl>(context));
  ServerOptions options;
  options.listen = "127.0.0.1:0";
  auto server = IrisServer::Start(options, std::move(services));
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel(fmt::format("127.0.0.1:{}", (*server)->port()),
                                     grpc::InsecureChannelCredentials());
  auto calibration = v1::CalibrationService::NewStub(channel);
  auto intrinsics = v1::IntrinsicsService::NewStub(channel);

  // An image session solved from OpenCV's ChArUco photos.
  v1::CreateSessionRequest create;
  auto* board = create.mutable_target()->mutable_charuco();
  board->set_squares_x(5);
  board->set_squares_y(7);
  board->set_square_size_m(0.04);
  board->set_marker_size_m(0.02);
  create.set_serial("SN-DISK");
  v1::Session session;
  {
    Context call;
    ASSERT_TRUE(calibration->CreateSession(&call, create, &session).ok());
  }
  for (int i = 0; i < 4; ++i) {
    std::ifstream in(fmt::format("{}/tests/data/opencv-charuco/img_{:02d}.jpg", IRIS_SOURCE_DIR, i),
                     std::ios::binary);
    v1::AddImageRequest add;
    add.set_session_id(session.session_id());
    add.set_image(
        std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()));
    v1::ViewEvent event;
    Context call;
    const grpc::Status status = calibration->AddImage(&call, add, &event);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  {
    v1::SolveRequest solve;
    solve.set_session_id(session.session_id());
    v1::CalibrationResult result;
    Context call;
    const grpc::Status status = calibration->Solve(&call, solve, &result);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }

  v1::CommitRequest commit;
  commit.set_session_id(session.session_id());
  for (const auto& [error, code] : {std::pair{ENOSPC, grpc::StatusCode::RESOURCE_EXHAUSTED},
                                    std::pair{EDQUOT, grpc::StatusCode::RESOURCE_EXHAUSTED},
                                    std::pair{EIO, grpc::StatusCode::INTERNAL}}) {
    syscalls->error = error;
    v1::Calibration stored;
    Context call;
    const grpc::Status status = calibration->Commit(&call, commit, &stored);
    EXPECT_EQ(status.error_code(), code) << status.error_message();
    EXPECT_NE(status.error_message().find(std::strerror(error)), std::string::npos)
        << status.error_message();
    EXPECT_NE(status.error_message().find("cannot write"), std::string::npos)
        << status.error_message();
    EXPECT_EQ(FilesUnder(dir.path()), 0) << "a failed commit left a file";
    v1::ListHistoryRequest history;
    history.set_serial("SN-DISK");
    history.set_width(640);
    history.set_height(480);
    v1::ListHistoryResponse versions;
    Context list_call;
    EXPECT_EQ(intrinsics->ListHistory(&list_call, history, &versions).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }

  syscalls->error = 0;
  v1::Calibration stored;
  Context call;
  const grpc::Status status = calibration->Commit(&call, commit, &stored);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(stored.version(), 1);
  EXPECT_EQ(stored.serial(), "SN-DISK");
  EXPECT_EQ(FilesUnder(dir.path()), 1);
  (*server)->Shutdown();
}

}  // namespace
}  // namespace iris::service
