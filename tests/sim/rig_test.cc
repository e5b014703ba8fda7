// A rig of simulated cameras against its known truth: the extrinsics it was
// given, one board pose in the rig frame per instant, each camera's own lens;
// and against OpenCV, which knows nothing of the simulator.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <memory>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/clock.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"
#include "iris/sim/sim_camera.h"
#include "test_support.h"

namespace iris::sim {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

// Small images keep the renders quick where the size does not matter.
constexpr const char* kSmallLens = "width=320&height=240&fx=225&fy=225";

absl::StatusOr<SimRig> Rig(const std::string& uri_text) {
  auto uri = drivers::ParseCameraUri(uri_text);
  if (!uri.ok()) return uri.status();
  return RigFromUri(*uri);
}

SimRig RigOrDie(const std::string& uri_text) {
  auto rig = Rig(uri_text);
  EXPECT_TRUE(rig.ok()) << uri_text << ": " << rig.status();
  return rig.ok() ? *std::move(rig) : SimRig{};
}

SimScene SceneOrDie(const std::string& uri_text) {
  auto uri = drivers::ParseCameraUri(uri_text);
  EXPECT_TRUE(uri.ok()) << uri.status();
  auto scene = SceneFromUri(*uri);
  EXPECT_TRUE(scene.ok()) << uri_text << ": " << scene.status();
  return scene.ok() ? *std::move(scene) : SimScene{};
}

// The error of `uri_text`, which must be InvalidArgument.
std::string InvalidArgumentMessage(const std::string& uri_text) {
  auto rig = Rig(uri_text);
  EXPECT_FALSE(rig.ok()) << uri_text;
  if (rig.ok()) return "";
  EXPECT_EQ(rig.status().code(), absl::StatusCode::kInvalidArgument) << rig.status();
  return std::string(rig.status().message());
}

std::vector<uint8_t> Pixels(const drivers::Frame& frame) {
  return {frame.Bytes().begin(), frame.Bytes().end()};
}

std::vector<uint8_t> Render(const SimScene& scene, uint64_t sequence) {
  auto renderer = Renderer::Create(scene);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  if (!renderer.ok()) return {};
  return Pixels((*renderer)->Render(sequence, {scene.exposure_us, scene.gain_db}));
}

void ExpectNear(const geometry::Rigid3& a, const geometry::Rigid3& b, double tolerance) {
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(a.rotation[i], b.rotation[i], tolerance) << i;
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a.translation[i], b.translation[i], tolerance) << i;
}

TEST(RigFromUri, DefaultRigIsTwoCamerasSideBySideAtTheBaseline) {
  const SimRig rig = RigOrDie("sim:rig");
  ASSERT_EQ(rig.cameras.size(), 2u);
  ASSERT_EQ(rig.cam_from_rig.size(), 2u);
  const geometry::Rigid3 identity;
  EXPECT_EQ(rig.cam_from_rig[0].rotation, identity.rotation);
  EXPECT_EQ(rig.cam_from_rig[0].translation, identity.translation);
  EXPECT_EQ(rig.cam_from_rig[1].rotation, identity.rotation);
  EXPECT_EQ(rig.cam_from_rig[1].translation, (std::array<double, 3>{-0.12, 0, 0}));
  for (int i = 0; i < 2; ++i) {
    const SimScene& camera = rig.cameras[size_t(i)];
    ASSERT_TRUE(camera.rig.has_value());
    EXPECT_EQ(camera.rig->index, i);
    EXPECT_EQ(camera.rig->cam_from_rig.translation, rig.cam_from_rig[size_t(i)].translation);
    EXPECT_EQ(camera.camera.width, 1280);
    EXPECT_TRUE(camera.target.IsCheckerboard());
  }
}

TEST(RigFromUri, CameraIStandsAtIBaselinesAndToeInTurnsItTowardsCameraZero) {
  const SimRig rig = RigOrDie("sim:rig?cameras=4&baseline=0.2&toe_in_deg=10");
  ASSERT_EQ(rig.cameras.size(), 4u);
  const double toe_in = 10 * std::numbers::pi / 180;
  for (int i = 1; i < 4; ++i) {
    const geometry::Rigid3 rig_from_cam = rig.cam_from_rig[size_t(i)].Inverse();
    EXPECT_NEAR(rig_from_cam.translation[0], 0.2 * i, 1e-12);
    EXPECT_NEAR(rig_from_cam.translation[1], 0, 1e-12);
    EXPECT_NEAR(rig_from_cam.translation[2], 0, 1e-12);
    // The optical axis (camera z) in the rig frame swings towards -x.
    const auto& r = rig_from_cam.rotation;
    EXPECT_NEAR(r[2], -std::sin(toe_in), 1e-12);
    EXPECT_NEAR(r[5], 0, 1e-12);
    EXPECT_NEAR(r[8], std::cos(toe_in), 1e-12);
  }
}

TEST(RigFromUri, SceneFromUriGivesTheCameraTheUriNames) {
  const SimRig rig = RigOrDie("sim:rig?cameras=3&cam2.fx=700");
  const SimScene scene = SceneOrDie("sim:rig?cameras=3&cam2.fx=700&camera=2");
  ASSERT_TRUE(scene.rig.has_value());
  EXPECT_EQ(scene.rig->index, 2);
  EXPECT_EQ(scene.camera.params[0], 700);
  EXPECT_EQ(scene.rig->cam_from_rig.translation, rig.cam_from_rig[2].translation);
  EXPECT_FALSE(SceneOrDie("sim:checkerboard").rig.has_value());
  const SimRig single = RigOrDie("sim:checkerboard");
  ASSERT_EQ(single.cameras.size(), 1u);
  EXPECT_FALSE(single.cameras[0].rig.has_value());
}

TEST(SimRig, EveryCameraSeesTheSameBoardPoseInTheRigFrame) {
  for (const char* motion : {"smooth", "jump"}) {
    const SimRig rig =
        RigOrDie(std::string("sim:rig?cameras=3&toe_in_deg=8&cam2.model=kb4&motion=") + motion);
    for (uint64_t n = 0; n < 40; n += 3) {
      const geometry::Rigid3 cam0_from_board = CamFromBoardForFrame(rig.cameras[0], n);
      for (size_t i = 0; i < rig.cameras.size(); ++i) {
        const FrameTruth truth = TruthForFrame(rig.cameras[i], n);
        EXPECT_EQ(truth.sequence, n);
        ExpectNear(truth.cam_from_board, rig.cam_from_rig[i] * cam0_from_board, 1e-12);
      }
    }
  }
}

TEST(SimRig, TruthCornersOfCameraOneAreItsProjectionOfTheTarget) {
  const SimRig rig = RigOrDie(
      "sim:rig?baseline=0.12&toe_in_deg=-3&cam1.model=kb4&cam1.width=800&cam1.height=600"
      "&cam1.fx=700&cam1.fy=700&cam1.dist=0.05,-0.01,0.002,0&motion=jump&seed=4");
  const SimScene& camera = rig.cameras[1];
  int corners_seen = 0;
  constexpr int kFrames = 40;
  for (uint64_t n = 0; n < kFrames; ++n) {
    const FrameTruth truth = TruthForFrame(camera, n);
    const geometry::Rigid3 cam_from_board =
        rig.cam_from_rig[1] * CamFromBoardForFrame(rig.cameras[0], n);
    std::vector<int> expected_ids;
    for (int id = 0; id < camera.target.NumCorners(); ++id) {
      const auto pixel =
          camera.camera.ImgFromCam(cam_from_board.Apply(camera.target.CornerInBoard(id)));
      if (pixel && (*pixel)[0] >= -0.5 && (*pixel)[0] <= 799.5 && (*pixel)[1] >= -0.5 &&
          (*pixel)[1] <= 599.5) {
        expected_ids.push_back(id);
      }
    }
    std::vector<int> ids;
    for (const CornerTruth& corner : truth.corners) {
      ids.push_back(corner.id);
      const auto pixel =
          camera.camera.ImgFromCam(cam_from_board.Apply(camera.target.CornerInBoard(corner.id)));
      ASSERT_TRUE(pixel.has_value());
      EXPECT_NEAR(corner.pixel[0], (*pixel)[0], 1e-9);
      EXPECT_NEAR(corner.pixel[1], (*pixel)[1], 1e-9);
    }
    EXPECT_EQ(ids, expected_ids) << "frame " << n;
    corners_seen += int(ids.size());
  }
  // Views where camera 1 sees part of the board are among them.
  EXPECT_GT(corners_seen, 0);
  EXPECT_LT(corners_seen, kFrames * camera.target.NumCorners());
}

TEST(SimRig, SomeViewsShowTheWholeBoardToCameraZeroAndPartOrNoneOfItToCameraOne) {
  const SimRig rig = RigOrDie("sim:rig?baseline=0.12&motion=jump&seed=3");
  const int all = rig.cameras[0].target.NumCorners();
  int part_or_none = 0;
  int whole_in_both = 0;
  for (uint64_t n = 0; n < 50; ++n) {
    const size_t seen0 = TruthForFrame(rig.cameras[0], n).corners.size();
    const size_t seen1 = TruthForFrame(rig.cameras[1], n).corners.size();
    EXPECT_EQ(int(seen0), all) << "frame " << n;  // full_board holds for camera 0
    if (int(seen1) < all) ++part_or_none;
    if (int(seen1) == all) ++whole_in_both;
  }
  EXPECT_GT(part_or_none, 0);
  EXPECT_GT(whole_in_both, 0);  // a stereo calibration would have views to use
}

TEST(SimRig, CameraZeroRendersThePixelsOfThePlainSceneWithTheSameKeys) {
  const std::string keys = std::string(kSmallLens) + "&seed=5&noise=2&glare=0.5&gradient=0.3";
  const SimRig rig = RigOrDie("sim:rig?" + keys + "&baseline=0.3&cam1.fx=300");
  const SimScene plain = SceneOrDie("sim:checkerboard?" + keys);
  // Frame 45 is mid-glide (pause 1 s, move 1 s at 30 fps): motion blur too.
  for (uint64_t n : {0u, 12u, 45u}) {
    const FrameTruth truth = TruthForFrame(rig.cameras[0], n);
    const FrameTruth plain_truth = TruthForFrame(plain, n);
    EXPECT_EQ(truth.cam_from_board.rotation, plain_truth.cam_from_board.rotation);
    EXPECT_EQ(truth.cam_from_board.translation, plain_truth.cam_from_board.translation);
    EXPECT_EQ(Render(rig.cameras[0], n), Render(plain, n)) << "frame " << n;
    EXPECT_NE(Render(rig.cameras[1], n), Render(plain, n)) << "frame " << n;
  }
}

TEST(SimRig, CamerasDrawTheirOwnNoise) {
  // Two identical cameras at one place see the same image but for the noise.
  const std::string uri = std::string("sim:rig?baseline=0&") + kSmallLens;
  const SimRig noisy = RigOrDie(uri);
  EXPECT_NE(Render(noisy.cameras[0], 3), Render(noisy.cameras[1], 3));
  const SimRig clean = RigOrDie(uri + "&noise=0&shot_noise=0");
  EXPECT_EQ(Render(clean.cameras[0], 3), Render(clean.cameras[1], 3));
}

TEST(SimRig, PerCameraLensKeysGiveCameraOneAKb4LensOfAnotherSize) {
  const SimRig rig = RigOrDie(
      "sim:rig?fx=800&fy=800&cam1.model=kb4&cam1.width=640&cam1.height=480&cam1.fx=300"
      "&cam1.fy=310&cam1.dist=0.1,0.01,0,0");
  const geometry::Camera& lens0 = rig.cameras[0].camera;
  EXPECT_EQ(lens0.model, geometry::ModelId::kRadTan5);
  EXPECT_EQ(lens0.width, 1280);
  EXPECT_EQ(lens0.params[0], 800);
  const geometry::Camera& lens1 = rig.cameras[1].camera;
  EXPECT_EQ(lens1.model, geometry::ModelId::kKannalaBrandt4);
  EXPECT_EQ(lens1.width, 640);
  EXPECT_EQ(lens1.height, 480);
  EXPECT_EQ(lens1.params[0], 300);
  EXPECT_EQ(lens1.params[1], 310);
  EXPECT_EQ(lens1.params[2], 319.5);  // its own image centre
  EXPECT_EQ(lens1.params[3], 239.5);
  const std::vector<double> dist(lens1.Distortion().begin(), lens1.Distortion().end());
  EXPECT_EQ(dist, (std::vector<double>{0.1, 0.01, 0, 0}));
  // The views are drawn for camera 0's lens, in every camera.
  EXPECT_EQ(rig.cameras[1].rig->views_camera.params[0], 800);

  auto renderer = Renderer::Create(rig.cameras[1]);
  ASSERT_TRUE(renderer.ok()) << renderer.status();
  const drivers::Frame frame = (*renderer)->Render(0, {});
  EXPECT_EQ(frame.width, 640);
  EXPECT_EQ(frame.height, 480);
}

TEST(SimRig, SharedLensKeysApplyToEveryCameraThatDoesNotSetItsOwn) {
  const SimRig rig = RigOrDie(
      "sim:rig?cameras=3&model=kb4&dist=0.2,0,0,0&fx=500&cam1.fx=400"
      "&cam2.model=pinhole");
  EXPECT_EQ(rig.cameras[0].camera.params[0], 500);
  EXPECT_EQ(rig.cameras[1].camera.params[0], 400);
  EXPECT_EQ(rig.cameras[1].camera.model, geometry::ModelId::kKannalaBrandt4);
  EXPECT_EQ(rig.cameras[1].camera.params[4], 0.2);
  // Another model takes its own default distortion, not the shared one.
  EXPECT_EQ(rig.cameras[2].camera.model, geometry::ModelId::kPinhole);
  EXPECT_EQ(rig.cameras[2].camera.params[0], 500);
}

TEST(SimRig, BadRigKeysAreInvalidArgumentNamingTheKeyTheValueAndWhatIsExpected) {
  struct Case {
    std::string uri;
    std::vector<std::string> message;
  };
  const std::vector<Case> cases = {
      {"sim:rig?cameras=2&camera=2", {"'camera=2'", "0..1"}},
      {"sim:rig?camera=-1", {"'camera=-1'", "0..1"}},
      {"sim:rig?cameras=9", {"'cameras=9'", "2..8"}},
      {"sim:rig?cameras=1", {"'cameras=1'", "2..8"}},
      {"sim:rig?cameras=two", {"'cameras=two'"}},
      {"sim:rig?cam5.fx=400", {"'cam5.fx=400'", "cam0..cam1"}},
      {"sim:rig?cam-1.fx=400", {"cam-1.fx"}},
      {"sim:rig?cam01.fx=400", {"cam01.fx"}},
      {"sim:rig?cam1.focal=400", {"'cam1.focal=400'", "fx"}},
      {"sim:rig?cam1.fx=abc", {"camera 1", "'cam1.fx=abc'", "focal length"}},
      {"sim:rig?cam1.model=kb5", {"'cam1.model=kb5'", "kb4"}},
      {"sim:rig?cam1.model=kb4&cam1.dist=1,2", {"'cam1.dist=1,2'", "4"}},
      {"sim:rig?cam1.width=100&cam1.cx=200", {"'cam1.cx=200'", "0..99"}},
      {"sim:rig?baseline=wide", {"'baseline=wide'", "m"}},
      {"sim:rig?toe_in_deg=60", {"'toe_in_deg=60'", "-45..45"}},
      {"sim:checkerboard?camera=1", {"'camera=1'", "cameras=N"}},
      {"sim:aprilgrid?cam1.fx=300", {"'cam1.fx=300'", "rig"}},
      {"sim:rig?cameras=2&bogus=1", {"bogus"}},
  };
  for (const Case& c : cases) {
    const std::string message = InvalidArgumentMessage(c.uri);
    for (const std::string& part : c.message) EXPECT_THAT(message, HasSubstr(part)) << c.uri;
  }
  // Any scene becomes a rig with `cameras`.
  const SimRig grids = RigOrDie("sim:aprilgrid?cameras=3&camera=2");
  EXPECT_EQ(grids.cameras.size(), 3u);
  EXPECT_TRUE(grids.cameras[2].target.IsAprilGrid());
}

// cam_from_board as OpenCV finds it in `frame`: its chessboard corners,
// labelled by the nearest truth corner (OpenCV may order the grid in any of
// its flips), then solvePnP through the lens (kb4 via cv::fisheye).
std::optional<geometry::Rigid3> OpenCvCamFromBoard(const SimScene& scene,
                                                   const drivers::Frame& frame) {
  const auto& cb = std::get<geometry::CheckerboardSpec>(scene.target.board);
  const cv::Mat image(frame.height, frame.width, CV_8U, const_cast<uint8_t*>(frame.data.get()),
                      size_t(frame.stride));
  std::vector<cv::Point2f> found;
  if (!cv::findChessboardCorners(image, cv::Size(cb.cols, cb.rows), found,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return std::nullopt;
  }
  cv::cornerSubPix(image, found, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
  const FrameTruth truth = TruthForFrame(scene, frame.sequence);
  std::vector<cv::Point3d> corners_in_board;
  for (const cv::Point2f& pixel : found) {
    int nearest = 0;
    double best = 1e30;
    for (const CornerTruth& corner : truth.corners) {
      const double d = std::hypot(pixel.x - corner.pixel[0], pixel.y - corner.pixel[1]);
      if (d < best) {
        best = d;
        nearest = corner.id;
      }
    }
    if (best > 1) return std::nullopt;  // not the corner the truth has there
    const auto p = scene.target.CornerInBoard(nearest);
    corners_in_board.emplace_back(p[0], p[1], p[2]);
  }
  const geometry::Camera& lens = scene.camera;
  const cv::Matx33d k(lens.params[0], 0, lens.params[2], 0, lens.params[1], lens.params[3], 0, 0,
                      1);
  const std::vector<double> dist(lens.Distortion().begin(), lens.Distortion().end());
  cv::Mat rvec, tvec;
  if (lens.model == geometry::ModelId::kKannalaBrandt4) {
    std::vector<cv::Point2f> undistorted;
    cv::fisheye::undistortPoints(found, undistorted, k, dist);
    if (!cv::solvePnP(corners_in_board, undistorted, cv::Matx33d::eye(), cv::noArray(), rvec,
                      tvec)) {
      return std::nullopt;
    }
  } else if (!cv::solvePnP(corners_in_board, found, k, dist, rvec, tvec)) {
    return std::nullopt;
  }
  cv::Matx33d rotation;
  cv::Rodrigues(rvec, rotation);
  geometry::Rigid3 cam_from_board;
  for (int i = 0; i < 9; ++i) cam_from_board.rotation[size_t(i)] = rotation.val[i];
  for (int i = 0; i < 3; ++i) cam_from_board.translation[size_t(i)] = tvec.at<double>(i);
  return cam_from_board;
}

TEST(SimRig, OpenCvRecoversTheExtrinsicsFromTheTwoCamerasImages) {
  const SimRig rig = RigOrDie(
      "sim:rig?baseline=0.08&toe_in_deg=6&motion=jump&seed=21&blur=0.7&noise=2"
      "&dist=-0.2,0.05,0.0005,-0.0003,0&cam1.model=kb4&cam1.width=1024&cam1.height=768"
      "&cam1.fx=600&cam1.fy=600&cam1.dist=0.02,-0.01,0.003,0");
  auto renderer0 = Renderer::Create(rig.cameras[0]);
  auto renderer1 = Renderer::Create(rig.cameras[1]);
  ASSERT_TRUE(renderer0.ok() && renderer1.ok());
  const int all = rig.cameras[1].target.NumCorners();
  int views = 0;
  for (uint64_t n = 0; n < 40 && views < 3; ++n) {
    if (int(TruthForFrame(rig.cameras[1], n).corners.size()) < all) continue;
    const auto cam0_from_board = OpenCvCamFromBoard(rig.cameras[0], (*renderer0)->Render(n, {}));
    const auto cam1_from_board = OpenCvCamFromBoard(rig.cameras[1], (*renderer1)->Render(n, {}));
    ASSERT_TRUE(cam0_from_board && cam1_from_board) << "frame " << n;
    const geometry::Rigid3 cam1_from_cam0 = *cam1_from_board * cam0_from_board->Inverse();
    const geometry::Rigid3 error = cam1_from_cam0 * rig.cam_from_rig[1].Inverse();
    const auto angle_axis = error.AngleAxis();
    const double angle_deg =
        std::hypot(angle_axis[0], angle_axis[1], angle_axis[2]) * 180 / std::numbers::pi;
    const double offset_m =
        std::hypot(error.translation[0], error.translation[1], error.translation[2]);
    std::cout << fmt::format("frame {}: OpenCV's cam1_from_cam0 is off by {:.4f} deg, {:.2f} mm\n",
                             n, angle_deg, offset_m * 1e3);
    EXPECT_LT(angle_deg, 0.3) << "frame " << n;
    EXPECT_LT(offset_m, 0.003) << "frame " << n;
    ++views;
  }
  EXPECT_EQ(views, 3);
}

TEST(SimRig, OpenedCamerasDeliverTheSameSequenceAndDeviceTime) {
  auto clock = std::make_shared<drivers::ManualClock>(5'000'000'000);
  const std::string uri = std::string("sim:rig?motion=jump&fps=20&") + kSmallLens;
  auto camera0 = OpenSimCamera(uri + "&camera=0", {.clock = clock});
  auto camera1 = OpenSimCamera(uri + "&cam1.width=400&camera=1", {.clock = clock});
  ASSERT_TRUE(camera0.ok()) << camera0.status();
  ASSERT_TRUE(camera1.ok()) << camera1.status();
  const drivers::CameraInfo& info0 = (*camera0)->Info();
  const drivers::CameraInfo& info1 = (*camera1)->Info();
  EXPECT_NE(info0.serial, info1.serial);
  EXPECT_THAT(info1.uri, AllOf(HasSubstr("cam1.width=400"), HasSubstr("camera=1")));
  EXPECT_EQ(info1.uri, drivers::ParseCameraUri(info1.uri)->ToString());
  ASSERT_EQ(info1.formats.size(), 1u);
  EXPECT_EQ(info1.formats[0].width, 400);

  ASSERT_TRUE((*camera0)->Start({}).ok());
  ASSERT_TRUE((*camera1)->Start({}).ok());
  for (int n = 0; n < 4; ++n) {
    auto frame0 = (*camera0)->Grab(absl::ZeroDuration());
    auto frame1 = (*camera1)->Grab(absl::ZeroDuration());
    ASSERT_TRUE(frame0.ok()) << frame0.status();
    ASSERT_TRUE(frame1.ok()) << frame1.status();
    EXPECT_EQ(frame0->sequence, uint64_t(n));
    EXPECT_EQ(frame1->sequence, frame0->sequence);
    EXPECT_EQ(frame1->device_timestamp_ns, frame0->device_timestamp_ns);
    EXPECT_EQ(frame0->device_timestamp_ns, n * 50'000'000);
    EXPECT_EQ(frame0->width, 320);
    EXPECT_EQ(frame1->width, 400);
    clock->Advance(absl::Milliseconds(50));
  }
}

constexpr const char* kRigYaml = R"(
width: 320
height: 240
fx: 225
fy: 225
motion: jump
seed: 2
rig:
  - {}
  - model: kb4
    width: 400
    height: 300
    fx: 200
    fy: 200
    dist: [0.05, 0, 0, 0]
    cam_from_rig: {angle_axis: [0, 0.1, 0], translation: [-0.1, 0.01, 0.02]}
)";

TEST(SimRig, ASceneFileDescribesTheRigAndQueryKeysOverrideItsCameras) {
  test_support::TempDir dir;
  const std::string path = dir.File("lab_rig.yaml", kRigYaml);
  const SimRig rig = RigOrDie("sim:" + path);
  ASSERT_EQ(rig.cameras.size(), 2u);
  EXPECT_EQ(rig.cameras[0].camera.width, 320);
  EXPECT_EQ(rig.cameras[1].camera.width, 400);
  EXPECT_EQ(rig.cameras[1].camera.model, geometry::ModelId::kKannalaBrandt4);
  ExpectNear(rig.cam_from_rig[1], geometry::Rigid3::FromAngleAxis({0, 0.1, 0}, {-0.1, 0.01, 0.02}),
             0);
  EXPECT_EQ(rig.cam_from_rig[0].translation, (std::array<double, 3>{0, 0, 0}));

  const SimScene camera1 = SceneOrDie("sim:" + path + "?camera=1&cam1.fx=250");
  EXPECT_EQ(camera1.camera.params[0], 250);
  EXPECT_EQ(camera1.camera.params[1], 200);
  ASSERT_TRUE(camera1.rig.has_value());
  EXPECT_EQ(camera1.rig->index, 1);
  ExpectNear(CamFromBoardForFrame(camera1, 7),
             rig.cam_from_rig[1] * CamFromBoardForFrame(rig.cameras[0], 7), 1e-12);
  auto loaded = LoadSceneYaml(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->rig->index, 0);
}

TEST(SimRig, ScriptedPosesOfARigAreRigFromBoard) {
  test_support::TempDir dir;
  const std::string path =
      dir.File("scripted.yaml",
               std::string(kRigYaml) +
                   "poses:\n  - {angle_axis: [0, 0, 0], translation: [-0.1, -0.07, 0.5]}\n");
  const SimRig rig = RigOrDie("sim:" + path);
  const geometry::Rigid3 rig_from_board =
      geometry::Rigid3::FromAngleAxis({0, 0, 0}, {-0.1, -0.07, 0.5});
  for (size_t i = 0; i < 2; ++i) {
    ExpectNear(CamFromBoardForFrame(rig.cameras[i], 3), rig.cam_from_rig[i] * rig_from_board,
               1e-15);
  }
}

TEST(SimRig, SceneFileRigErrorsNameTheFileAndTheProblem) {
  test_support::TempDir dir;
  struct Case {
    std::string yaml;
    std::string query;
    std::vector<std::string> message;
  };
  const std::string pose = "cam_from_rig: {angle_axis: [0, 0, 0], translation: [-0.1, 0, 0]}";
  const std::vector<Case> cases = {
      {"rig:\n  - {}\n  - {fx: 300}\n", "", {"rig[1]", "cam_from_rig"}},
      {"rig:\n  - {" + pose + "}\n  - {" + pose + "}\n", "", {"rig[0]", "rig frame"}},
      {"rig:\n  - {}\n  - {focal: 3, " + pose + "}\n", "", {"rig[1]", "'focal'", "fx"}},
      {"rig:\n  - {}\n", "", {"'rig'", "2..8"}},
      {"rig:\n  - {}\n  - {" + pose + "}\n", "?cameras=3", {"'cameras=3'", "rig:"}},
      {"rig:\n  - {}\n  - {" + pose + "}\n", "?camera=2", {"'camera=2'", "0..1"}},
      {"rig:\n  - {}\n  - {fx: abc, " + pose + "}\n", "", {"'cam1.fx=abc'"}},
  };
  int n = 0;
  for (const Case& c : cases) {
    const std::string path = dir.File(fmt::format("bad{}.yaml", n++), c.yaml);
    const std::string message = InvalidArgumentMessage("sim:" + path + c.query);
    EXPECT_THAT(message, HasSubstr(path)) << c.yaml;
    for (const std::string& part : c.message) EXPECT_THAT(message, HasSubstr(part)) << c.yaml;
  }
}

}  // namespace
}  // namespace iris::sim
