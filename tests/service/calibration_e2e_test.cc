// CalibrationService and IntrinsicsService end to end: the irisd binary on
// 127.0.0.1 with a simulated camera and a temporary store, driven by a gRPC
// client as a user's program would. The camera is calibrated live, checked
// against the simulator's truth (the URI's parameters), committed, and read
// back after a restart; then every kind of bad input gets its status code
// while the server keeps serving.
#include <google/protobuf/util/message_differencer.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "fmt/format.h"
#include "iris/v1/calibration.grpc.pb.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris {
namespace {

namespace fs = std::filesystem;

// The simulator's truth, written into its URI.
constexpr double kFx = 520, kFy = 516, kCx = 322.5, kCy = 236.0;
constexpr double kK1 = -0.12, kK2 = 0.03;
// Each view held for 3 frames, longer in a slower (sanitized) build, so that
// the session sees it still between two detections.
const std::string kCamera = fmt::format(
    "sim:checkerboard?width=640&height=480&fx={}&fy={}&cx={}&cy={}&dist={},{},0,0,0&fps=30&"
    "hold={}&blur=0.5&noise=1&seed=5",
    kFx, kFy, kCx, kCy, kK1, kK2, 3 * IRIS_TEST_TIME_SCALE);

using test_support::TempDir;

// irisd on a free loopback port with the simulated camera and `store`, and
// a channel to it.
class Irisd {
 public:
  static std::unique_ptr<Irisd> Start(const std::string& store) {
    auto process =
        test_support::IrisdProcess::Start(IRISD_PATH, {"--camera", kCamera, "--store", store});
    if (process == nullptr) return nullptr;
    // A subchannel pool of its own, so that dropping the channel closes the
    // connection (irisd's shutdown otherwise waits out its grace for it).
    grpc::ChannelArguments channel_args;
    channel_args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    auto channel = grpc::CreateCustomChannel(process->address(), grpc::InsecureChannelCredentials(),
                                             channel_args);
    return std::unique_ptr<Irisd>(new Irisd(std::move(process), std::move(channel)));
  }

  std::string address() const { return process_->address(); }

  ~Irisd() {
    // Without open connections irisd stops at once instead of after its grace.
    channel_.reset();
    process_.reset();
  }

  std::unique_ptr<v1::CalibrationService::Stub> Calibration() const {
    return v1::CalibrationService::NewStub(channel_);
  }
  std::unique_ptr<v1::IntrinsicsService::Stub> Intrinsics() const {
    return v1::IntrinsicsService::NewStub(channel_);
  }
  // Whether it still answers.
  bool Serving() const {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ListCamerasResponse response;
    return v1::CameraService::NewStub(channel_)->ListCameras(&context, {}, &response).ok() &&
           response.cameras_size() == 1;
  }

 private:
  Irisd(std::unique_ptr<test_support::IrisdProcess> process, std::shared_ptr<grpc::Channel> channel)
      : process_(std::move(process)), channel_(std::move(channel)) {}

  std::unique_ptr<test_support::IrisdProcess> process_;
  std::shared_ptr<grpc::Channel> channel_;
};

struct Context : grpc::ClientContext {
  explicit Context(int seconds = 30) {
    set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  }
};

v1::TargetSpec Checkerboard() {
  v1::TargetSpec target;
  auto* board = target.mutable_checkerboard();
  board->set_cols(9);
  board->set_rows(6);
  board->set_row_spacing_m(0.03);
  board->set_col_spacing_m(0.03);
  return target;
}

TEST(CalibrationService, CalibratesTheSimulatedCameraAndKeepsTheResultAcrossRestarts) {
  TempDir store;
  v1::Calibration committed;
  {
    auto irisd = Irisd::Start(store.path());
    ASSERT_NE(irisd, nullptr);
    auto calibration = irisd->Calibration();
    v1::CreateSessionRequest create;
    create.set_camera_id("cam0");
    *create.mutable_target() = Checkerboard();
    create.mutable_options()->set_model("radtan5");
    create.set_target_views(15);
    v1::Session session;
    {
      Context context;
      ASSERT_TRUE(calibration->CreateSession(&context, create, &session).ok());
    }
    EXPECT_EQ(session.width(), 640);
    EXPECT_EQ(session.height(), 480);
    EXPECT_EQ(session.camera_id(), "cam0");

    const auto start = std::chrono::steady_clock::now();
    v1::SessionProgress progress;
    {
      Context context(90);
      v1::WatchSessionRequest watch;
      watch.set_session_id(session.session_id());
      auto reader = calibration->WatchSession(&context, watch);
      while (reader->Read(&progress) && !progress.enough_views()) {
      }
      context.TryCancel();
      reader->Finish();
    }
    const double collect_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ASSERT_TRUE(progress.enough_views()) << progress.DebugString();
    EXPECT_EQ(progress.views_accepted(), 15);
    EXPECT_EQ(progress.coverage().tilt_deg_size(), 15);

    v1::SolveRequest solve;
    solve.set_session_id(session.session_id());
    v1::CalibrationResult result;
    {
      Context context;
      const grpc::Status status = calibration->Solve(&context, solve, &result);
      ASSERT_TRUE(status.ok()) << status.error_message();
    }
    const v1::Calibration& solved = result.calibration();
    ASSERT_EQ(solved.k_size(), 9);
    EXPECT_NEAR(solved.k(0), kFx, 0.005 * kFx);
    EXPECT_NEAR(solved.k(4), kFy, 0.005 * kFy);
    EXPECT_NEAR(solved.k(2), kCx, 3.0);
    EXPECT_NEAR(solved.k(5), kCy, 3.0);
    ASSERT_EQ(solved.d_size(), 5);
    EXPECT_NEAR(solved.d(0), kK1, 0.02);
    EXPECT_EQ(solved.distortion_model(), "plumb_bob");
    EXPECT_EQ(solved.std_size(), 9);
    EXPECT_GT(solved.std(0), 0);
    EXPECT_LT(solved.rms_px(), 0.3);
    EXPECT_GE(solved.supported_region_size(), 6);
    EXPECT_EQ(result.views_size(), 15);
    EXPECT_EQ(result.parameters(0).name(), "fx");
    std::cout << fmt::format(
        "live: 15 views in {:.1f} s ({} frames examined, {} rejected); fx {:.2f} +- {:.2f} "
        "(truth {}), fy {:.2f} (truth {}), cx {:.2f} (truth {}), cy {:.2f} (truth {}), "
        "k1 {:.4f} (truth {}), rms {:.3f} px, solved in {:.2f} s\n",
        collect_s, progress.frames_offered(), progress.views_rejected(), solved.k(0), solved.std(0),
        kFx, solved.k(4), kFy, solved.k(2), kCx, solved.k(5), kCy, solved.d(0), kK1,
        solved.rms_px(), result.solve_seconds());

    v1::CommitRequest commit;
    commit.set_session_id(session.session_id());
    {
      Context context;
      const grpc::Status status = calibration->Commit(&context, commit, &committed);
      ASSERT_TRUE(status.ok()) << status.error_message();
    }
    EXPECT_EQ(committed.version(), 1);
    EXPECT_EQ(committed.camera_id(), "cam0");
    EXPECT_FALSE(committed.serial().empty());
    EXPECT_DOUBLE_EQ(committed.k(0), solved.k(0));
    v1::CloseSessionRequest close;
    close.set_session_id(session.session_id());
    v1::CloseSessionResponse closed;
    Context context;
    EXPECT_TRUE(calibration->CloseSession(&context, close, &closed).ok());
  }

  // A new irisd on the same store serves the same calibration.
  auto irisd = Irisd::Start(store.path());
  ASSERT_NE(irisd, nullptr);
  auto intrinsics = irisd->Intrinsics();
  v1::GetCalibrationRequest get;
  get.set_camera_id("cam0");
  v1::Calibration loaded;
  {
    Context context;
    const grpc::Status status = intrinsics->GetCalibration(&context, get, &loaded);
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(loaded, committed))
      << "loaded:\n"
      << loaded.DebugString() << "committed:\n"
      << committed.DebugString();
  v1::GetCalibrationRequest by_serial;
  by_serial.set_serial(committed.serial());
  by_serial.set_width(640);
  by_serial.set_height(480);
  {
    v1::Calibration same;
    Context context;
    ASSERT_TRUE(intrinsics->GetCalibration(&context, by_serial, &same).ok());
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(same, committed));
  }
  {
    v1::ListHistoryRequest history_request;
    history_request.set_camera_id("cam0");
    v1::ListHistoryResponse history;
    Context context;
    ASSERT_TRUE(intrinsics->ListHistory(&context, history_request, &history).ok());
    EXPECT_EQ(history.calibrations_size(), 1);
  }

  // OpenCV reads the YAML export.
  v1::ExportCalibrationRequest export_request;
  *export_request.mutable_which() = get;
  export_request.set_format(v1::EXPORT_FORMAT_OPENCV_YAML);
  v1::ExportCalibrationResponse exported;
  {
    Context context;
    ASSERT_TRUE(intrinsics->ExportCalibration(&context, export_request, &exported).ok());
  }
  EXPECT_EQ(exported.file_name(), "calib.yaml");
  cv::FileStorage yaml(exported.text(), cv::FileStorage::READ | cv::FileStorage::MEMORY);
  ASSERT_TRUE(yaml.isOpened()) << exported.text();
  cv::Mat camera_matrix, distortion;
  yaml["camera_matrix"] >> camera_matrix;
  yaml["distortion_coefficients"] >> distortion;
  int width = 0;
  yaml["image_width"] >> width;
  EXPECT_EQ(width, 640);
  ASSERT_EQ(camera_matrix.rows, 3);
  EXPECT_NEAR(camera_matrix.at<double>(0, 0), committed.k(0), 1e-6);
  EXPECT_NEAR(camera_matrix.at<double>(1, 2), committed.k(5), 1e-6);
  EXPECT_EQ(distortion.total(), 5u);

  export_request.set_format(v1::EXPORT_FORMAT_ROS_YAML);
  {
    Context context;
    ASSERT_TRUE(intrinsics->ExportCalibration(&context, export_request, &exported).ok());
  }
  EXPECT_NE(exported.text().find("distortion_model: plumb_bob"), std::string::npos)
      << exported.text();
  export_request.set_format(v1::EXPORT_FORMAT_JSON);
  {
    Context context;
    ASSERT_TRUE(intrinsics->ExportCalibration(&context, export_request, &exported).ok());
  }
  EXPECT_NE(exported.text().find("\"version\": 1"), std::string::npos) << exported.text();
}

grpc::StatusCode CodeOf(const grpc::Status& status) { return status.error_code(); }

// A ChArUco board through the API, as target_yaml text and as the Charuco
// message: image sessions take OpenCV's tutorial photos of it, and a bad
// board is INVALID_ARGUMENT naming the key.
TEST(CalibrationService, TakesCharucoTargetsAsYamlOrMessage) {
  TempDir store;
  auto irisd = Irisd::Start(store.path());
  ASSERT_NE(irisd, nullptr);
  auto calibration = irisd->Calibration();
  std::ifstream photo(std::string(IRIS_SOURCE_DIR) + "/tests/data/opencv-charuco/img_00.jpg",
                      std::ios::binary);
  const std::string jpeg((std::istreambuf_iterator<char>(photo)), std::istreambuf_iterator<char>());
  ASSERT_FALSE(jpeg.empty());
  v1::TargetSpec as_yaml;
  as_yaml.set_target_yaml(
      "target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
      "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\nlegacyPattern: false\n");
  v1::TargetSpec as_message;
  auto* board = as_message.mutable_charuco();
  board->set_squares_x(5);
  board->set_squares_y(7);
  board->set_square_size_m(0.04);
  board->set_marker_size_m(0.02);  // dictionary left empty: DICT_6X6_250
  for (const v1::TargetSpec& target : {as_yaml, as_message}) {
    v1::CreateSessionRequest create;
    *create.mutable_target() = target;
    create.set_serial("SN-CHARUCO");
    v1::Session session;
    {
      Context context;
      const grpc::Status status = calibration->CreateSession(&context, create, &session);
      ASSERT_TRUE(status.ok()) << status.error_message();
    }
    v1::AddImageRequest add;
    add.set_session_id(session.session_id());
    add.set_name("img_00.jpg");
    add.set_image(jpeg);
    v1::ViewEvent event;
    {
      Context context;
      const grpc::Status status = calibration->AddImage(&context, add, &event);
      ASSERT_TRUE(status.ok()) << status.error_message();
    }
    EXPECT_TRUE(event.accepted()) << event.code() << ": " << event.reason();
    EXPECT_EQ(event.corners(), 24);
    v1::CloseSessionRequest close;
    close.set_session_id(session.session_id());
    v1::CloseSessionResponse closed;
    Context context;
    EXPECT_TRUE(calibration->CloseSession(&context, close, &closed).ok());
  }
  v1::CreateSessionRequest bad;
  *bad.mutable_target() = as_message;
  bad.mutable_target()->mutable_charuco()->set_dictionary("DICT_9X9_1");
  v1::Session session;
  Context context;
  const grpc::Status status = calibration->CreateSession(&context, bad, &session);
  EXPECT_EQ(CodeOf(status), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("'dictionary' is 'DICT_9X9_1'"), std::string::npos)
      << status.error_message();
}

TEST(CalibrationService, BadInputGetsItsStatusCodeAndTheServerKeepsServing) {
  TempDir store;
  // A corrupt file in the store is reported and skipped, not fatal.
  fs::create_directories(store.path() + "/SN-X/640x480");
  std::ofstream(store.path() + "/SN-X/640x480/v000001.json") << "{\"model\": ";
  auto irisd = Irisd::Start(store.path());
  ASSERT_NE(irisd, nullptr);
  ASSERT_TRUE(irisd->Serving());
  auto calibration = irisd->Calibration();
  auto intrinsics = irisd->Intrinsics();
  v1::Session session;

  {  // Unknown camera.
    v1::CreateSessionRequest create;
    create.set_camera_id("cam7");
    *create.mutable_target() = Checkerboard();
    Context context;
    const grpc::Status status = calibration->CreateSession(&context, create, &session);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::NOT_FOUND) << status.error_message();
    EXPECT_NE(status.error_message().find("cam0"), std::string::npos) << status.error_message();
  }
  // Malformed, absurd and oversized targets. The long one is a valid board
  // with 48 KiB of extra keys (a CreateSession request may weigh 64 KiB):
  // it is refused unparsed.
  std::string huge_yaml = test_support::kSimCheckerboardYaml;
  for (int key = 0; huge_yaml.size() < (48 << 10); ++key) {
    huge_yaml += "extra" + std::to_string(key) + ": 1\n";
  }
  for (const std::string_view bad : {"cols", "yaml", "none", "inf", "yaml_cols", "huge_yaml"}) {
    v1::CreateSessionRequest create;
    create.set_camera_id("cam0");
    if (bad == "cols") {
      *create.mutable_target() = Checkerboard();
      create.mutable_target()->mutable_checkerboard()->set_cols(1);
    } else if (bad == "yaml") {
      create.mutable_target()->set_target_yaml("target_type: [checkerboard");
    } else if (bad == "inf") {
      *create.mutable_target() = Checkerboard();
      create.mutable_target()->mutable_checkerboard()->set_row_spacing_m(
          std::numeric_limits<double>::infinity());
    } else if (bad == "yaml_cols") {
      create.mutable_target()->set_target_yaml(
          "target_type: checkerboard\ntargetCols: 100000\ntargetRows: 6\n"
          "rowSpacingMeters: 0.03\ncolSpacingMeters: 0.03\n");
    } else if (bad == "huge_yaml") {
      create.mutable_target()->set_target_yaml(huge_yaml);
    }
    Context context;
    const grpc::Status status = calibration->CreateSession(&context, create, &session);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::INVALID_ARGUMENT)
        << bad << ": " << status.error_message();
  }
  {  // Unknown session.
    v1::SolveRequest solve;
    solve.set_session_id("no-such-session");
    v1::CalibrationResult result;
    Context context;
    EXPECT_EQ(CodeOf(calibration->Solve(&context, solve, &result)), grpc::StatusCode::NOT_FOUND);
  }
  {  // 60 KiB ids (just under the 64 KiB a request of these methods may
     // weigh): refused with a short message, not echoed whole (a status
     // longer than gRPC's header limit would reach the client as another error).
    const std::string huge_id(60 << 10, 'x');
    v1::CreateSessionRequest create;
    create.set_camera_id(huge_id);
    *create.mutable_target() = Checkerboard();
    Context create_context;
    const grpc::Status created = calibration->CreateSession(&create_context, create, &session);
    EXPECT_EQ(CodeOf(created), grpc::StatusCode::INVALID_ARGUMENT) << created.error_message();
    EXPECT_NE(created.error_message().find("camera id 'xxxx"), std::string::npos);
    EXPECT_LT(created.error_message().size(), 1024u);
    v1::SolveRequest solve;
    solve.set_session_id(huge_id);
    v1::CalibrationResult result;
    Context solve_context;
    const grpc::Status solved = calibration->Solve(&solve_context, solve, &result);
    EXPECT_EQ(CodeOf(solved), grpc::StatusCode::INVALID_ARGUMENT) << solved.error_message();
    EXPECT_LT(solved.error_message().size(), 1024u);
    v1::CloseSessionRequest close;
    close.set_session_id(huge_id);
    v1::CloseSessionResponse closed;
    Context close_context;
    EXPECT_EQ(CodeOf(calibration->CloseSession(&close_context, close, &closed)),
              grpc::StatusCode::INVALID_ARGUMENT);
  }

  // A manual session on cam0: nothing is captured, so solve and commit are early.
  v1::CreateSessionRequest create;
  create.set_camera_id("cam0");
  *create.mutable_target() = Checkerboard();
  create.set_auto_capture(false);
  {
    Context context;
    ASSERT_TRUE(calibration->CreateSession(&context, create, &session).ok());
  }
  {
    v1::Session second;
    Context context;
    const grpc::Status status = calibration->CreateSession(&context, create, &second);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::FAILED_PRECONDITION) << status.error_message();
    EXPECT_NE(status.error_message().find(session.session_id()), std::string::npos);
  }
  {
    v1::CaptureRequest capture;
    capture.set_session_id(session.session_id());
    v1::ViewEvent event;
    Context context;
    const grpc::Status status = calibration->Capture(&context, capture, &event);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_TRUE(event.accepted()) << event.reason();
  }
  {
    v1::SolveRequest solve;
    solve.set_session_id(session.session_id());
    v1::CalibrationResult result;
    Context context;
    const grpc::Status status = calibration->Solve(&context, solve, &result);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(status.error_message().find("1 accepted"), std::string::npos)
        << status.error_message();
  }
  {
    v1::CommitRequest commit;
    commit.set_session_id(session.session_id());
    v1::Calibration out;
    Context context;
    EXPECT_EQ(CodeOf(calibration->Commit(&context, commit, &out)),
              grpc::StatusCode::FAILED_PRECONDITION);
  }
  {  // The client cancels its watch: the call ends, nothing else does.
    v1::WatchSessionRequest watch;
    watch.set_session_id(session.session_id());
    Context context;
    auto reader = calibration->WatchSession(&context, watch);
    v1::SessionProgress progress;
    ASSERT_TRUE(reader->Read(&progress));
    EXPECT_EQ(progress.views_accepted(), 1);
    context.TryCancel();
    while (reader->Read(&progress)) {
    }
    EXPECT_EQ(CodeOf(reader->Finish()), grpc::StatusCode::CANCELLED);
  }
  EXPECT_TRUE(irisd->Serving());

  // An image session: uploads that are corrupt or too large.
  v1::CreateSessionRequest images;
  *images.mutable_target() = Checkerboard();
  images.set_serial("SN-UPLOAD");
  v1::Session image_session;
  {
    Context context;
    ASSERT_TRUE(calibration->CreateSession(&context, images, &image_session).ok());
  }
  {
    v1::AddImageRequest add;
    add.set_session_id(image_session.session_id());
    add.set_name("corrupt.png");
    add.set_image(std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\x02\x80\0\0\x01\xe0garbage", 32));
    v1::ViewEvent event;
    Context context;
    const grpc::Status status = calibration->AddImage(&context, add, &event);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  }
  {
    v1::AddImageRequest add;
    add.set_session_id(image_session.session_id());
    add.set_name("huge.png");
    add.set_image(std::string((32 << 20) + 1, '\0'));
    v1::ViewEvent event;
    Context context;
    const grpc::Status status = calibration->AddImage(&context, add, &event);
    EXPECT_EQ(CodeOf(status), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  }
  {  // Capture needs a camera.
    v1::CaptureRequest capture;
    capture.set_session_id(image_session.session_id());
    v1::ViewEvent event;
    Context context;
    EXPECT_EQ(CodeOf(calibration->Capture(&context, capture, &event)),
              grpc::StatusCode::FAILED_PRECONDITION);
  }
  EXPECT_TRUE(irisd->Serving());

  // At most 8 sessions: two are open.
  std::vector<v1::Session> more(6);
  for (auto& extra : more) {
    Context context;
    ASSERT_TRUE(calibration->CreateSession(&context, images, &extra).ok());
  }
  {
    v1::Session one_too_many;
    Context context;
    EXPECT_EQ(CodeOf(calibration->CreateSession(&context, images, &one_too_many)),
              grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  for (const auto& extra : more) {
    v1::CloseSessionRequest close;
    close.set_session_id(extra.session_id());
    v1::CloseSessionResponse closed;
    Context context;
    EXPECT_TRUE(calibration->CloseSession(&context, close, &closed).ok());
  }
  {  // Closed twice: gone.
    v1::CloseSessionRequest close;
    close.set_session_id(more[0].session_id());
    v1::CloseSessionResponse closed;
    Context context;
    EXPECT_EQ(CodeOf(calibration->CloseSession(&context, close, &closed)),
              grpc::StatusCode::NOT_FOUND);
  }

  {  // Nothing stored for cam0; a request naming nothing.
    v1::GetCalibrationRequest get;
    get.set_camera_id("cam0");
    v1::Calibration out;
    Context context;
    EXPECT_EQ(CodeOf(intrinsics->GetCalibration(&context, get, &out)), grpc::StatusCode::NOT_FOUND);
  }
  {
    v1::ExportCalibrationRequest request;
    v1::ExportCalibrationResponse out;
    Context context;
    EXPECT_EQ(CodeOf(intrinsics->ExportCalibration(&context, request, &out)),
              grpc::StatusCode::INVALID_ARGUMENT);
  }
  EXPECT_TRUE(irisd->Serving());
}

using test_support::CommandResult;

CommandResult RunIris(const std::string& args) {
  return test_support::RunCommand(fmt::format("{} {}", IRIS_CLI_PATH, args));
}

TEST(IrisCli, CalibratesLiveOverGrpcAndPrintsTheStoredIntrinsics) {
  TempDir store;
  TempDir files;
  auto irisd = Irisd::Start(store.path());
  ASSERT_NE(irisd, nullptr);
  const std::string target = files.path() + "/target.yaml";
  std::ofstream(target) << test_support::kSimCheckerboardYaml;
  const std::string json = files.path() + "/result.json";
  const std::string server = fmt::format("--server {}", irisd->address());
  const CommandResult calibrated = RunIris(fmt::format(
      "calibrate --camera cam0 --target {} --views 8 --json {} {}", target, json, server));
  EXPECT_EQ(calibrated.exit_code, 0) << calibrated.output;
  EXPECT_NE(calibrated.output.find("views    8 accepted"), std::string::npos) << calibrated.output;
  EXPECT_NE(calibrated.output.find("fx       "), std::string::npos) << calibrated.output;
  EXPECT_NE(calibrated.output.find("committed SIM-"), std::string::npos) << calibrated.output;
  EXPECT_NE(calibrated.output.find("as version 1"), std::string::npos) << calibrated.output;
  EXPECT_TRUE(fs::exists(json));

  const CommandResult printed = RunIris(fmt::format("intrinsics cam0 --format opencv {}", server));
  ASSERT_EQ(printed.exit_code, 0) << printed.output;
  cv::FileStorage yaml(printed.output, cv::FileStorage::READ | cv::FileStorage::MEMORY);
  ASSERT_TRUE(yaml.isOpened()) << printed.output;
  cv::Mat camera_matrix;
  yaml["camera_matrix"] >> camera_matrix;
  ASSERT_EQ(camera_matrix.rows, 3);
  EXPECT_NEAR(camera_matrix.at<double>(0, 0), kFx, 0.01 * kFx);

  const CommandResult unknown = RunIris(fmt::format("intrinsics cam4 {}", server));
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_NE(unknown.output.find("NOT_FOUND"), std::string::npos) << unknown.output;
  EXPECT_TRUE(irisd->Serving());
}

// A board that never holds still (a new pose every frame, as when it is
// waved about): the live command does not sit silent, it counts the
// rejections and says what to do.
TEST(IrisCli, LiveCalibrationSaysWhatToDoWhenNoViewComes) {
  TempDir store;
  TempDir files;
  auto irisd = test_support::IrisdProcess::Start(
      IRISD_PATH,
      {"--camera", "sim:checkerboard?width=640&height=480&fx=500&fy=500&motion=jump&fps=30",
       "--store", store.path()});
  ASSERT_NE(irisd, nullptr);
  const std::string target = files.path() + "/target.yaml";
  std::ofstream(target) << test_support::kSimCheckerboardYaml;
  const CommandResult waved = RunIris(fmt::format(
      "--server {} calibrate --camera cam0 --target {} --timeout 6", irisd->address(), target));
  EXPECT_NE(waved.exit_code, 0) << waved.output;
  EXPECT_NE(waved.output.find("hint: every frame moving: hold the board still for half a second"),
            std::string::npos)
      << waved.output;
  EXPECT_NE(waved.output.find("(moving "), std::string::npos) << waved.output;
}

}  // namespace
}  // namespace iris
