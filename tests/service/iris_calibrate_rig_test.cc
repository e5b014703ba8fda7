// Runs `iris calibrate --images NAME=DIR ...` on rigs as a user would: on
// OpenCV's stereo sample (against OpenCV's own stereo pipeline on the same
// pairs), on a simulated rig rendered in process (against its truth), and on
// the bad inputs a user will hand it.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "iris/drivers/camera_uri.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
namespace sim = iris::sim;
using iris::test_support::CommandResult;
using iris::test_support::TempDir;

constexpr char kLeftImages[] = IRIS_SOURCE_DIR "/tests/data/opencv-chessboard-left";
constexpr char kRightImages[] = IRIS_SOURCE_DIR "/tests/data/opencv-chessboard-right";
constexpr char kCheckerboard9x6[] =
    "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.025\n"
    "colSpacingMeters: 0.025\n";

CommandResult RunIris(const std::string& args) {
  return iris::test_support::RunCommand(std::string(IRIS_CLI_PATH) + " calibrate " + args);
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

std::vector<fs::path> Jpegs(const std::string& dir) {
  std::vector<fs::path> paths;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() == ".jpg") paths.push_back(entry.path());
  }
  std::sort(paths.begin(), paths.end());
  return paths;
}

// OpenCV's stereo_calib sample on the same pairs: the classic detector and
// cornerSubPix, then stereoCalibrate with the sample's flags and
// stereoRectify (alpha 0 here, as Iris's rectification).
struct OpenCvStereo {
  std::vector<std::vector<cv::Point2f>> left, right;  // corners of the pairs found in both
  cv::Mat m1, d1, m2, d2, r1, r2, p1, p2;
  cv::Mat translation;
};

OpenCvStereo RunOpenCvStereoSample() {
  OpenCvStereo out;
  const std::vector<fs::path> left = Jpegs(kLeftImages), right = Jpegs(kRightImages);
  const cv::Size board(9, 6);
  cv::Size size;
  for (size_t i = 0; i < left.size(); ++i) {
    std::vector<cv::Point2f> corners[2];
    bool found = true;
    for (int k = 0; k < 2; ++k) {
      const cv::Mat grey = cv::imread((k == 0 ? left : right)[i].string(), cv::IMREAD_GRAYSCALE);
      size = grey.size();
      found = found && cv::findChessboardCorners(
                           grey, board, corners[k],
                           cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
      if (!found) break;
      cv::cornerSubPix(grey, corners[k], cv::Size(11, 11), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.01));
    }
    if (!found) continue;
    out.left.push_back(corners[0]);
    out.right.push_back(corners[1]);
  }
  std::vector<cv::Point3f> board_points;
  for (int r = 0; r < board.height; ++r) {
    for (int c = 0; c < board.width; ++c) board_points.emplace_back(c * 0.025f, r * 0.025f, 0);
  }
  const std::vector<std::vector<cv::Point3f>> object(out.left.size(), board_points);
  out.m1 = cv::initCameraMatrix2D(object, out.left, size, 0);
  out.m2 = cv::initCameraMatrix2D(object, out.right, size, 0);
  cv::Mat rotation, essential, fundamental;
  cv::stereoCalibrate(object, out.left, out.right, out.m1, out.d1, out.m2, out.d2, size, rotation,
                      out.translation, essential, fundamental,
                      cv::CALIB_FIX_ASPECT_RATIO | cv::CALIB_ZERO_TANGENT_DIST |
                          cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_SAME_FOCAL_LENGTH |
                          cv::CALIB_RATIONAL_MODEL | cv::CALIB_FIX_K3 | cv::CALIB_FIX_K4 |
                          cv::CALIB_FIX_K5,
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-5));
  cv::Mat q;
  cv::stereoRectify(out.m1, out.d1, out.m2, out.d2, size, rotation, out.translation, out.r1, out.r2,
                    out.p1, out.p2, q, cv::CALIB_ZERO_DISPARITY, 0, size);
  return out;
}

// RMS of the rows between the rectified left and right corners.
double VerticalDisparityRms(const OpenCvStereo& corners, const cv::Mat& m1, const cv::Mat& d1,
                            const cv::Mat& r1, const cv::Mat& p1, const cv::Mat& m2,
                            const cv::Mat& d2, const cv::Mat& r2, const cv::Mat& p2) {
  double squared = 0;
  size_t count = 0;
  for (size_t i = 0; i < corners.left.size(); ++i) {
    std::vector<cv::Point2f> left, right;
    cv::undistortPoints(corners.left[i], left, m1, d1, r1, p1);
    cv::undistortPoints(corners.right[i], right, m2, d2, r2, p2);
    for (size_t k = 0; k < left.size(); ++k) {
      const double dy = left[k].y - right[k].y;
      squared += dy * dy;
      ++count;
    }
  }
  return std::sqrt(squared / double(count));
}

TEST(IrisCalibrateRig, CalibratesOpenCvsStereoSampleAndRectifiesItNoWorseThanOpenCv) {
  TempDir dir;
  const std::string target = dir.File("target.yaml", kCheckerboard9x6);
  const CommandResult result = RunIris(
      "--target " + target + " --images left=" + kLeftImages + " --images right=" + kRightImages +
      " --json " + dir.File("rig.json") + " --out " + dir.File("stereo.yaml") + " --kalibr " +
      dir.File("camchain.yaml") + " --ros " + dir.File("ros.yaml"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "left     ")) << result.output;
  EXPECT_TRUE(Contains(result.output, "baseline ")) << result.output;

  std::ifstream json_file(dir.File("rig.json"));
  const nlohmann::json rig = nlohmann::json::parse(json_file, nullptr, false);
  ASSERT_FALSE(rig.is_discarded());
  ASSERT_EQ(rig["cameras"].size(), 2u);
  const nlohmann::json& right = rig["cameras"][1];
  EXPECT_EQ(right["name"], "right");
  EXPECT_EQ(right["parent"], "left");
  EXPECT_EQ(right["camera_from_rig"]["rotation"].size(), 9u);
  EXPECT_EQ(rig["cameras"][0]["camera_from_rig"]["rotation"],
            nlohmann::json({1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}));
  EXPECT_EQ(rig["views"].size(), 13u);
  // Every pair is used: both cameras see the board in all 13.
  for (const auto& view : rig["views"]) EXPECT_EQ(view["seen_by"].size(), 2u) << view.dump();
  const double baseline_mm = right["baseline_m"].get<double>() * 1e3;
  const double baseline_std_mm = right["baseline_std_mm"].get<double>();
  EXPECT_GT(baseline_std_mm, 0);
  EXPECT_LT(baseline_std_mm, 1);

  const OpenCvStereo opencv = RunOpenCvStereoSample();
  ASSERT_EQ(opencv.left.size(), 13u);
  // OpenCV's baseline on the same pairs, in millimetres (0.025 m squares).
  const double opencv_baseline_mm = cv::norm(opencv.translation) * 1e3;
  EXPECT_NEAR(baseline_mm, opencv_baseline_mm, 0.01 * opencv_baseline_mm);

  cv::FileStorage stereo(dir.File("stereo.yaml"), cv::FileStorage::READ);
  ASSERT_TRUE(stereo.isOpened());
  cv::Mat m1, d1, m2, d2, r1, r2, p1, p2, q, e, f, r, t;
  stereo["M1"] >> m1;
  stereo["D1"] >> d1;
  stereo["M2"] >> m2;
  stereo["D2"] >> d2;
  stereo["R1"] >> r1;
  stereo["R2"] >> r2;
  stereo["P1"] >> p1;
  stereo["P2"] >> p2;
  stereo["Q"] >> q;
  stereo["E"] >> e;
  stereo["F"] >> f;
  stereo["R"] >> r;
  stereo["T"] >> t;
  ASSERT_EQ(q.rows, 4);
  EXPECT_NEAR(cv::norm(t) * 1e3, baseline_mm, 1e-6);
  // On OpenCV's own corners, Iris's rectification aligns the rows as well as
  // OpenCV's does (the sample's rectification: alpha 0 in both).
  const double iris_dy = VerticalDisparityRms(opencv, m1, d1, r1, p1, m2, d2, r2, p2);
  const double opencv_dy = VerticalDisparityRms(opencv, opencv.m1, opencv.d1, opencv.r1, opencv.p1,
                                                opencv.m2, opencv.d2, opencv.r2, opencv.p2);
  std::cout << "vertical disparity RMS on OpenCV's corners: Iris " << iris_dy << " px, OpenCV "
            << opencv_dy << " px; baseline Iris " << baseline_mm << " +- " << baseline_std_mm
            << " mm, OpenCV " << opencv_baseline_mm << " mm\n";
  EXPECT_LE(iris_dy, opencv_dy);

  // x2^T F x1 = 0 for undistorted matches: check on the first pair's corners.
  std::vector<cv::Point2f> left, right_points;
  cv::undistortPoints(opencv.left[0], left, m1, d1, cv::noArray(), m1);
  cv::undistortPoints(opencv.right[0], right_points, m2, d2, cv::noArray(), m2);
  for (size_t k = 0; k < left.size(); ++k) {
    const cv::Mat x1 = (cv::Mat_<double>(3, 1) << left[k].x, left[k].y, 1);
    const cv::Mat x2 = (cv::Mat_<double>(3, 1) << right_points[k].x, right_points[k].y, 1);
    const cv::Mat line = f * x1;
    const double distance_px =
        std::abs(x2.dot(line)) / std::hypot(line.at<double>(0), line.at<double>(1));
    EXPECT_LT(distance_px, 1.5) << "corner " << k;
  }

  std::ifstream camchain(dir.File("camchain.yaml"));
  const std::string chain((std::istreambuf_iterator<char>(camchain)), {});
  EXPECT_TRUE(Contains(chain, "cam1:\n  T_cn_cnm1:")) << chain;
  EXPECT_TRUE(Contains(chain, "distortion_model: radtan")) << chain;
  EXPECT_TRUE(fs::exists(dir.File("ros_left.yaml")));
  EXPECT_TRUE(fs::exists(dir.File("ros_right.yaml")));

  // iris rectify on the rig.json: in the rectified pairs OpenCV's detector
  // finds the corners of each pair on the same rows.
  const CommandResult rectified = iris::test_support::RunCommand(
      std::string(IRIS_CLI_PATH) + " rectify " + dir.File("rig.json") + " --images left=" +
      kLeftImages + " --images right=" + kRightImages + " --out " + dir.File("rectified"));
  ASSERT_EQ(rectified.exit_code, 0) << rectified.output;
  EXPECT_TRUE(Contains(rectified.output, "wrote    13 pairs")) << rectified.output;
  double squared = 0;
  int count = 0;
  for (const fs::path& left_path : Jpegs(kLeftImages)) {
    const std::string stem = left_path.stem().string();
    const std::string right_stem = "right" + stem.substr(4);
    const cv::Mat left_image =
        cv::imread(dir.File("rectified/left/" + stem + ".png"), cv::IMREAD_GRAYSCALE);
    const cv::Mat right_image =
        cv::imread(dir.File("rectified/right/" + right_stem + ".png"), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(left_image.empty() || right_image.empty()) << stem;
    EXPECT_TRUE(fs::exists(dir.File("rectified/side_by_side/" + stem + ".png")));
    std::vector<cv::Point2f> a, b;
    if (!cv::findChessboardCorners(left_image, cv::Size(9, 6), a) ||
        !cv::findChessboardCorners(right_image, cv::Size(9, 6), b)) {
      continue;
    }
    const cv::TermCriteria until(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.01);
    cv::cornerSubPix(left_image, a, cv::Size(11, 11), cv::Size(-1, -1), until);
    cv::cornerSubPix(right_image, b, cv::Size(11, 11), cv::Size(-1, -1), until);
    for (size_t k = 0; k < a.size(); ++k) {
      squared += std::pow(a[k].y - b[k].y, 2);
      ++count;
    }
  }
  ASSERT_GT(count, 54 * 10);
  std::cout << "rows of OpenCV's corners in the rectified pairs differ by "
            << std::sqrt(squared / count) << " px RMS over " << count << " corners\n";
  EXPECT_LT(std::sqrt(squared / count), 0.5);

  // A pair of cameras the rig does not have, and a file that is not a rig.
  const CommandResult unknown = iris::test_support::RunCommand(
      std::string(IRIS_CLI_PATH) + " rectify " + dir.File("rig.json") +
      " --pair left,middle --images left=" + kLeftImages + " --out " + dir.File("bad"));
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_TRUE(Contains(unknown.output, "give two cameras of")) << unknown.output;
  const CommandResult not_a_rig =
      iris::test_support::RunCommand(std::string(IRIS_CLI_PATH) + " rectify " + target +
                                     " --images left=" + kLeftImages + " --out " + dir.File("bad"));
  EXPECT_EQ(not_a_rig.exit_code, 2) << not_a_rig.output;
  EXPECT_TRUE(Contains(not_a_rig.output, "not valid JSON")) << not_a_rig.output;
  // A rig.json whose camera claims 10^10 pixels: refused before any map is made.
  nlohmann::json huge = rig;
  huge["cameras"][0]["width"] = 100000;
  huge["cameras"][0]["height"] = 100000;
  const std::string huge_path = dir.File("huge.json", huge.dump());
  const CommandResult refused = iris::test_support::RunCommand(
      std::string(IRIS_CLI_PATH) + " rectify " + huge_path + " --images left=" + kLeftImages +
      " --images right=" + kRightImages + " --out " + dir.File("bad"));
  EXPECT_EQ(refused.exit_code, 2) << refused.output;
  EXPECT_TRUE(Contains(refused.output, "is 100000x100000, over 50 MP")) << refused.output;
}

// A simulated stereo pair's frames, rendered in process at the same
// instants (as a hardware trigger would take them), with the truth.
class IrisCalibrateSimRig : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    frames_ = new TempDir;
    absl::StatusOr<iris::drivers::CameraUri> uri = iris::drivers::ParseCameraUri(
        "sim:rig?cameras=2&baseline=0.15&toe_in_deg=3&cam1.model=kb4&cam1.width=800&cam1.height="
        "600&cam1.fx=420&cam1.fy=420&motion=jump&blur=0.7&noise=2&seed=3");
    ASSERT_TRUE(uri.ok()) << uri.status();
    absl::StatusOr<sim::SimRig> rig = sim::RigFromUri(*uri);
    ASSERT_TRUE(rig.ok()) << rig.status();
    rig_ = new sim::SimRig(*rig);
    for (size_t c = 0; c < rig->cameras.size(); ++c) {
      const std::string dir = frames_->File("cam" + std::to_string(c));
      fs::create_directories(dir);
      absl::StatusOr<std::unique_ptr<sim::Renderer>> renderer =
          sim::Renderer::Create(rig->cameras[c]);
      ASSERT_TRUE(renderer.ok()) << renderer.status();
      for (uint64_t sequence = 0; sequence < 16; ++sequence) {
        const iris::drivers::Frame frame = (*renderer)->Render(sequence, {});
        const cv::Mat image(frame.height, frame.width, CV_8UC1,
                            const_cast<uint8_t*>(frame.data.get()), frame.stride);
        char name[32];
        std::snprintf(name, sizeof(name), "/frame_%03d.png", int(sequence));
        ASSERT_TRUE(cv::imwrite(dir + name, image));
      }
    }
    frames_->File("target.yaml",
                  "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\n"
                  "rowSpacingMeters: 0.03\ncolSpacingMeters: 0.03\n");
  }
  static void TearDownTestSuite() {
    delete frames_;
    delete rig_;
  }
  static std::string Images(int camera) {
    return " --images cam" + std::to_string(camera) + "=" +
           frames_->File("cam" + std::to_string(camera));
  }
  static std::string Target() { return " --target " + frames_->File("target.yaml"); }

  static TempDir* frames_;
  static sim::SimRig* rig_;
};

TempDir* IrisCalibrateSimRig::frames_ = nullptr;
sim::SimRig* IrisCalibrateSimRig::rig_ = nullptr;

TEST_F(IrisCalibrateSimRig, RecoversTheTrueExtrinsicsOfAFisheyeBesideANarrowLens) {
  TempDir out;
  const CommandResult result =
      RunIris(Target() + Images(0) + Images(1) + " --model cam0=radtan5,cam1=kb4 --json " +
              out.File("rig.json") + " --baseline-m 0.15");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  std::ifstream json_file(out.File("rig.json"));
  const nlohmann::json rig = nlohmann::json::parse(json_file, nullptr, false);
  ASSERT_FALSE(rig.is_discarded());
  const nlohmann::json& fisheye = rig["cameras"][1];
  EXPECT_EQ(fisheye["model"], "kb4");
  EXPECT_EQ(fisheye["width"], 800);
  const iris::geometry::Rigid3& truth = rig_->cam_from_rig[1];
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(fisheye["camera_from_rig"]["translation_m"][size_t(i)].get<double>(),
                truth.translation[size_t(i)], 1e-3)
        << "translation " << i;
  }
  for (int i = 0; i < 9; ++i) {
    EXPECT_NEAR(fisheye["camera_from_rig"]["rotation"][size_t(i)].get<double>(),
                truth.rotation[size_t(i)], 1e-3)
        << "rotation " << i;
  }
  EXPECT_NEAR(fisheye["baseline_m"].get<double>(), 0.15, 1e-3);
  EXPECT_TRUE(rig["warnings"].empty()) << rig["warnings"].dump();
  // One perspective and one fisheye camera: OpenCV rectifies neither pair
  // kind across, so the stereo YAML is refused, with the reason.
  const CommandResult stereo =
      RunIris(Target() + Images(0) + Images(1) + " --model cam0=radtan5,cam1=kb4 --out " +
              out.File("stereo.yaml"));
  EXPECT_EQ(stereo.exit_code, 2) << stereo.output;
  EXPECT_TRUE(Contains(stereo.output, "--out: the stereo YAML needs the rectification"))
      << stereo.output;
  EXPECT_TRUE(Contains(stereo.output, "cannot rectify a radtan5 camera with a kb4 one"))
      << stereo.output;
}

TEST_F(IrisCalibrateSimRig, RefusesBadRigInputsWithTheReason) {
  TempDir out;
  auto expect_refused = [&](const std::string& args, const std::string& words) {
    const CommandResult result = RunIris(args);
    EXPECT_EQ(result.exit_code, 2) << args << "\n" << result.output;
    EXPECT_TRUE(Contains(result.output, words)) << args << "\n" << result.output;
  };
  // Folders of different lengths.
  const std::string short_dir = out.File("short");
  fs::create_directories(short_dir);
  for (int i = 0; i < 15; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "/frame_%03d.png", i);
    fs::copy_file(frames_->File("cam1") + name, short_dir + name);
  }
  expect_refused(Target() + Images(0) + " --images cam1=" + short_dir,
                 "has 15 images but " + frames_->File("cam0") + " has 16");
  // A camera that never sees the board: blank frames.
  const std::string blank_dir = out.File("blank");
  fs::create_directories(blank_dir);
  for (int i = 0; i < 16; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "/frame_%03d.png", i);
    cv::imwrite(blank_dir + name, cv::Mat(600, 800, CV_8UC1, cv::Scalar(128)));
  }
  expect_refused(Target() + Images(0) + " --images cam1=" + blank_dir,
                 "camera 'cam1' found the target in none of its 16 views");
  // Two cameras that never see the board at the same instant.
  const std::string early = out.File("early"), late = out.File("late");
  fs::create_directories(early);
  fs::create_directories(late);
  for (int i = 0; i < 16; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "/frame_%03d.png", i);
    const bool first_half = i < 8;
    const cv::Mat blank(960, 1280, CV_8UC1, cv::Scalar(128));
    const std::string board = frames_->File("cam0") + name;
    if (first_half) {
      fs::copy_file(board, early + name);
      cv::imwrite(late + name, blank);
    } else {
      cv::imwrite(early + name, blank);
      fs::copy_file(board, late + name);
    }
  }
  expect_refused(Target() + " --images a=" + early + " --images b=" + late,
                 "camera b shares no view with camera a");
  // An image of another size within one camera's folder.
  const std::string mixed = out.File("mixed");
  fs::copy(frames_->File("cam0"), mixed);
  cv::imwrite(mixed + "/frame_007.png", cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  expect_refused(Target() + " --images cam0=" + mixed + Images(1),
                 "all images must come from one camera at one resolution");
  // An unknown camera in --model, a camera without one, a single camera,
  // a repeated name, a missing NAME=.
  expect_refused(Target() + Images(0) + Images(1) + " --model cam0=radtan5,cam9=kb4",
                 "'cam9=kb4' is not NAME=MODEL for a camera of --images");
  expect_refused(Target() + Images(0) + Images(1) + " --model cam0=radtan5",
                 "no model for camera cam1");
  expect_refused(Target() + Images(0), "a rig needs at least 2 cameras");
  expect_refused(Target() + Images(0) + " --images cam0=" + frames_->File("cam1"),
                 "camera name 'cam0' is given twice");
  expect_refused(Target() + Images(0) + " --images " + frames_->File("cam1"),
                 "for a rig give NAME=DIR for every camera");
  expect_refused(Target() + Images(0) + Images(1) + " --model radtan5,radtan8",
                 "a rig takes one model for every camera");
  // A live rig: not in irisd yet, and said so before any connection.
  expect_refused(Target() + " --camera cam0,cam1", "live rig sessions are not in irisd yet");
  // Rig-only options on one camera.
  expect_refused(
      Target() + " --images " + frames_->File("cam0") + " --kalibr " + out.File("camchain.yaml"),
      "--kalibr and --baseline-m are for rigs");
}

}  // namespace
