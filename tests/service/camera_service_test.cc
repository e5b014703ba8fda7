// CameraService end to end, in process: a real gRPC server on 127.0.0.1 with
// simulated cameras, and clients over loopback.
#include "iris/server/camera_service.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "iris/backends/backends.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame.h"
#include "iris/server/camera_manager.h"
#include "iris/server/server.h"
#include "iris/sim/scene.h"
#include "iris/sim/sim_camera.h"
#include "iris/v1/camera.grpc.pb.h"
#include "test_support.h"

namespace iris::service {
namespace {

using ::testing::HasSubstr;

// Noise-free and held still, the sim reuses its frames (cheap: four cameras
// stream all the time on two cores). cam0 is the everyday camera, cam1 is
// unplugged every 30 frames, cam2 has a strong lens distortion (and the
// tests inject its true lens as its calibration), cam3's frames exceed 4 MiB.
constexpr const char* kStill = "noise=0&shot_noise=0&hold=1000000";
const std::vector<std::string>& CameraUris() {
  static const std::vector<std::string> uris = {
      fmt::format("sim:checkerboard?width=640&height=480&fx=500&fy=500&fps=60&{}", kStill),
      fmt::format(
          "sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=60&disconnect_after=30&{}",
          kStill),
      fmt::format("sim:checkerboard?width=640&height=480&fx=500&fy=500&model=radtan5&"
                  "dist=-0.28,0.09,0.0008,-0.0005,0&fps=30&max_tilt=20&min_distance=0.3&max_"
                  "distance=0.34&seed=4&{}",
                  kStill),
      fmt::format("sim:checkerboard?width=2560&height=1920&fx=2000&fy=2000&fps=5&{}", kStill),
  };
  return uris;
}

geometry::Camera TrueLens(const std::string& uri) {
  auto parsed = drivers::ParseCameraUri(uri);
  auto scene = sim::SceneFromUri(*parsed);
  return scene->camera;
}

// An irisd in this process, with a client channel that accepts 64 MiB.
struct TestServer {
  std::unique_ptr<CameraManager> cameras;
  TokenAuth auth{""};
  ShutdownFlag shutdown;
  std::unique_ptr<IrisServer> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::CameraService::Stub> stub;

  // `registry` (borrowed, must outlive the server): AllBackends() when null.
  static std::unique_ptr<TestServer> Start(const std::vector<std::string>& uris,
                                           CameraServiceOptions options = {},
                                           CalibrationLookup calibration = nullptr,
                                           const drivers::CameraRegistry* registry = nullptr) {
    auto test = std::make_unique<TestServer>();
    CameraManagerOptions camera_options;
    camera_options.uris = uris;
    camera_options.reconnect_interval = absl::Milliseconds(100);
    auto cameras =
        CameraManager::Create(registry ? *registry : backends::AllBackends(), camera_options);
    EXPECT_TRUE(cameras.ok()) << cameras.status();
    if (!cameras.ok()) return nullptr;
    test->cameras = *std::move(cameras);
    ServiceContext context{test->cameras.get(), &test->auth, std::move(calibration)};
    context.shutdown = &test->shutdown;
    std::vector<std::unique_ptr<grpc::Service>> services;
    services.push_back(std::make_unique<CameraServiceImpl>(context, options));
    ServerOptions server_options;
    server_options.listen = "127.0.0.1:0";
    server_options.shutdown = &test->shutdown;
    auto server = IrisServer::Start(server_options, std::move(services));
    EXPECT_TRUE(server.ok()) << server.status();
    if (!server.ok()) return nullptr;
    test->server = *std::move(server);
    grpc::ChannelArguments arguments;
    arguments.SetMaxReceiveMessageSize(64 << 20);
    test->channel = grpc::CreateCustomChannel(fmt::format("127.0.0.1:{}", test->server->port()),
                                              grpc::InsecureChannelCredentials(), arguments);
    test->stub = v1::CameraService::NewStub(test->channel);
    return test;
  }
};

std::unique_ptr<grpc::ClientContext> Context(double seconds = 10) {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(int64_t(seconds * 1000)));
  return context;
}

// A client whose receive window stays at 64 KiB (no BDP probing), so that
// gRPC holds at most a frame or two in flight.
std::unique_ptr<v1::CameraService::Stub> SmallWindowStub(const TestServer& server) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 64 << 10);
  arguments.SetMaxReceiveMessageSize(64 << 20);
  return v1::CameraService::NewStub(
      grpc::CreateCustomChannel(fmt::format("127.0.0.1:{}", server.server->port()),
                                grpc::InsecureChannelCredentials(), arguments));
}

cv::Mat RawImage(const v1::Frame& frame) {
  EXPECT_EQ(frame.encoding(), v1::ENCODING_RAW);
  const int type = frame.pixel_format() == v1::PIXEL_FORMAT_BGR8 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(frame.height(), frame.width(), type, const_cast<char*>(frame.data().data()),
                 size_t(frame.stride()))
      .clone();
}

cv::Mat Decode(const v1::Frame& frame) {
  if (frame.encoding() == v1::ENCODING_RAW) return RawImage(frame);
  const std::vector<uint8_t> file(frame.data().begin(), frame.data().end());
  return cv::imdecode(file, cv::IMREAD_UNCHANGED);
}

// RMS distance (pixels) of the board's corners found in `image` from the best
// homography of the board: 0 for a perfect pinhole image of a plane. -1 when
// the board is not found.
double HomographyRmsPx(const cv::Mat& image) {
  const cv::Size pattern(9, 6);  // the built-in checkerboard's inner corners
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCorners(image, pattern, corners,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return -1;
  }
  cv::cornerSubPix(image, corners, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
  std::vector<cv::Point2f> board;
  for (int r = 0; r < pattern.height; ++r)
    for (int c = 0; c < pattern.width; ++c) board.emplace_back(float(c), float(r));
  const cv::Mat h = cv::findHomography(board, corners, 0);
  std::vector<cv::Point2f> predicted;
  cv::perspectiveTransform(board, predicted, h);
  double sum = 0;
  for (size_t i = 0; i < corners.size(); ++i) {
    const cv::Point2f d = predicted[i] - corners[i];
    sum += d.x * d.x + d.y * d.y;
  }
  return std::sqrt(sum / double(corners.size()));
}

class CameraServiceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string lens_uri = CameraUris()[2];
    server_ = TestServer::Start(CameraUris(), {}, [lens_uri](const ManagedCamera& camera) {
                return camera.id == "cam2" ? std::optional(TrueLens(lens_uri)) : std::nullopt;
              }).release();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }
  void SetUp() override { ASSERT_NE(server_, nullptr); }

  v1::CameraService::Stub& stub() { return *server_->stub; }

  v1::CameraDescription Describe(const std::string& id) {
    v1::GetCameraRequest request;
    request.set_camera_id(id);
    v1::CameraDescription description;
    auto context = Context();
    const grpc::Status status = stub().GetCamera(context.get(), request, &description);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return description;
  }

  // Waits until nothing reads `id` any more: no streams, no grabber queues.
  bool WaitUntilIdle(const std::string& id) {
    return test_support::Eventually(
        [&] {
          const v1::CameraDescription d = Describe(id);
          return d.statistics().streams() == 0 && d.statistics().subscribers() == 0;
        },
        std::chrono::seconds(5), std::chrono::milliseconds(20));
  }

  grpc::Status Grab(const std::string& id, const v1::FrameOptions& options, v1::Frame* frame) {
    v1::GrabFrameRequest request;
    request.set_camera_id(id);
    *request.mutable_options() = options;
    auto context = Context();
    return stub().GrabFrame(context.get(), request, frame);
  }

  // The status StreamFrames ends with after at most one frame.
  grpc::Status FirstStreamStatus(const v1::StreamFramesRequest& request) {
    auto context = Context(5);
    auto reader = stub().StreamFrames(context.get(), request);
    v1::Frame frame;
    if (reader->Read(&frame)) {
      context->TryCancel();
      reader->Finish();
      return grpc::Status::OK;
    }
    return reader->Finish();
  }

  static TestServer* server_;
};

TestServer* CameraServiceTest::server_ = nullptr;

TEST_F(CameraServiceTest, ListsTheCamerasConnectedAndWhichAreCalibrated) {
  v1::ListCamerasResponse response;
  auto context = Context();
  ASSERT_TRUE(stub().ListCameras(context.get(), {}, &response).ok());
  ASSERT_EQ(response.cameras_size(), 4);
  for (int i = 0; i < 4; ++i) {
    const v1::Camera& camera = response.cameras(i);
    EXPECT_EQ(camera.id(), fmt::format("cam{}", i));
    EXPECT_EQ(camera.backend(), "sim");
    EXPECT_THAT(camera.serial(), HasSubstr("SIM-"));
    EXPECT_EQ(camera.calibrated(), i == 2) << camera.id();
  }
  EXPECT_TRUE(response.cameras(0).connected());
}

TEST_F(CameraServiceTest, GetCameraDescribesControlsAndStatistics) {
  const v1::CameraDescription d = Describe("cam0");
  EXPECT_EQ(d.camera().id(), "cam0");
  std::vector<std::string> names;
  for (const auto& control : d.controls()) names.push_back(control.name());
  EXPECT_THAT(names, ::testing::IsSupersetOf({"exposure_us", "gain_db", "frame_rate"}));
  EXPECT_GT(d.statistics().frames_grabbed(), 0u);
  EXPECT_EQ(d.statistics().streams(), 0);
}

TEST_F(CameraServiceTest, UnknownCameraIsNotFoundNamingTheCamerasThereAre) {
  v1::GetCameraRequest request;
  request.set_camera_id("cam9");
  v1::CameraDescription description;
  auto context = Context();
  grpc::Status status = stub().GetCamera(context.get(), request, &description);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(status.error_message(), HasSubstr("cam0"));

  v1::Frame frame;
  EXPECT_EQ(Grab("cam9", {}, &frame).error_code(), grpc::StatusCode::NOT_FOUND);
  v1::StreamFramesRequest stream;
  stream.set_camera_id("cam9");
  EXPECT_EQ(FirstStreamStatus(stream).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(CameraServiceTest, AHugeCameraIdIsRefusedWithAShortMessage) {
  // Echoed whole, a 60 KiB id (just under the 64 KiB a GetCamera request may
  // weigh) would overflow gRPC's header limit and reach the client as
  // RESOURCE_EXHAUSTED instead.
  const std::string huge_id(60 << 10, 'c');
  v1::GetCameraRequest request;
  request.set_camera_id(huge_id);
  v1::CameraDescription description;
  auto context = Context();
  const grpc::Status status = stub().GetCamera(context.get(), request, &description);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("ids are at most 256"));
  EXPECT_LT(status.error_message().size(), 1024u);
  v1::StreamFramesRequest stream;
  stream.set_camera_id(huge_id);
  EXPECT_EQ(FirstStreamStatus(stream).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(CameraServiceTest, ExposureControlChangesTheBrightnessOfTheNextFrames) {
  auto mean_of_next_frame = [&] {
    v1::Frame frame;
    // The first grab may still be exposed the old way; the second is not.
    EXPECT_TRUE(Grab("cam0", {}, &frame).ok());
    EXPECT_TRUE(Grab("cam0", {}, &frame).ok());
    return cv::mean(RawImage(frame))[0];
  };
  auto set_exposure = [&](double value) {
    v1::SetControlRequest request;
    request.set_camera_id("cam0");
    request.set_name("exposure_us");
    request.set_value(value);
    v1::Control control;
    auto context = Context();
    const grpc::Status status = stub().SetControl(context.get(), request, &control);
    EXPECT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(control.value(), value);
  };
  const double normal = mean_of_next_frame();
  set_exposure(5000);
  const double half = mean_of_next_frame();
  set_exposure(10000);
  EXPECT_NEAR(half / normal, 0.5, 0.05) << normal << " " << half;
  EXPECT_NEAR(mean_of_next_frame(), normal, 1.0);

  v1::SetControlRequest bad;
  bad.set_camera_id("cam0");
  bad.set_name("exposure_us");
  bad.set_value(-1);
  v1::Control control;
  auto context = Context();
  EXPECT_EQ(stub().SetControl(context.get(), bad, &control).error_code(),
            grpc::StatusCode::OUT_OF_RANGE);
}

TEST_F(CameraServiceTest, GrabFrameRawPngAndJpegDecodeToTheCameraSize) {
  for (v1::Encoding encoding : {v1::ENCODING_RAW, v1::ENCODING_PNG, v1::ENCODING_JPEG}) {
    v1::FrameOptions options;
    options.set_encoding(encoding);
    v1::Frame frame;
    const grpc::Status status = Grab("cam0", options, &frame);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(frame.encoding(), encoding);
    EXPECT_EQ(frame.pixel_format(), v1::PIXEL_FORMAT_MONO8);
    EXPECT_GT(frame.sent_timestamp_ns(), frame.host_timestamp_ns());
    const cv::Mat image = Decode(frame);
    ASSERT_FALSE(image.empty()) << v1::Encoding_Name(encoding);
    EXPECT_EQ(image.cols, 640);
    EXPECT_EQ(image.rows, 480);
    EXPECT_EQ(image.channels(), 1);
    EXPECT_FALSE(frame.undistorted());
  }
  const cv::Mat raw = [&] {
    v1::Frame frame;
    EXPECT_TRUE(Grab("cam0", {}, &frame).ok());
    EXPECT_EQ(frame.stride(), 640);
    return RawImage(frame);
  }();
  v1::FrameOptions png;
  png.set_encoding(v1::ENCODING_PNG);
  v1::Frame frame;
  ASSERT_TRUE(Grab("cam0", png, &frame).ok());
  EXPECT_EQ(cv::norm(Decode(frame), raw, cv::NORM_INF), 0) << "PNG is lossless (still camera)";
}

TEST_F(CameraServiceTest, GrabFrameScalesAndConvertsToBgr) {
  v1::FrameOptions options;
  options.set_scale(0.5);
  options.set_pixel_format(v1::PIXEL_FORMAT_BGR8);
  options.set_encoding(v1::ENCODING_JPEG);
  options.set_jpeg_quality(70);
  v1::Frame frame;
  ASSERT_TRUE(Grab("cam0", options, &frame).ok());
  const cv::Mat image = Decode(frame);
  EXPECT_EQ(image.cols, 320);
  EXPECT_EQ(image.rows, 240);
  EXPECT_EQ(image.channels(), 3);
  EXPECT_EQ(frame.width(), 320);
  EXPECT_EQ(frame.pixel_format(), v1::PIXEL_FORMAT_BGR8);
}

TEST_F(CameraServiceTest, FramesLargerThanFourMebibytesArriveWhole) {
  v1::Frame frame;
  const grpc::Status status = Grab("cam3", {}, &frame);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(frame.data().size(), 2560u * 1920u);  // 4.7 MiB

  // A client that keeps gRPC's default 4 MiB receive limit cannot take it.
  auto channel = grpc::CreateChannel(fmt::format("127.0.0.1:{}", server_->server->port()),
                                     grpc::InsecureChannelCredentials());
  auto small_stub = v1::CameraService::NewStub(channel);
  v1::GrabFrameRequest request;
  request.set_camera_id("cam3");
  auto context = Context();
  EXPECT_EQ(small_stub->GrabFrame(context.get(), request, &frame).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(CameraServiceTest, StreamFramesDeliversIncreasingSequencesAtTheCameraRate) {
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto context = Context();
  auto reader = stub().StreamFrames(context.get(), request);
  v1::Frame frame;
  std::vector<uint64_t> sequences;
  std::vector<int64_t> device_ns;
  std::vector<int64_t> host_ns;
  while (sequences.size() < 60 && reader->Read(&frame)) {
    sequences.push_back(frame.sequence());
    device_ns.push_back(frame.device_timestamp_ns());
    host_ns.push_back(frame.host_timestamp_ns());
    EXPECT_EQ(frame.width(), 640);
    EXPECT_EQ(frame.data().size(), 640u * 480u);
  }
  context->TryCancel();
  reader->Finish();
  ASSERT_EQ(sequences.size(), 60u);
  for (size_t i = 1; i < sequences.size(); ++i) {
    EXPECT_GT(sequences[i], sequences[i - 1]);
    EXPECT_GT(host_ns[i], host_ns[i - 1]);
    // On the camera's clock each frame is 1/60 s after the one before it,
    // to the nanosecond its period is rounded to (a slow reader skips
    // frames, and the rounding adds up over them).
    const double frames_apart = double(sequences[i] - sequences[i - 1]);
    EXPECT_NEAR(double(device_ns[i] - device_ns[i - 1]), frames_apart * 1e9 / 60, frames_apart);
  }
  EXPECT_TRUE(WaitUntilIdle("cam0"));
}

TEST_F(CameraServiceTest, MaxFpsCapsTheRateAndCountsTheSkippedFrames) {
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  request.set_max_fps(15);
  auto context = Context();
  auto reader = stub().StreamFrames(context.get(), request);
  constexpr int kFrames = 20;
  std::vector<v1::Frame> frames(kFrames);
  for (v1::Frame& frame : frames) ASSERT_TRUE(reader->Read(&frame));
  context->TryCancel();
  reader->Finish();
  // The cap goes by the frames' host timestamps: the nth frame after the
  // first is at least n periods later, less the 1/8 period it lets pass early.
  constexpr int64_t kPeriodNs = 1'000'000'000 / 15;
  uint64_t dropped = 0;
  for (int n = 1; n < kFrames; ++n) {
    EXPECT_GE(frames[n].host_timestamp_ns() - frames[0].host_timestamp_ns(),
              n * kPeriodNs - kPeriodNs / 8)
        << "frame " << n;
    // Skipped frames are counted, and they are frames the camera sent between the two.
    EXPECT_LT(frames[n].dropped_before(), frames[n].sequence() - frames[n - 1].sequence());
    dropped += frames[n].dropped_before();
  }
  // A 60 fps camera capped at 15 fps sends ~4 frames per frame let through.
  EXPECT_GE(frames.back().sequence() - frames.front().sequence(), 3u * (kFrames - 1));
  EXPECT_GT(dropped, 0u);
}

TEST_F(CameraServiceTest, ASlowClientDropsFramesWhileAFastOneKeepsTheFullRate) {
  std::atomic<bool> stop{false};
  uint64_t slow_dropped = 0;
  int slow_frames = 0;
  std::thread slow([&] {
    v1::StreamFramesRequest request;
    request.set_camera_id("cam0");
    auto context = Context();
    // A small receive window: otherwise gRPC buffers a dozen frames (sent
    // before irisd had to skip any) ahead of a client this slow.
    auto slow_stub = SmallWindowStub(*server_);
    auto reader = slow_stub->StreamFrames(context.get(), request);
    v1::Frame frame;
    while (!stop && reader->Read(&frame)) {
      ++slow_frames;
      slow_dropped += frame.dropped_before();
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    context->TryCancel();
    reader->Finish();
  });

  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto context = Context();
  auto reader = stub().StreamFrames(context.get(), request);
  v1::Frame frame;
  ASSERT_TRUE(reader->Read(&frame));
  const uint64_t first = frame.sequence();
  uint64_t fast_dropped = 0;
  int fast_frames = 0;
  while (fast_frames < 180 && reader->Read(&frame)) {  // 3 s of the camera's frames
    ++fast_frames;
    fast_dropped += frame.dropped_before();
  }
  const uint64_t camera_frames = frame.sequence() - first;
  context->TryCancel();
  reader->Finish();
  stop = true;
  slow.join();  // before any assertion, which would leave it running

  EXPECT_EQ(fast_frames, 180) << "the fast stream ended early";

  EXPECT_GT(slow_dropped, 0u) << slow_frames << " slow frames";
  // The full rate: the fast client gets nearly every frame the camera sent.
  EXPECT_GT(fast_frames, 0.8 * double(camera_frames)) << fast_dropped << " dropped";
  EXPECT_TRUE(WaitUntilIdle("cam0"));
}

TEST_F(CameraServiceTest, CancellingAStreamFreesItsSubscription) {
  for (bool undistort : {false, true}) {
    const std::string id = undistort ? "cam2" : "cam0";
    v1::StreamFramesRequest request;
    request.set_camera_id(id);
    request.mutable_options()->set_undistort(undistort);
    auto context = Context();
    auto reader = stub().StreamFrames(context.get(), request);
    v1::Frame frame;
    for (int i = 0; i < 3; ++i) ASSERT_TRUE(reader->Read(&frame));
    const v1::CameraDescription during = Describe(id);
    EXPECT_EQ(during.statistics().streams(), 1);
    EXPECT_EQ(during.statistics().subscribers(), 1);
    context->TryCancel();
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
    EXPECT_TRUE(WaitUntilIdle(id)) << id;
  }
}

TEST_F(CameraServiceTest, BadOptionsAreInvalidArgumentSayingWhatIsAccepted) {
  struct Case {
    std::function<void(v1::StreamFramesRequest*)> set;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](auto* r) { r->mutable_options()->set_scale(-1); }, "scale = -1"},
      {[](auto* r) { r->mutable_options()->set_scale(1.5); }, "0 < scale <= 1"},
      {[](auto* r) { r->mutable_options()->set_jpeg_quality(101); }, "1..100"},
      {[](auto* r) { r->mutable_options()->set_balance(2); }, "balance = 2"},
      {[](auto* r) { r->mutable_options()->set_encoding(v1::Encoding(7)); }, "encoding = 7"},
      {[](auto* r) { r->mutable_options()->set_pixel_format(v1::PIXEL_FORMAT_YUYV); },
       "PIXEL_FORMAT_YUYV"},
      {[](auto* r) { r->set_max_fps(-5); }, "max_fps = -5"},
  };
  for (const Case& c : cases) {
    v1::StreamFramesRequest request;
    request.set_camera_id("cam0");
    c.set(&request);
    const grpc::Status status = FirstStreamStatus(request);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.message;
    EXPECT_THAT(status.error_message(), HasSubstr(c.message));
  }
  v1::GrabFrameRequest grab;
  grab.set_camera_id("cam0");
  grab.set_timeout_s(-1);
  v1::Frame frame;
  auto context = Context();
  EXPECT_EQ(stub().GrabFrame(context.get(), grab, &frame).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(WaitUntilIdle("cam0"));
}

TEST_F(CameraServiceTest, UndistortWithoutCalibrationIsFailedPrecondition) {
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  request.mutable_options()->set_undistort(true);
  const grpc::Status status = FirstStreamStatus(request);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(status.error_message(),
            "camera cam0 has no calibration; run a calibration session first");
  v1::Frame frame;
  v1::FrameOptions options;
  options.set_undistort(true);
  EXPECT_EQ(Grab("cam0", options, &frame).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(CameraServiceTest, UndistortedBoardCornersLieOnAHomography) {
  v1::Frame raw;
  ASSERT_TRUE(Grab("cam2", {}, &raw).ok());
  const double raw_rms = HomographyRmsPx(RawImage(raw));
  ASSERT_GT(raw_rms, 0) << "board not found in the raw frame";
  EXPECT_GT(raw_rms, 1.0) << "the raw frame is distorted";

  for (double balance : {0.0, 1.0}) {
    v1::FrameOptions options;
    options.set_undistort(true);
    options.set_balance(balance);
    v1::Frame frame;
    const grpc::Status status = Grab("cam2", options, &frame);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_TRUE(frame.undistorted());
    EXPECT_EQ(frame.width(), 640);
    EXPECT_EQ(frame.height(), 480);
    ASSERT_EQ(frame.new_camera_matrix_size(), 9);
    EXPECT_EQ(frame.new_camera_matrix(8), 1.0);
    const double rms = HomographyRmsPx(RawImage(frame));
    ASSERT_GT(rms, 0) << "board not found at balance " << balance;
    EXPECT_LT(rms, 0.3) << "balance " << balance << ", raw " << raw_rms;
  }

  // Scaled: the maps are made for the output size.
  v1::FrameOptions half;
  half.set_undistort(true);
  half.set_scale(0.5);
  half.set_encoding(v1::ENCODING_PNG);
  v1::Frame frame;
  ASSERT_TRUE(Grab("cam2", half, &frame).ok());
  const cv::Mat image = Decode(frame);
  EXPECT_EQ(image.cols, 320);
  EXPECT_EQ(image.rows, 240);
  EXPECT_NEAR(frame.new_camera_matrix(2), 160, 40);
  EXPECT_TRUE(WaitUntilIdle("cam2"));
}

TEST_F(CameraServiceTest, UndistortedStreamsOfOneViewShareOneFeed) {
  v1::StreamFramesRequest request;
  request.set_camera_id("cam2");
  request.mutable_options()->set_undistort(true);
  auto context_a = Context();
  auto context_b = Context();
  auto a = stub().StreamFrames(context_a.get(), request);
  auto b = stub().StreamFrames(context_b.get(), request);
  v1::Frame frame_a, frame_b;
  ASSERT_TRUE(a->Read(&frame_a));
  ASSERT_TRUE(b->Read(&frame_b));
  ASSERT_TRUE(a->Read(&frame_a));
  ASSERT_TRUE(b->Read(&frame_b));
  const v1::CameraDescription d = Describe("cam2");
  EXPECT_EQ(d.statistics().streams(), 2);
  EXPECT_EQ(d.statistics().subscribers(), 1) << "one undistortion feed reads the camera";
  for (auto* context : {context_a.get(), context_b.get()}) context->TryCancel();
  a->Finish();
  b->Finish();
  EXPECT_TRUE(WaitUntilIdle("cam2"));
}

TEST_F(CameraServiceTest, StreamsOfOneCameraInDifferentFormatsEachGetTheirOwn) {
  // Streams share a frame's encoding only when they ask for the same one.
  struct Asked {
    v1::Encoding encoding;
    double scale;
    int quality;
  };
  // Four: the most one connection may open on a camera.
  const std::vector<Asked> asked = {{v1::ENCODING_PNG, 1, 0},
                                    {v1::ENCODING_PNG, 1, 0},
                                    {v1::ENCODING_PNG, 0.5, 0},
                                    {v1::ENCODING_JPEG, 1, 20}};
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::Frame>>> readers;
  for (const Asked& a : asked) {
    v1::StreamFramesRequest request;
    request.set_camera_id("cam0");
    request.mutable_options()->set_encoding(a.encoding);
    request.mutable_options()->set_scale(a.scale);
    request.mutable_options()->set_jpeg_quality(a.quality);
    contexts.push_back(Context());
    readers.push_back(stub().StreamFrames(contexts.back().get(), request));
  }
  std::vector<v1::Frame> frames(asked.size());
  for (int round = 0; round < 3; ++round) {
    for (size_t i = 0; i < asked.size(); ++i) ASSERT_TRUE(readers[i]->Read(&frames[i])) << i;
  }
  for (size_t i = 0; i < asked.size(); ++i) {
    EXPECT_EQ(frames[i].encoding(), asked[i].encoding) << i;
    const cv::Mat image = Decode(frames[i]);
    EXPECT_EQ(image.cols, asked[i].scale == 1 ? 640 : 320) << i;
    EXPECT_EQ(image.rows, asked[i].scale == 1 ? 480 : 240) << i;
  }
  EXPECT_EQ(frames[0].data().substr(1, 3), "PNG");
  EXPECT_EQ(frames[2].data().substr(1, 3), "PNG");
  EXPECT_EQ(frames[3].data().substr(0, 2), "\xFF\xD8") << "a JPEG file";
  if (frames[0].sequence() == frames[1].sequence()) {
    EXPECT_EQ(frames[0].data(), frames[1].data()) << "one frame, one encoding";
  }
  for (auto& context : contexts) context->TryCancel();
  for (auto& reader : readers) reader->Finish();
  EXPECT_TRUE(WaitUntilIdle("cam0"));
}

TEST_F(CameraServiceTest, ALostCameraIsReopenedAndItsStreamGoesOn) {
  v1::StreamFramesRequest request;
  request.set_camera_id("cam1");
  auto context = Context();
  auto reader = stub().StreamFrames(context.get(), request);
  v1::Frame frame;
  int frames = 0, restarts = 0, after_restart = 0;
  std::optional<uint64_t> last;
  // 30 frames, then unplugged; reopened 100 ms later, its sequence numbers
  // starting afresh. The call's deadline ends a stream that never resumes.
  while (after_restart < 10 && reader->Read(&frame)) {
    ++frames;
    if (last && frame.sequence() < *last) ++restarts;
    if (restarts > 0) ++after_restart;
    last = frame.sequence();
  }
  context->TryCancel();
  reader->Finish();
  EXPECT_GE(restarts, 1) << frames << " frames";
  EXPECT_EQ(after_restart, 10) << frames << " frames";
  EXPECT_GE(Describe("cam1").statistics().reconnects(), 1u);
}

TEST_F(CameraServiceTest, ControlsSetBeforeAReconnectAreSetAgainOnTheReopenedCamera) {
  // cam1 is unplugged every 30 frames (half a second) and comes back with
  // the defaults of its URI.
  v1::SetControlRequest request;
  request.set_camera_id("cam1");
  request.set_name("gain_db");
  request.set_value(12);
  v1::Control control;
  ASSERT_TRUE(test_support::Eventually([&] {
    auto context = Context();
    return stub().SetControl(context.get(), request, &control).ok();  // fails while it is away
  }));
  const uint64_t reconnects = Describe("cam1").statistics().reconnects();
  ASSERT_TRUE(test_support::Eventually(
      [&] { return Describe("cam1").statistics().reconnects() >= reconnects + 2; }));
  // Read while it is connected (a lost camera lists no controls).
  v1::CameraDescription description;
  std::optional<double> gain;
  ASSERT_TRUE(test_support::Eventually([&] {
    description = Describe("cam1");
    for (const v1::Control& c : description.controls()) {
      if (c.name() == "gain_db") gain = c.value();
    }
    return gain.has_value();
  }));
  EXPECT_EQ(*gain, 12);
  EXPECT_EQ(description.statistics().controls_not_restored_size(), 0);
}

TEST_F(CameraServiceTest, HealthServiceSaysServing) {
  auto health = grpc::health::v1::Health::NewStub(server_->channel);
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  auto context = Context();
  ASSERT_TRUE(health->Check(context.get(), request, &response).ok());
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

// Last: everything above left the server in a state to go on serving.
TEST_F(CameraServiceTest, KeepsServingAfterEverythingAbove) {
  v1::ListCamerasResponse response;
  auto context = Context();
  ASSERT_TRUE(stub().ListCameras(context.get(), {}, &response).ok());
  for (const char* id : {"cam0", "cam2", "cam3"}) {
    EXPECT_TRUE(WaitUntilIdle(id)) << id;
    v1::Frame frame;
    EXPECT_TRUE(Grab(id, {}, &frame).ok()) << id;
  }
}

TEST(CameraServiceStreams, TooManyStreamsPerCameraIsResourceExhausted) {
  auto server = TestServer::Start({CameraUris()[0]}, {.max_streams_per_camera = 2});
  ASSERT_NE(server, nullptr);
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::Frame>>> readers;
  v1::Frame frame;
  for (int i = 0; i < 2; ++i) {
    contexts.push_back(Context());
    readers.push_back(server->stub->StreamFrames(contexts.back().get(), request));
    ASSERT_TRUE(readers.back()->Read(&frame));
  }
  {
    auto context = Context();
    auto reader = server->stub->StreamFrames(context.get(), request);
    EXPECT_FALSE(reader->Read(&frame));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(status.error_message(), HasSubstr("--max-streams-per-camera"));
  }
  // Closing one makes room.
  contexts[0]->TryCancel();
  readers[0]->Finish();
  EXPECT_TRUE(test_support::Eventually(
      [&] {
        auto context = Context();
        auto reader = server->stub->StreamFrames(context.get(), request);
        const bool streamed = reader->Read(&frame);
        context->TryCancel();
        reader->Finish();
        return streamed;
      },
      std::chrono::seconds(5)));
  contexts[1]->TryCancel();
  readers[1]->Finish();
}

// A stub on a connection of its own: to irisd, another client.
std::unique_ptr<v1::CameraService::Stub> OtherClientStub(const TestServer& server) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  arguments.SetMaxReceiveMessageSize(64 << 20);
  return v1::CameraService::NewStub(
      grpc::CreateCustomChannel(fmt::format("127.0.0.1:{}", server.server->port()),
                                grpc::InsecureChannelCredentials(), arguments));
}

// Streams opened by one stub, each read once; ends them when destroyed.
struct OpenStreams {
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::Frame>>> readers;

  // The first frame of a new stream, or the status it ended with.
  grpc::Status Open(v1::CameraService::Stub& stub) {
    v1::StreamFramesRequest request;
    request.set_camera_id("cam0");
    contexts.push_back(Context());
    readers.push_back(stub.StreamFrames(contexts.back().get(), request));
    v1::Frame frame;
    if (readers.back()->Read(&frame)) return grpc::Status::OK;
    const grpc::Status status = readers.back()->Finish();
    readers.pop_back();  // finished: not again at the end
    contexts.pop_back();
    return status;
  }
  ~OpenStreams() {
    for (auto& context : contexts) context->TryCancel();
    for (auto& reader : readers) reader->Finish();
  }
};

TEST(CameraServiceStreams, OneClientCannotTakeEveryStreamOfACamera) {
  auto server = TestServer::Start({CameraUris()[0]},
                                  {.max_streams_per_camera = 4, .max_streams_per_client = 2});
  ASSERT_NE(server, nullptr);
  OpenStreams greedy;
  ASSERT_TRUE(greedy.Open(*server->stub).ok());
  ASSERT_TRUE(greedy.Open(*server->stub).ok());
  const grpc::Status third = greedy.Open(*server->stub);
  EXPECT_EQ(third.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(third.error_message(), HasSubstr("--max-streams-per-client"));
  EXPECT_THAT(third.error_message(), HasSubstr("already has 2 frame calls open on camera cam0"));
  // Another connection still gets its streams.
  auto other = OtherClientStub(*server);
  OpenStreams polite;
  EXPECT_TRUE(polite.Open(*other).ok());
  EXPECT_TRUE(polite.Open(*other).ok());
}

TEST(CameraServiceStreams, GrabFrameStillWorksWhileStreamsFillTheCamera) {
  auto server = TestServer::Start({CameraUris()[0]},
                                  {.max_streams_per_camera = 2, .max_streams_per_client = 2});
  ASSERT_NE(server, nullptr);
  OpenStreams full;
  ASSERT_TRUE(full.Open(*server->stub).ok());
  ASSERT_TRUE(full.Open(*server->stub).ok());
  auto other = OtherClientStub(*server);
  OpenStreams refused;
  EXPECT_EQ(refused.Open(*other).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  v1::GrabFrameRequest request;
  request.set_camera_id("cam0");
  v1::Frame frame;
  auto context = Context();
  const grpc::Status status = other->GrabFrame(context.get(), request, &frame);
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(frame.width(), 640);
}

TEST(CameraServiceStreams, AStreamWhoseClientTakesNoFrameEndsAfterTheIdleTimeout) {
  auto clock = std::make_shared<drivers::ManualClock>();
  auto server = TestServer::Start(
      {CameraUris()[0]},
      {.max_streams_per_client = 1, .stream_idle_timeout = absl::Seconds(30), .clock = clock});
  ASSERT_NE(server, nullptr);
  const drivers::Grabber& grabber = *server->cameras->cameras()[0]->grabber;
  // A client that reads one frame and then nothing: its small window fills
  // and irisd's Write blocks.
  auto stalled = SmallWindowStub(*server);
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto context = Context(60);
  auto reader = stalled->StreamFrames(context.get(), request);
  v1::Frame frame;
  ASSERT_TRUE(reader->Read(&frame));
  // Real time passing does not end it: only the service's clock counts.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(grabber.SubscriberCount(), 1u);
  // Once its Write has blocked for 30 s on the clock, the stream ends and
  // frees its slot.
  EXPECT_TRUE(test_support::Eventually([&] {
    clock->Advance(absl::Seconds(31));
    return grabber.SubscriberCount() == 0;
  }));
  while (reader->Read(&frame)) {
  }
  // A client that reads nothing cannot be sent a status: the call is reset.
  const grpc::Status status = reader->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::CANCELLED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("server side"));
  // The same client may open a stream again (its one slot is free).
  OpenStreams again;
  EXPECT_TRUE(again.Open(*stalled).ok());
}

TEST(CameraServiceStreams, ShuttingDownEndsOpenStreamsAtOnceAsUnavailable) {
  auto server = TestServer::Start({CameraUris()[0]});
  ASSERT_NE(server, nullptr);
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  // The call's deadline is half the grace: a stream that lasted until the
  // shutdown deadline ends DEADLINE_EXCEEDED instead.
  constexpr double kGraceS = 30;
  auto context = Context(kGraceS / 2);
  auto reader = server->stub->StreamFrames(context.get(), request);
  v1::Frame frame;
  ASSERT_TRUE(reader->Read(&frame));
  std::thread stopper([&] { server->server->Shutdown(absl::Seconds(kGraceS)); });
  while (reader->Read(&frame)) {
  }
  const grpc::Status status = reader->Finish();
  stopper.join();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("shutting down"));
}

// Moves `clock` on by `step` every millisecond while it lives: a grabber
// whose Grab waits on that clock then sees it time out, and can stop.
class KeepMoving {
 public:
  KeepMoving(drivers::ManualClock& clock, absl::Duration step)
      : thread_([this, &clock, step] {
          while (!done_) {
            clock.Advance(step);
            std::this_thread::sleep_for(std::chrono::milliseconds(1));
          }
        }) {}
  ~KeepMoving() {
    done_ = true;
    thread_.join();
  }

 private:
  std::atomic<bool> done_{false};
  std::thread thread_;
};

// Frames a 10 fps camera captured while the client paused for 1.5 s that
// still reach it afterwards: those the stream held, plus what gRPC had in
// flight. The camera runs on the test's own clock, moved one frame at a time
// through the pause and then held, so the frames of the pause are told from
// later ones by their sequence numbers, however slow the machine.
int FramesHeldThroughAPause(int stream_queue_frames) {
  constexpr uint64_t kPauseFrames = 15;
  auto clock = std::make_shared<drivers::ManualClock>();
  drivers::CameraRegistry registry;
  registry.Add(sim::MakeSimBackend({.clock = clock}));
  std::optional<KeepMoving> keep_moving;  // while the server stops
  const std::string uri =
      fmt::format("sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=10&{}", kStill);
  auto server =
      TestServer::Start({uri}, {.stream_queue_frames = stream_queue_frames}, nullptr, &registry);
  if (server == nullptr) return -1;
  const drivers::Grabber& grabber = *server->cameras->cameras()[0]->grabber;
  // A small receive window, so that gRPC itself holds little: what arrives
  // is then the stream's queue.
  auto stub = SmallWindowStub(*server);
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto context = Context();
  auto reader = stub->StreamFrames(context.get(), request);
  // The stream's first frame: the next the camera sends once the stream is
  // subscribed (frame 0 may have come before or after).
  EXPECT_TRUE(test_support::Eventually(
      [&] { return grabber.SubscriberCount() == 1 && clock->Sleepers() == 1; }));
  const uint64_t first = grabber.Stats().frames_grabbed;  // no gaps: the next sequence number
  clock->Advance(absl::Milliseconds(100));
  v1::Frame frame;
  while (reader->Read(&frame) && frame.sequence() < first) {
  }
  EXPECT_EQ(frame.sequence(), first);
  // The pause: the camera sends 15 frames, each once the grabber has
  // published the one before and waits on the clock again.
  for (uint64_t n = 1; n <= kPauseFrames; ++n) {
    EXPECT_TRUE(test_support::Eventually([&] {
      return grabber.Stats().frames_grabbed == first + n && clock->Sleepers() == 1;
    })) << "frame "
        << first + n - 1;
    clock->Advance(absl::Milliseconds(100));
  }
  EXPECT_TRUE(test_support::Eventually([&] {
    return grabber.Stats().frames_grabbed == first + kPauseFrames + 1 && clock->Sleepers() == 1;
  }));
  // The newest frame is never dropped, so the last of the pause comes last.
  int held = 0;
  while (reader->Read(&frame)) {
    ++held;
    if (frame.sequence() >= first + kPauseFrames) break;
  }
  EXPECT_EQ(frame.sequence(), first + kPauseFrames);
  context->TryCancel();
  reader->Finish();
  keep_moving.emplace(*clock, absl::Milliseconds(100));
  return held;
}

// GrabFrame's timeout runs on the service's clock (the monotonic one in
// irisd), not on the wall clock: setting the wall clock back or forward
// neither holds the call nor ends it early.
TEST(CameraServiceStreams, GrabFrameTimesOutOnTheServiceClockNotTheWallClock) {
  // A camera on a clock that stands still sends no frame.
  auto camera_clock = std::make_shared<drivers::ManualClock>();
  drivers::CameraRegistry registry;
  registry.Add(sim::MakeSimBackend({.clock = camera_clock}));
  auto service_clock = std::make_shared<drivers::ManualClock>();
  std::optional<KeepMoving> keep_moving;  // while the server stops
  auto server = TestServer::Start(
      {fmt::format("sim:checkerboard?width=320&height=240&fx=250&fy=250&fps=10&{}", kStill)},
      {.clock = service_clock}, nullptr, &registry);
  ASSERT_NE(server, nullptr);
  // Its first frame comes at once; then it waits on its clock for the next.
  const drivers::Grabber& grabber = *server->cameras->cameras()[0]->grabber;
  ASSERT_TRUE(test_support::Eventually(
      [&] { return grabber.Stats().frames_grabbed == 1 && camera_clock->Sleepers() == 1; }));
  v1::GrabFrameRequest request;
  request.set_camera_id("cam0");
  request.set_timeout_s(1);
  std::atomic<bool> done{false};
  grpc::Status status;
  std::thread grab([&] {
    v1::Frame frame;
    auto context = Context(60);
    status = server->stub->GrabFrame(context.get(), request, &frame);
    done = true;
  });
  // Two seconds of real time, none on the service clock: still waiting.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_FALSE(done);
  service_clock->Advance(absl::Seconds(2));
  EXPECT_TRUE(test_support::Eventually([&] { return done.load(); }));
  grab.join();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  keep_moving.emplace(*camera_clock, absl::Milliseconds(100));
}

TEST(CameraServiceStreams, AStreamHoldsAsManyFramesAsItsQueueAllows) {
  const int newest_only = FramesHeldThroughAPause(1);
  const int eight = FramesHeldThroughAPause(8);
  std::cout << fmt::format(
      "after a 1.5 s pause: {} frame(s) held with a 1-frame queue, {} "
      "with an 8-frame queue\n",
      newest_only, eight);
  EXPECT_LE(newest_only, 3);
  EXPECT_GE(eight, 8);
  EXPECT_LE(eight, 10);
}

TEST(CameraServiceStreams, AStreamWhoseCameraStopsForGoodEndsUnavailable) {
  auto server = TestServer::Start({CameraUris()[0]});
  ASSERT_NE(server, nullptr);
  v1::StreamFramesRequest request;
  request.set_camera_id("cam0");
  auto context = Context();
  auto reader = server->stub->StreamFrames(context.get(), request);
  v1::Frame frame;
  ASSERT_TRUE(reader->Read(&frame));
  server->cameras->cameras()[0]->grabber->Stop();  // as when irisd shuts down
  while (reader->Read(&frame)) {
  }
  const grpc::Status status = reader->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(status.error_message(), HasSubstr("the frames of camera cam0 ended"));
}

}  // namespace
}  // namespace iris::service
