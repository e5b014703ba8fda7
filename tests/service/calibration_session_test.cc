// Calibration sessions on the simulator's frames, without a server: what
// auto capture takes and rejects (and why), solving against the truth,
// uploads, and the commit to the store.
#include "iris/session/calibration_session.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "hostile_images.h"
#include "iris/drivers/camera_uri.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::session {
namespace {

namespace fs = std::filesystem;

struct Sim {
  sim::SimScene scene;
  std::unique_ptr<sim::Renderer> renderer;

  drivers::Frame Render(uint64_t sequence) const {
    return renderer->Render(sequence, sim::Exposure{});
  }
};

Sim MakeSim(const std::string& uri) {
  auto parsed = drivers::ParseCameraUri(uri);
  EXPECT_TRUE(parsed.ok()) << parsed.status();
  auto scene = sim::SceneFromUri(*parsed);
  EXPECT_TRUE(scene.ok()) << scene.status();
  auto renderer = sim::Renderer::Create(*scene);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  return {*scene, std::move(*renderer)};
}

// The first frame of `sim`, encoded by OpenCV as `extension` (".png",
// ".jpg"); empty if it could not be.
std::vector<uint8_t> EncodedFirstFrame(const Sim& sim, const std::string& extension) {
  const drivers::Frame frame = sim.Render(0);
  const cv::Mat mat(frame.height, frame.width, CV_8UC1, const_cast<uint8_t*>(frame.data.get()),
                    size_t(frame.stride));
  std::vector<uint8_t> encoded;
  if (!cv::imencode(extension, mat, encoded)) encoded.clear();
  return encoded;
}

SessionOptions OptionsFor(const Sim& sim, int target_views = 15) {
  SessionOptions options;
  options.target = sim.scene.target;
  options.target_views = target_views;
  options.serial = "SIM-TEST";
  options.camera_id = "cam0";
  return options;
}

constexpr char kHeld[] =
    "sim:checkerboard?width=640&height=480&fx=500&fy=500&hold=3&blur=0.5&noise=1&seed=11";

TEST(CalibrationSession, AutoCaptureTakesStillNewViewsAndSaysWhyItRejectsOthers) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok()) << session.status();

  // hold=3: frames 0, 1, 2 show one pose, 3, 4, 5 the next.
  auto first = (*session)->OfferFrame(sim.Render(0));
  ASSERT_TRUE(first.has_value());
  EXPECT_FALSE(first->accepted);
  EXPECT_EQ(first->code, "moving") << first->message;  // nothing to compare with yet
  EXPECT_EQ(first->corners, 54);

  auto still = (*session)->OfferFrame(sim.Render(1));
  ASSERT_TRUE(still.has_value());
  EXPECT_TRUE(still->accepted) << still->code << ": " << still->message;
  EXPECT_EQ(still->name, "view 1");

  auto again = (*session)->OfferFrame(sim.Render(2));
  ASSERT_TRUE(again.has_value());
  EXPECT_FALSE(again->accepted);
  EXPECT_EQ(again->code, "duplicate") << again->message;
  EXPECT_NE(again->message.find("view 1"), std::string::npos) << again->message;

  auto moved = (*session)->OfferFrame(sim.Render(3));
  ASSERT_TRUE(moved.has_value());
  EXPECT_FALSE(moved->accepted);
  EXPECT_EQ(moved->code, "moving") << moved->message;
  EXPECT_NE(moved->message.find("px since the last frame"), std::string::npos) << moved->message;

  auto next = (*session)->OfferFrame(sim.Render(4));
  ASSERT_TRUE(next.has_value());
  EXPECT_TRUE(next->accepted) << next->code << ": " << next->message;

  const SessionProgress progress = (*session)->Progress();
  EXPECT_EQ(progress.views_accepted, 2);
  EXPECT_EQ(progress.views_rejected, 3);
  EXPECT_EQ(progress.rejections.at("moving"), 2);
  EXPECT_EQ(progress.rejections.at("duplicate"), 1);
  EXPECT_EQ(progress.width, 640);
  EXPECT_EQ(progress.height, 480);
  EXPECT_FALSE(progress.enough_views);
  EXPECT_EQ(progress.tilt_deg.size(), 2u);
  EXPECT_GT(progress.coverage.covered_fraction, 0.1);
  int corners = 0;
  for (int count : progress.coverage.counts) corners += count;
  EXPECT_EQ(corners, 2 * 54);
}

// A frame as the camera feed hands it on: arrived at its device time (the
// session's clock is the frames' host timestamps).
drivers::Frame ArrivedAtDeviceTime(drivers::Frame frame) {
  frame.host_timestamp_ns = frame.device_timestamp_ns;
  return frame;
}

// The board jumping to a new pose every frame (a person waving it): every
// frame is rejected as moving, and after a few seconds the progress says
// so, with what to do, rather than nothing.
TEST(CalibrationSession, SaysWhatToDoWhenEveryFrameIsRejected) {
  const Sim sim = MakeSim(
      "sim:checkerboard?width=640&height=480&fx=500&fy=500&motion=jump&blur=0.5&noise=1&seed=3");
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok()) << session.status();
  const int frames = int(std::ceil(kHintAfterSeconds * sim.scene.fps)) + 2;
  for (int sequence = 0; sequence < frames; ++sequence) {
    (*session)->OfferFrame(ArrivedAtDeviceTime(sim.Render(uint64_t(sequence))));
    const SessionProgress progress = (*session)->Progress();
    EXPECT_EQ(progress.views_rejected, sequence + 1);
    EXPECT_EQ(progress.rejections_since_view.at("moving"), sequence + 1);
    EXPECT_NEAR(progress.seconds_without_view, sequence / sim.scene.fps, 1e-6);
    if (progress.seconds_without_view < kHintAfterSeconds) {
      EXPECT_EQ(progress.hint, "") << "frame " << sequence;
    }
  }
  const SessionProgress progress = (*session)->Progress();
  EXPECT_EQ(progress.views_accepted, 0);
  EXPECT_EQ(progress.hint, "every frame moving: hold the board still for half a second");
}

TEST(CalibrationSession, HintNamesTheCommonestRejection) {
  EXPECT_EQ(HintFor({}), "");
  EXPECT_EQ(HintFor({{"not_found", 7}, {"moving", 2}}),
            "board not found in most frames: is it in view and in focus? (a checkerboard needs "
            "every inner corner inside the image)");
  EXPECT_EQ(HintFor({{"blurred", 4}}),
            "every frame blurred: more light or a shorter exposure, or focus");
  EXPECT_NE(HintFor({{"duplicate", 5}, {"moving", 1}}).find("move the board to a new place"),
            std::string::npos);
}

// The default simulated camera moves the board as a hand does: from pose to
// pose, pausing at each. Auto capture takes 15 views from it within a minute
// of the camera's time, offered as a live feed keeps up with it (every
// third frame of 30 fps: detection takes a while), and after each accepted
// view the count of rejections since restarts.
TEST(CalibrationSession, DefaultSimulatedCameraGivesFifteenViewsWithinAMinute) {
  const Sim sim = MakeSim("sim:checkerboard");
  ASSERT_EQ(sim.scene.motion, sim::SimScene::Motion::kSmooth);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok()) << session.status();
  const uint64_t minute = uint64_t(60 * sim.scene.fps);
  uint64_t sequence = 0;
  int accepted = 0;
  for (; sequence < minute && accepted < 15; sequence += 3) {
    const auto event = (*session)->OfferFrame(ArrivedAtDeviceTime(sim.Render(sequence)));
    ASSERT_TRUE(event.has_value());
    if (event->accepted) {
      ++accepted;
      EXPECT_TRUE((*session)->Progress().rejections_since_view.empty());
    }
  }
  const SessionProgress progress = (*session)->Progress();
  EXPECT_EQ(progress.views_accepted, 15)
      << "after " << sequence / sim.scene.fps << " s; rejections: moving "
      << progress.rejections.count("moving") << ", " << progress.views_rejected << " in all";
  EXPECT_TRUE(progress.enough_views);
  std::cout << fmt::format("15 views after {:.1f} s of camera time; {} frames rejected ({})\n",
                           double(sequence) / sim.scene.fps, progress.views_rejected, [&] {
                             std::string text;
                             for (const auto& [code, count] : progress.rejections)
                               text += fmt::format("{} {} ", code, count);
                             return text;
                           }());
  // A session that stops at 15 views solves to the truth.
  const auto solved = (*session)->Solve();
  ASSERT_TRUE(solved.ok()) << solved.status();
  EXPECT_NEAR(solved->result.camera.params[0], sim.scene.camera.params[0], 2.0);
}

TEST(CalibrationSession, RejectsFramesWithoutTheTargetOrOfAnotherSize) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  std::vector<uint8_t> grey(640 * 480, 100);
  auto blank = drivers::Frame::FromBytes(640, 480, drivers::PixelFormat::kMono8, grey);
  ASSERT_TRUE(blank.ok());
  auto event = (*session)->OfferFrame(*blank);
  ASSERT_TRUE(event.has_value());
  EXPECT_EQ(event->code, "not_found");

  const Sim large =
      MakeSim("sim:checkerboard?motion=jump&width=800&height=600&fx=600&fy=600&seed=2");
  auto wrong = (*session)->OfferFrame(large.Render(0));
  ASSERT_TRUE(wrong.has_value());
  EXPECT_EQ(wrong->code, "wrong_size") << wrong->message;
  EXPECT_NE(wrong->message.find("800x600"), std::string::npos);
}

TEST(CalibrationSession, RejectsBlurredViews) {
  const Sim sim = MakeSim(
      "sim:checkerboard?width=640&height=480&fx=500&fy=500&hold=3&blur=2.5&noise=1&seed=11");
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  std::map<std::string, int> codes;
  for (uint64_t sequence = 0; sequence < 12; ++sequence) {
    auto event = (*session)->OfferFrame(sim.Render(sequence));
    ASSERT_TRUE(event.has_value());
    ++codes[event->code];
  }
  EXPECT_EQ(codes["accepted"], 0);
  EXPECT_GT(codes["blurred"], 0);
}

TEST(CalibrationSession, SolveRecoversTheSimulatorsLensFromFifteenViews) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim, 15));
  ASSERT_TRUE(session.ok());
  const auto start = std::chrono::steady_clock::now();
  uint64_t sequence = 0;
  for (; sequence < 300 && !(*session)->Progress().enough_views; ++sequence) {
    (*session)->OfferFrame(sim.Render(sequence));
  }
  const double collect_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const SessionProgress progress = (*session)->Progress();
  ASSERT_TRUE(progress.enough_views) << progress.views_accepted << " views in " << sequence;
  // Once target_views are in, auto capture stops.
  EXPECT_FALSE((*session)->OfferFrame(sim.Render(sequence)).has_value());

  auto solved = (*session)->Solve();
  ASSERT_TRUE(solved.ok()) << solved.status();
  const auto truth = sim.scene.camera.Params();
  const auto params = solved->result.camera.Params();
  EXPECT_NEAR(params[0], truth[0], 0.005 * truth[0]);
  EXPECT_NEAR(params[1], truth[1], 0.005 * truth[1]);
  EXPECT_NEAR(params[2], truth[2], 2.0);
  EXPECT_NEAR(params[3], truth[3], 2.0);
  EXPECT_LT(solved->result.rms_px, 0.3);
  EXPECT_EQ(solved->result.views.size(), 15u);
  ASSERT_EQ(solved->result.param_std.size(), params.size());
  EXPECT_LT(solved->result.param_std[0], 0.005 * truth[0]);
  EXPECT_EQ((*session)->Progress().state, SessionState::kSolved);
  std::cout << fmt::format(
      "15 views from {} frames in {:.2f} s; fx {:.2f} (truth {:.2f}, {:+.3f}%), fy {:.2f} "
      "(truth {:.2f}), cx {:.2f} (truth {:.2f}), cy {:.2f} (truth {:.2f}), rms {:.3f} px, "
      "solved in {:.2f} s\n",
      sequence, collect_s, params[0], truth[0], 100 * (params[0] / truth[0] - 1), params[1],
      truth[1], params[2], truth[2], params[3], truth[3], solved->result.rms_px,
      solved->result.solve_seconds);
}

// OpenCV's tutorial board (sim:charuco), near enough to the camera that its
// 6x6-bit markers are decodable at 640x480.
TEST(CalibrationSession, AcceptsCharucoViewsAndRecoversTheLens) {
  const Sim sim = MakeSim(
      "sim:charuco?width=640&height=480&fx=500&fy=500&hold=3&blur=0.5&noise=1&seed=11"
      "&min_distance=0.3&max_distance=0.45");
  auto session = CalibrationSession::Create(OptionsFor(sim, 10));
  ASSERT_TRUE(session.ok()) << session.status();
  std::map<std::string, int> codes;
  uint64_t sequence = 0;
  for (; sequence < 300 && !(*session)->Progress().enough_views; ++sequence) {
    const auto event = (*session)->OfferFrame(sim.Render(sequence));
    if (event) ++codes[event->code];
  }
  const SessionProgress progress = (*session)->Progress();
  ASSERT_TRUE(progress.enough_views) << progress.views_accepted << " views in " << sequence;
  EXPECT_EQ(codes["not_found"], 0);
  auto solved = (*session)->Solve();
  ASSERT_TRUE(solved.ok()) << solved.status();
  const auto truth = sim.scene.camera.Params();
  const auto params = solved->result.camera.Params();
  EXPECT_NEAR(params[0], truth[0], 0.01 * truth[0]);
  EXPECT_NEAR(params[1], truth[1], 0.01 * truth[1]);
  EXPECT_NEAR(params[2], truth[2], 3.0);
  EXPECT_NEAR(params[3], truth[3], 3.0);
  EXPECT_LT(solved->result.rms_px, 0.3);
  EXPECT_EQ(solved->result.views.size(), 10u);
  std::cout << fmt::format(
      "charuco: 10 views from {} frames; fx {:.2f} (truth {:.2f}), fy {:.2f}, cx {:.2f} (truth "
      "{:.2f}), cy {:.2f} (truth {:.2f}), rms {:.3f} px\n",
      sequence, params[0], truth[0], params[1], params[2], truth[2], params[3], truth[3],
      solved->result.rms_px);
}

TEST(CalibrationSession, SolveAndCommitNeedTheirPreconditions) {
  const Sim sim = MakeSim(kHeld);
  SessionOptions options = OptionsFor(sim, 3);
  auto session = CalibrationSession::Create(options);
  ASSERT_TRUE(session.ok());
  char pattern[] = "/tmp/iris_session_test_XXXXXX";
  const std::string dir = mkdtemp(pattern);
  auto store = store::CalibrationStore::Open(dir);
  ASSERT_TRUE(store.ok());

  auto early = (*session)->Solve();
  EXPECT_EQ(early.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(std::string(early.status().message()).find("at least 3"), std::string::npos)
      << early.status();
  EXPECT_NE(std::string(early.status().message()).find("0 accepted"), std::string::npos)
      << early.status();
  EXPECT_EQ((*session)->Commit(store->get()).status().code(),
            absl::StatusCode::kFailedPrecondition);

  for (uint64_t sequence = 0; sequence < 100 && !(*session)->Progress().enough_views; ++sequence) {
    (*session)->OfferFrame(sim.Render(sequence));
  }
  ASSERT_TRUE((*session)->Solve().ok());
  auto stored = (*session)->Commit(store->get());
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->version, 1);
  EXPECT_EQ(stored->key, (store::CalibrationKey{"SIM-TEST", 640, 480}));
  EXPECT_EQ(stored->camera_id, "cam0");
  EXPECT_EQ((*session)->Progress().state, SessionState::kCommitted);
  // The same result twice would be a second version of nothing new.
  EXPECT_EQ((*session)->Commit(store->get()).status().code(),
            absl::StatusCode::kFailedPrecondition);
  (*session)->Close();
  EXPECT_EQ((*session)->Solve().status().code(), absl::StatusCode::kFailedPrecondition);
  fs::remove_all(dir);
}

TEST(CalibrationSession, ManualSessionsCaptureOnlyOnRequest) {
  const Sim sim = MakeSim(kHeld);
  SessionOptions options = OptionsFor(sim);
  options.auto_capture = false;
  auto session = CalibrationSession::Create(options);
  ASSERT_TRUE(session.ok());
  EXPECT_FALSE((*session)->OfferFrame(sim.Render(0)).has_value());
  auto event = (*session)->CaptureFrame(sim.Render(0));
  ASSERT_TRUE(event.ok()) << event.status();
  EXPECT_TRUE(event->accepted) << event->message;
  EXPECT_EQ((*session)->Progress().views_accepted, 1);
}

TEST(CalibrationSession, UploadedImagesAreDecodedAndChecked) {
  const Sim sim = MakeSim(kHeld);
  SessionOptions options = OptionsFor(sim);
  options.width = 0;  // from the first image
  auto session = CalibrationSession::Create(options);
  ASSERT_TRUE(session.ok());

  const std::vector<uint8_t> png = EncodedFirstFrame(sim, ".png");
  ASSERT_FALSE(png.empty());
  auto added = (*session)->AddEncodedImage(png, "board.png");
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_TRUE(added->accepted) << added->message;
  EXPECT_EQ(added->name, "board.png");

  std::vector<uint8_t> corrupt(png.begin(), png.begin() + 200);
  EXPECT_EQ((*session)->AddEncodedImage(corrupt, "cut.png").status().code(),
            absl::StatusCode::kInvalidArgument);
  const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
  EXPECT_EQ((*session)->AddEncodedImage(text, "hello.txt").status().code(),
            absl::StatusCode::kInvalidArgument);
  // A small file that declares 60000 x 60000 pixels is refused before
  // decoding: not the size this session took from its first image (without
  // one, ResourceExhausted: see below).
  const std::vector<uint8_t> bomb = iris::testing::PngDeclaring(png, 60000, 60000);
  auto refused = (*session)->AddEncodedImage(bomb, "bomb.png");
  ASSERT_TRUE(refused.ok()) << refused.status();
  EXPECT_EQ(refused->code, "wrong_size");

  cv::Mat small;
  cv::resize(cv::imdecode(png, cv::IMREAD_GRAYSCALE), small, cv::Size(320, 240));
  std::vector<uint8_t> small_png;
  ASSERT_TRUE(cv::imencode(".png", small, small_png));
  auto wrong = (*session)->AddEncodedImage(small_png, "small.png");
  ASSERT_TRUE(wrong.ok());
  EXPECT_EQ(wrong->code, "wrong_size");
}

// The hostile uploads: each is refused within a second and without the
// memory its declared size would take.
constexpr double kFastSeconds = 2;
constexpr double kBoundedMiB = 64;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

void Say(const char* what, double seconds, double grown_mib) {
  std::cout << fmt::format("{}: {:.3f} s, peak resident memory +{:.1f} MiB\n", what, seconds,
                           grown_mib);
}

TEST(CalibrationSession, RefusesAJpegWhoseFakeSofHidesBehindATemMarkerBeforeDecoding) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  std::vector<uint8_t> hostile;
  {
    // 102.4 MP, over any limit, in 1.3 MB; a marker walker sees 100 x 100.
    std::vector<uint8_t> real;
    ASSERT_TRUE(cv::imencode(".jpg", cv::Mat::zeros(10000, 10240, CV_8UC1), real));
    hostile = iris::testing::JpegWithHiddenSof(real);
  }
  ASSERT_LT(hostile.size(), 2'000'000u);
  absl::StatusOr<ViewEvent> added;
  const auto start = std::chrono::steady_clock::now();
  const double grown_mib = iris::testing::PeakRssGrowthMiB(
      [&] { added = (*session)->AddEncodedImage(hostile, "tem.jpg"); });
  EXPECT_EQ(added.status().code(), absl::StatusCode::kResourceExhausted) << added.status();
  EXPECT_NE(added.status().message().find("10240x10000"), std::string_view::npos) << added.status();
  const double seconds = SecondsSince(start);
  Say("TEM-hidden JPEG (102.4 MP)", seconds, grown_mib);
  EXPECT_LT(seconds, kFastSeconds);
  EXPECT_LT(grown_mib, kBoundedMiB);
}

TEST(CalibrationSession, RefusesAPngOfZerosDeclaringAHugeSizeFastWithBoundedMemory) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  // 100 MP of zeros in ~100 KB: within the old 100 MP limit.
  const std::vector<uint8_t> zeros = iris::testing::PngOfZeros(10000, 10000);
  absl::StatusOr<ViewEvent> added;
  const auto start = std::chrono::steady_clock::now();
  const double grown_mib = iris::testing::PeakRssGrowthMiB(
      [&] { added = (*session)->AddEncodedImage(zeros, "zeros.png"); });
  EXPECT_EQ(added.status().code(), absl::StatusCode::kResourceExhausted) << added.status();
  const double seconds = SecondsSince(start);
  Say("PNG of zeros (100 MP)", seconds, grown_mib);
  EXPECT_LT(seconds, kFastSeconds);
  EXPECT_LT(grown_mib, kBoundedMiB);

  // 0xFFFFFFFF x 0xFFFFFFFF is beyond PNG's range: libpng says so.
  std::vector<uint8_t> small;
  ASSERT_TRUE(cv::imencode(".png", cv::Mat::zeros(16, 16, CV_8UC1), small));
  added = (*session)->AddEncodedImage(iris::testing::PngDeclaring(small, 0xFFFFFFFF, 0xFFFFFFFF),
                                      "max.png");
  EXPECT_EQ(added.status().code(), absl::StatusCode::kInvalidArgument) << added.status();
  EXPECT_NE(added.status().message().find("out of range"), std::string_view::npos)
      << added.status();
  EXPECT_EQ((*session)->Progress().views_rejected, 0);  // none of them was a view
}

TEST(CalibrationSession, RefusesATruncatedJpegAsInvalidArgument) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  const std::vector<uint8_t> jpeg = EncodedFirstFrame(sim, ".jpg");
  ASSERT_FALSE(jpeg.empty());
  ASSERT_TRUE((*session)->AddEncodedImage(jpeg, "whole.jpg").ok());
  const std::vector<uint8_t> cut(jpeg.begin(), jpeg.begin() + jpeg.size() * 3 / 10);
  absl::StatusOr<ViewEvent> added = (*session)->AddEncodedImage(cut, "cut.jpg");
  EXPECT_EQ(added.status().code(), absl::StatusCode::kInvalidArgument) << added.status();
  EXPECT_NE(added.status().message().find("cut.jpg"), std::string_view::npos) << added.status();
  EXPECT_NE(added.status().message().find("Premature end of JPEG file"), std::string_view::npos)
      << added.status();
}

TEST(CalibrationSession, RejectsAnUploadOfAnotherSizeWithoutDecodingIt) {
  const Sim sim = MakeSim(kHeld);
  SessionOptions options = OptionsFor(sim);
  options.width = 640;
  options.height = 480;
  auto session = CalibrationSession::Create(options);
  ASSERT_TRUE(session.ok());
  // 49 MP: under the pixel cap, but not this session's size.
  const std::vector<uint8_t> zeros = iris::testing::PngOfZeros(7000, 7000);
  absl::StatusOr<ViewEvent> added;
  const auto start = std::chrono::steady_clock::now();
  const double grown_mib = iris::testing::PeakRssGrowthMiB(
      [&] { added = (*session)->AddEncodedImage(zeros, "big.png"); });
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_EQ(added->code, "wrong_size");
  EXPECT_NE(added->message.find("7000x7000"), std::string::npos) << added->message;
  const double seconds = SecondsSince(start);
  Say("another size (49 MP)", seconds, grown_mib);
  EXPECT_LT(seconds, kFastSeconds);
  EXPECT_LT(grown_mib, kBoundedMiB);
  EXPECT_EQ((*session)->Progress().rejections.at("wrong_size"), 1);
}

TEST(CalibrationSession, UploadsStopWhenCancelledAndRespectTheSharedMemoryBudget) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  const std::vector<uint8_t> png = EncodedFirstFrame(sim, ".png");
  ASSERT_FALSE(png.empty());

  int polls = 0;
  UploadLimits cancelled{.cancelled = [&] { return ++polls > 2; }};
  absl::StatusOr<ViewEvent> added = (*session)->AddEncodedImage(png, "gone.png", cancelled);
  EXPECT_EQ(added.status().code(), absl::StatusCode::kCancelled) << added.status();
  EXPECT_EQ(polls, 3);  // stopped at the first poll that said so
  EXPECT_EQ((*session)->Progress().views_accepted + (*session)->Progress().views_rejected, 0);

  const cv::Mat decoded = cv::imdecode(png, cv::IMREAD_GRAYSCALE);
  const int64_t needs =
      int64_t(decoded.cols) * decoded.rows * CalibrationSession::kWorkingBytesPerPixel;
  image::MemoryBudget budget(needs + needs / 2);
  // Another upload holds a third of the budget: this one does not fit.
  absl::StatusOr<image::MemoryBudget::Lease> other = budget.Reserve(needs / 2 + 1);
  ASSERT_TRUE(other.ok());
  const UploadLimits shared{.budget = &budget};
  added = (*session)->AddEncodedImage(png, "busy.png", shared);
  EXPECT_EQ(added.status().code(), absl::StatusCode::kResourceExhausted) << added.status();
  *other = image::MemoryBudget::Lease();  // the other upload ends
  added = (*session)->AddEncodedImage(png, "board.png", shared);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_TRUE(added->accepted) << added->message;
  EXPECT_EQ(budget.in_use(), 0);  // given back when the call ends
  // A cap on pixels applies while the session has no size (here it has).
  EXPECT_EQ((*session)->AddEncodedImage(png, "again.png", {.max_pixels = 1000}).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(CalibrationSession, RefusesMalformedTargets) {
  SessionOptions options;
  options.target = geometry::TargetSpec{geometry::CheckerboardSpec{1, 6, 0.03, 0.03}};
  EXPECT_EQ(CalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.target = geometry::TargetSpec{geometry::CheckerboardSpec{9, 6, 0.03, -1}};
  EXPECT_EQ(CalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Absurd sizes are refused before anything is sized by them.
  for (const geometry::TargetSpec& absurd :
       {geometry::TargetSpec{geometry::CheckerboardSpec{100000, 6, 0.03, 0.03}},
        geometry::TargetSpec{geometry::CheckerboardSpec{2147483647, 2147483647, 0.03, 0.03}},
        geometry::TargetSpec{
            geometry::CheckerboardSpec{9, 6, std::numeric_limits<double>::infinity(), 0.03}},
        geometry::TargetSpec{geometry::AprilGridSpec{2147483647, 2147483647, 0.04, 0.3, 2}}}) {
    options.target = absurd;
    EXPECT_EQ(CalibrationSession::Create(options).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
  options.target = geometry::TargetSpec{geometry::CharucoSpec{
      .squares_x = 5, .squares_y = 7, .square_size_m = 0.04, .marker_size_m = 0.04}};
  const absl::Status charuco = CalibrationSession::Create(options).status();
  EXPECT_EQ(charuco.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(charuco.message().find("markerSizeMeters"), std::string::npos) << charuco;
}

TEST(CalibrationSession, WatchersWakeOnChangesAndOnClose) {
  const Sim sim = MakeSim(kHeld);
  auto session = CalibrationSession::Create(OptionsFor(sim));
  ASSERT_TRUE(session.ok());
  const uint64_t start = (*session)->Progress().revision;
  std::thread closer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    (*session)->Close();
  });
  // No time limit of its own: a watcher that Close did not wake fails by the
  // test's timeout.
  const SessionProgress progress = (*session)->WaitForChange(start, absl::Hours(1));
  closer.join();
  EXPECT_EQ(progress.state, SessionState::kClosed);
  EXPECT_GT(progress.revision, start);
  EXPECT_FALSE((*session)->OfferFrame(sim.Render(0)).has_value());
}

}  // namespace
}  // namespace iris::session
