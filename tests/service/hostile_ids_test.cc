// Hostile ids and serials against the irisd binary: empty, 60 KB, 1 MB, with NUL
// bytes, path traversals (../../etc, /abs, .., a/../../b, percent-encoded)
// in every id and serial field of every RPC. Each call answers the code the
// API documents (NOT_FOUND for an id nobody has, INVALID_ARGUMENT for one
// too long or a request naming nothing, RESOURCE_EXHAUSTED for a request
// over its method's size; never INTERNAL or UNKNOWN), irisd
// keeps serving, and nothing is written outside --store: the store sits in
// a temporary folder beside a sentinel folder, and everything in that
// folder but the store is the same afterwards. Serials that traverse are
// committed, and land escaped inside the store.
#include <google/protobuf/util/message_differencer.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "fmt/format.h"
#include "iris/store/calibration_store.h"
#include "iris/v1/calibration.grpc.pb.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris {
namespace {

namespace fs = std::filesystem;
using grpc::StatusCode;

constexpr size_t kMaxIdBytes = 256;  // README: ids over 256 bytes are INVALID_ARGUMENT
// README: requests over 64 KiB (but AddImage's) are RESOURCE_EXHAUSTED.
constexpr size_t kMaxRequestBytes = 64 << 10;

struct Hostile {
  std::string name;
  std::string value;
};

const std::vector<Hostile>& HostileStrings() {
  static const std::vector<Hostile> strings = {
      {"empty", ""},
      {"1 MB", std::string(1 << 20, 'x')},
      {"60 KB", std::string(60 << 10, 'x')},
      {"257 bytes", std::string(257, 'a')},
      {"256 bytes", std::string(256, 'a')},
      {"1025 bytes", std::string(1025, 's')},
      {"1024 bytes", std::string(1024, 's')},
      {"NUL", std::string("cam0\0", 5)},
      {"NUL, then a traversal", std::string("\0../../sentinel/x", 17)},
      {"../../etc", "../../etc"},
      {"../sentinel/planted", "../sentinel/planted"},
      {"/abs", "/abs"},
      {"/etc/passwd", "/etc/passwd"},
      {"..", ".."},
      {".", "."},
      {"a/../../b", "a/../../b"},
      {"percent-encoded ../../etc", "%2e%2e%2f%2e%2e%2fetc"},
      {"percent-encoded ../sentinel", "..%2F..%2Fsentinel%2Fx"},
      {"newline", "cam0\n"},
  };
  return strings;
}

// `otherwise`, unless `value` alone makes the request too large to take.
StatusCode UnlessTooLarge(const std::string& value, StatusCode otherwise) {
  return value.size() > kMaxRequestBytes ? StatusCode::RESOURCE_EXHAUSTED : otherwise;
}

// What the documented API answers for an id nobody has.
StatusCode UnknownIdCode(const std::string& id) {
  return UnlessTooLarge(
      id, id.size() > kMaxIdBytes ? StatusCode::INVALID_ARGUMENT : StatusCode::NOT_FOUND);
}

struct Context : grpc::ClientContext {
  Context() { set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30)); }
};

// Every file and folder under `root` but `skip`, with file contents.
std::map<std::string, std::string> TreeOutside(const fs::path& root, const fs::path& skip) {
  std::map<std::string, std::string> tree;
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator();
       ++it) {
    if (it->path() == skip) {
      it.disable_recursion_pending();
      continue;
    }
    std::string contents = "<folder>";
    if (!it->is_directory()) {
      std::ifstream in(it->path(), std::ios::binary);
      contents.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    tree[fs::relative(it->path(), root).string()] = contents;
  }
  return tree;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

v1::TargetSpec Charuco() {
  v1::TargetSpec target;
  auto* board = target.mutable_charuco();
  board->set_squares_x(5);
  board->set_squares_y(7);
  board->set_square_size_m(0.04);
  board->set_marker_size_m(0.02);
  return target;
}

class HostileIds : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(sentinel_);
    std::ofstream(sentinel_ / "keep.txt") << "untouched";
    fs::create_directories(sentinel_ / "etc");
    before_ = TreeOutside(parent_.path(), store_);
    irisd_ = test_support::IrisdProcess::Start(
        IRISD_PATH,
        {"--camera", "sim:checkerboard?width=640&height=480&noise=0&shot_noise=0&hold=3", "--store",
         store_.string()});
    ASSERT_NE(irisd_, nullptr);
    grpc::ChannelArguments arguments;
    arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    arguments.SetMaxReceiveMessageSize(64 << 20);
    channel_ =
        grpc::CreateCustomChannel(irisd_->address(), grpc::InsecureChannelCredentials(), arguments);
    cameras_ = v1::CameraService::NewStub(channel_);
    calibration_ = v1::CalibrationService::NewStub(channel_);
    intrinsics_ = v1::IntrinsicsService::NewStub(channel_);
  }

  void TearDown() override {
    channel_.reset();
    if (irisd_ != nullptr) {
      EXPECT_EQ(irisd_->process().Stop(SIGTERM), 0) << "irisd did not exit cleanly";
    }
    // Nothing outside the store changed.
    EXPECT_EQ(TreeOutside(parent_.path(), store_), before_);
  }

  bool Serving() {
    Context context;
    v1::ListCamerasResponse response;
    return cameras_->ListCameras(&context, {}, &response).ok() && response.cameras_size() == 1;
  }

  // An image session under `serial`, solved from OpenCV's ChArUco photos.
  grpc::Status SolvedSession(const std::string& serial, v1::Session* session) {
    v1::CreateSessionRequest create;
    *create.mutable_target() = Charuco();
    create.set_serial(serial);
    {
      Context context;
      if (grpc::Status s = calibration_->CreateSession(&context, create, session); !s.ok()) {
        return s;
      }
    }
    for (int i = 0; i < 4; ++i) {
      v1::AddImageRequest add;
      add.set_session_id(session->session_id());
      add.set_image(
          ReadFile(fmt::format("{}/tests/data/opencv-charuco/img_{:02d}.jpg", IRIS_SOURCE_DIR, i)));
      v1::ViewEvent event;
      Context context;
      if (grpc::Status s = calibration_->AddImage(&context, add, &event); !s.ok()) return s;
    }
    v1::SolveRequest solve;
    solve.set_session_id(session->session_id());
    v1::CalibrationResult result;
    Context context;
    return calibration_->Solve(&context, solve, &result);
  }

  test_support::TempDir parent_{"hostile_ids"};
  const fs::path store_ = fs::path(parent_.path()) / "store";
  const fs::path sentinel_ = fs::path(parent_.path()) / "sentinel";
  std::map<std::string, std::string> before_;
  std::unique_ptr<test_support::IrisdProcess> irisd_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::CameraService::Stub> cameras_;
  std::unique_ptr<v1::CalibrationService::Stub> calibration_;
  std::unique_ptr<v1::IntrinsicsService::Stub> intrinsics_;
};

// `status` has the expected code and a message that fits gRPC's headers.
void ExpectCode(const grpc::Status& status, StatusCode expected, const std::string& what) {
  EXPECT_EQ(status.error_code(), expected) << what << ": " << status.error_message();
  EXPECT_NE(status.error_code(), StatusCode::INTERNAL) << what;
  EXPECT_NE(status.error_code(), StatusCode::UNKNOWN) << what;
  EXPECT_LE(status.error_message().size(), 2048u) << what;
}

TEST_F(HostileIds, EveryRpcAnswersItsDocumentedCodeForHostileCameraAndSessionIds) {
  for (const Hostile& hostile : HostileStrings()) {
    const std::string& id = hostile.value;
    const StatusCode unknown = UnknownIdCode(id);
    {
      v1::GetCameraRequest request;
      request.set_camera_id(id);
      v1::CameraDescription response;
      Context context;
      ExpectCode(cameras_->GetCamera(&context, request, &response), unknown,
                 "GetCamera " + hostile.name);
    }
    {
      v1::SetControlRequest request;
      request.set_camera_id(id);
      request.set_name("exposure_us");
      request.set_value(5000);
      v1::Control response;
      Context context;
      ExpectCode(cameras_->SetControl(&context, request, &response), unknown,
                 "SetControl " + hostile.name);
    }
    {  // A hostile control name on a real camera: a control it does not have.
      v1::SetControlRequest request;
      request.set_camera_id("cam0");
      request.set_name(id);
      request.set_value(1);
      v1::Control response;
      Context context;
      ExpectCode(cameras_->SetControl(&context, request, &response),
                 UnlessTooLarge(id, StatusCode::NOT_FOUND), "SetControl name " + hostile.name);
    }
    {
      v1::GrabFrameRequest request;
      request.set_camera_id(id);
      v1::Frame response;
      Context context;
      ExpectCode(cameras_->GrabFrame(&context, request, &response), unknown,
                 "GrabFrame " + hostile.name);
    }
    {
      v1::StreamFramesRequest request;
      request.set_camera_id(id);
      Context context;
      auto reader = cameras_->StreamFrames(&context, request);
      v1::Frame frame;
      EXPECT_FALSE(reader->Read(&frame)) << "StreamFrames " << hostile.name;
      ExpectCode(reader->Finish(), unknown, "StreamFrames " + hostile.name);
    }
    if (!id.empty()) {  // an empty camera id asks for an image session
      v1::CreateSessionRequest request;
      request.set_camera_id(id);
      *request.mutable_target() = Charuco();
      v1::Session response;
      Context context;
      ExpectCode(calibration_->CreateSession(&context, request, &response), unknown,
                 "CreateSession " + hostile.name);
    }
    // Session ids.
    {
      v1::WatchSessionRequest request;
      request.set_session_id(id);
      Context context;
      auto reader = calibration_->WatchSession(&context, request);
      v1::SessionProgress progress;
      EXPECT_FALSE(reader->Read(&progress)) << "WatchSession " << hostile.name;
      ExpectCode(reader->Finish(), unknown, "WatchSession " + hostile.name);
    }
    {
      v1::CaptureRequest request;
      request.set_session_id(id);
      v1::ViewEvent response;
      Context context;
      ExpectCode(calibration_->Capture(&context, request, &response), unknown,
                 "Capture " + hostile.name);
    }
    {
      v1::AddImageRequest request;
      request.set_session_id(id);
      request.set_image("not an image");
      v1::ViewEvent response;
      Context context;
      // AddImage takes requests of up to 32 MiB: the id itself is refused.
      ExpectCode(calibration_->AddImage(&context, request, &response),
                 id.size() > kMaxIdBytes ? StatusCode::INVALID_ARGUMENT : StatusCode::NOT_FOUND,
                 "AddImage " + hostile.name);
    }
    {
      v1::SolveRequest request;
      request.set_session_id(id);
      v1::CalibrationResult response;
      Context context;
      ExpectCode(calibration_->Solve(&context, request, &response), unknown,
                 "Solve " + hostile.name);
    }
    {
      v1::CommitRequest request;
      request.set_session_id(id);
      v1::Calibration response;
      Context context;
      ExpectCode(calibration_->Commit(&context, request, &response), unknown,
                 "Commit " + hostile.name);
    }
    {
      v1::CloseSessionRequest request;
      request.set_session_id(id);
      v1::CloseSessionResponse response;
      Context context;
      ExpectCode(calibration_->CloseSession(&context, request, &response), unknown,
                 "CloseSession " + hostile.name);
    }
    // Intrinsics by camera: an empty one with no serial names nothing.
    const StatusCode by_camera = id.empty() ? StatusCode::INVALID_ARGUMENT : unknown;
    {
      v1::GetCalibrationRequest request;
      request.set_camera_id(id);
      v1::Calibration response;
      Context context;
      ExpectCode(intrinsics_->GetCalibration(&context, request, &response), by_camera,
                 "GetCalibration " + hostile.name);
    }
    {
      v1::ListHistoryRequest request;
      request.set_camera_id(id);
      v1::ListHistoryResponse response;
      Context context;
      ExpectCode(intrinsics_->ListHistory(&context, request, &response), by_camera,
                 "ListHistory " + hostile.name);
    }
    {
      v1::ExportCalibrationRequest request;
      request.mutable_which()->set_camera_id(id);
      v1::ExportCalibrationResponse response;
      Context context;
      ExpectCode(intrinsics_->ExportCalibration(&context, request, &response), by_camera,
                 "ExportCalibration " + hostile.name);
    }
  }
  EXPECT_TRUE(Serving());
  EXPECT_TRUE(fs::is_empty(store_)) << "a lookup wrote to the store";
}

TEST_F(HostileIds, HostileSerialsAreRefusedOrStoredInsideTheStore) {
  std::vector<std::string> committed;
  for (const Hostile& hostile : HostileStrings()) {
    const std::string& serial = hostile.value;
    const bool too_long = serial.size() > store::kMaxSerialBytes;
    // Looked up before anything is stored.
    const StatusCode lookup = UnlessTooLarge(
        serial, serial.empty() || too_long ? StatusCode::INVALID_ARGUMENT : StatusCode::NOT_FOUND);
    {
      v1::GetCalibrationRequest request;
      request.set_serial(serial);
      request.set_width(640);
      request.set_height(480);
      v1::Calibration response;
      Context context;
      ExpectCode(intrinsics_->GetCalibration(&context, request, &response), lookup,
                 "GetCalibration serial " + hostile.name);
    }
    {
      v1::ListHistoryRequest request;
      request.set_serial(serial);
      request.set_width(640);
      request.set_height(480);
      v1::ListHistoryResponse response;
      Context context;
      ExpectCode(intrinsics_->ListHistory(&context, request, &response), lookup,
                 "ListHistory serial " + hostile.name);
    }
    {
      v1::ExportCalibrationRequest request;
      request.mutable_which()->set_serial(serial);
      request.mutable_which()->set_width(640);
      request.mutable_which()->set_height(480);
      v1::ExportCalibrationResponse response;
      Context context;
      ExpectCode(intrinsics_->ExportCalibration(&context, request, &response), lookup,
                 "ExportCalibration serial " + hostile.name);
    }
    // An image session filed under it: a serial too long is refused at once.
    v1::Session session;
    const grpc::Status solved = SolvedSession(serial, &session);
    if (too_long) {
      ExpectCode(solved, UnlessTooLarge(serial, StatusCode::INVALID_ARGUMENT),
                 "CreateSession serial " + hostile.name);
      continue;
    }
    ASSERT_TRUE(solved.ok()) << hostile.name << ": " << solved.error_message();
    v1::CommitRequest commit;
    commit.set_session_id(session.session_id());
    v1::Calibration stored;
    Context context;
    const grpc::Status status = calibration_->Commit(&context, commit, &stored);
    if (serial.empty()) {
      ExpectCode(status, StatusCode::FAILED_PRECONDITION, "Commit without a serial");
    } else {
      ASSERT_TRUE(status.ok()) << hostile.name << ": " << status.error_message();
      EXPECT_EQ(stored.serial(), serial) << hostile.name;
      EXPECT_EQ(stored.version(), 1) << hostile.name;
      committed.push_back(serial);
    }
    v1::CloseSessionRequest close;
    close.set_session_id(session.session_id());
    v1::CloseSessionResponse closed;
    Context close_context;
    EXPECT_TRUE(calibration_->CloseSession(&close_context, close, &closed).ok());
  }
  // Each serial reads back as itself, as the only version under it.
  for (const std::string& serial : committed) {
    v1::ListHistoryRequest request;
    request.set_serial(serial);
    request.set_width(640);
    request.set_height(480);
    v1::ListHistoryResponse response;
    Context context;
    const grpc::Status status = intrinsics_->ListHistory(&context, request, &response);
    ASSERT_TRUE(status.ok()) << fmt::format("{:?}", serial.substr(0, 40)) << status.error_message();
    ASSERT_EQ(response.calibrations_size(), 1);
    EXPECT_EQ(response.calibrations(0).serial(), serial);
  }
  EXPECT_TRUE(Serving());

  // On disk: one folder per serial, each a single name (no '/', '.' or
  // '..'), holding 640x480/v000001.json, and the store loads them all back.
  int files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(store_)) {
    const fs::path relative = fs::relative(entry.path(), store_);
    if (!entry.is_regular_file()) continue;
    ++files;
    auto part = relative.begin();
    const std::string folder = (part++)->string();
    EXPECT_NE(folder, ".");
    EXPECT_NE(folder, "..");
    EXPECT_EQ(folder.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                       "0123456789._-%~"),
              std::string::npos)
        << folder;
    EXPECT_EQ((part++)->string(), "640x480") << relative;
    EXPECT_EQ((part++)->string(), "v000001.json") << relative;
    EXPECT_EQ(part, relative.end()) << relative;
  }
  EXPECT_EQ(files, int(committed.size()));
  std::vector<std::string> problems;
  auto reopened = store::CalibrationStore::Open(store_.string(), &problems);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_TRUE(problems.empty()) << problems.front();
  EXPECT_EQ((*reopened)->Keys().size(), committed.size());
}

}  // namespace
}  // namespace iris
