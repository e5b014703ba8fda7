// Runs `iris calibrate` as a user would: on OpenCV's real sample images, on
// frames `iris grab` saved from the simulator (against its ground truth), on
// image sets rendered in process (against the noise floor), and on the bad
// inputs a user will hand it.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "hostile_images.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/calib/quality.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
namespace calib = iris::calib;
namespace geometry = iris::geometry;
namespace sim = iris::sim;
using iris::test_support::CommandResult;
using iris::test_support::TempDir;

constexpr char kRealImages[] = IRIS_SOURCE_DIR "/tests/data/opencv-chessboard-left";

CommandResult RunIris(const std::string& args) {
  return iris::test_support::RunCommand(std::string(IRIS_CLI_PATH) + " " + args);
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// "frame_000007.png", as iris grab names its frames.
std::string FrameName(int index) {
  char name[32];
  std::snprintf(name, sizeof(name), "frame_%06d.png", index);
  return name;
}

constexpr char kCheckerboard9x6[] =
    "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.025\n"
    "colSpacingMeters: 0.025\n";

TEST(IrisCalibrate, CalibratesOpenCvsSampleImagesLikeOpenCv) {
  TempDir dir;
  const std::string target = dir.File("target.yaml", kCheckerboard9x6);
  const CommandResult result = RunIris("calibrate --target " + target + " --images " + kRealImages +
                                       " --out " + dir.File("calib.yaml") + " --json " +
                                       dir.File("calib.json") + " --ros " + dir.File("ros.yaml"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "views    13 used, 0 rejected")) << result.output;

  const nlohmann::json json = ReadJson(dir.File("calib.json"));
  ASSERT_FALSE(json.is_discarded());
  ASSERT_EQ(json["views"].size(), 13u);
  for (const auto& view : json["views"]) {
    EXPECT_FALSE(view["rejected"].get<bool>()) << view.dump();
    EXPECT_EQ(view["corners"].get<int>() + view["outliers"].get<int>(), 54) << view.dump();
  }
  // OpenCV 4.6 on the same images (tests/data/README.md): fx 536.07,
  // fy 536.02, RMS 0.4087 with its classic detector and cornerSubPix. The
  // saddle-point refinement of our corners fits better (0.16 px measured):
  // no worse than OpenCV, and not implausibly small.
  EXPECT_NEAR(json["fx"].get<double>(), 536.07, 0.01 * 536.07);
  EXPECT_NEAR(json["fy"].get<double>(), 536.02, 0.01 * 536.02);
  EXPECT_LT(json["rms_px"].get<double>(), 0.45);
  EXPECT_GT(json["rms_px"].get<double>(), 0.05);
  EXPECT_GT(json["std"]["fx"].get<double>(), 0);
  EXPECT_TRUE(json.contains("coverage"));
  EXPECT_TRUE(json.contains("validity"));

  cv::FileStorage fs(dir.File("calib.yaml"), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  cv::Mat k;
  fs["camera_matrix"] >> k;
  ASSERT_EQ(k.rows, 3);
  EXPECT_DOUBLE_EQ(k.at<double>(0, 0), json["fx"].get<double>());
  EXPECT_TRUE(fs::exists(dir.File("ros.yaml")));
}

constexpr char kCharucoImages[] = IRIS_SOURCE_DIR "/tests/data/opencv-charuco";
constexpr char kCharuco5x7[] =
    "target_type: charuco\nsquaresX: 5\nsquaresY: 7\nsquareSizeMeters: 0.04\n"
    "markerSizeMeters: 0.02\ndictionary: DICT_6X6_250\nlegacyPattern: false\n";

struct Intrinsics {
  double fx, fy, cx, cy, rms;
};

Intrinsics CalibrateWithOpenCv(const std::vector<std::vector<cv::Point3f>>& object,
                               const std::vector<std::vector<cv::Point2f>>& image, cv::Size size) {
  cv::Mat k, d;
  std::vector<cv::Mat> r, t;
  const double rms = cv::calibrateCamera(object, image, size, k, d, r, t);
  return {k.at<double>(0, 0), k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2), rms};
}

// OpenCV's ChArUco calibration tutorial: img_00..03 (four views only), its
// 5x7 board. `iris calibrate` on them, beside cv::calibrateCamera on the
// corners Iris finds (the same solver question) and on the corners OpenCV
// 4.6's own pipeline finds (detectMarkers + interpolateCornersCharuco, its
// 0.5 px shift taken off). On the same corners the two solvers must agree
// (0.5%). Four views leave the lens poorly determined (tests/data/README.md):
// Iris's fx has a standard deviation of 11 px (2.4%) here, and the two
// detectors' corners differ by 0.13 px RMS, which moves fx by 3.4%; against
// OpenCV's own corners the intrinsics are compared within 5% (about two
// standard deviations).
TEST(IrisCalibrate, CalibratesOpenCvsCharucoTutorialPhotosLikeOpenCv) {
  TempDir dir;
  TempDir images;
  for (int i = 0; i < 4; ++i) {
    const std::string name = "img_0" + std::to_string(i) + ".jpg";
    fs::copy_file(std::string(kCharucoImages) + "/" + name, images.File(name));
  }
  const std::string target = dir.File("charuco.yaml", kCharuco5x7);
  const CommandResult result = RunIris("calibrate --target " + target + " --images " +
                                       images.path() + " --json " + dir.File("calib.json"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "views    4 used, 0 rejected")) << result.output;
  EXPECT_TRUE(Contains(result.output, "charuco 5x7 squares")) << result.output;
  const nlohmann::json json = ReadJson(dir.File("calib.json"));
  ASSERT_FALSE(json.is_discarded());
  const Intrinsics iris{json["fx"].get<double>(), json["fy"].get<double>(),
                        json["cx"].get<double>(), json["cy"].get<double>(),
                        json["rms_px"].get<double>()};

  auto spec = geometry::ParseTargetYaml(kCharuco5x7);
  ASSERT_TRUE(spec.ok()) << spec.status();
  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
  const auto board = cv::aruco::CharucoBoard::create(5, 7, 0.04f, 0.02f, dictionary);
  std::vector<std::vector<cv::Point3f>> iris_object, opencv_object;
  std::vector<std::vector<cv::Point2f>> iris_image, opencv_image;
  cv::Size size;
  for (int i = 0; i < 4; ++i) {
    const cv::Mat grey =
        cv::imread(images.File("img_0" + std::to_string(i) + ".jpg"), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(grey.empty());
    size = grey.size();
    auto detection = calib::DetectTarget(
        *spec, calib::GreyImage{grey.cols, grey.rows, int(grey.step), grey.ptr<uint8_t>()});
    ASSERT_TRUE(detection.ok()) << detection.status();
    iris_object.emplace_back();
    iris_image.emplace_back();
    for (const calib::CornerObservation& c : detection->corners) {
      const auto p = spec->CornerInBoard(c.corner_id);
      iris_object.back().emplace_back(float(p[0]), float(p[1]), float(p[2]));
      iris_image.back().emplace_back(float(c.pixel.x()), float(c.pixel.y()));
    }
    std::vector<std::vector<cv::Point2f>> markers;
    std::vector<int> marker_ids, ids;
    std::vector<cv::Point2f> corners;
    cv::aruco::detectMarkers(grey, dictionary, markers, marker_ids);
    cv::aruco::interpolateCornersCharuco(markers, marker_ids, grey, board, corners, ids);
    opencv_object.emplace_back();
    opencv_image.emplace_back();
    for (size_t k = 0; k < ids.size(); ++k) {
      opencv_object.back().push_back(board->chessboardCorners[size_t(ids[k])]);
      opencv_image.back().push_back(corners[k] - cv::Point2f(0.5f, 0.5f));
    }
  }
  const Intrinsics same_corners = CalibrateWithOpenCv(iris_object, iris_image, size);
  const Intrinsics opencv = CalibrateWithOpenCv(opencv_object, opencv_image, size);
  std::cout << "iris calibrate: fx " << iris.fx << " fy " << iris.fy << " cx " << iris.cx << " cy "
            << iris.cy << " rms " << iris.rms << "\ncalibrateCamera on Iris's corners: fx "
            << same_corners.fx << " fy " << same_corners.fy << " cx " << same_corners.cx << " cy "
            << same_corners.cy << " rms " << same_corners.rms
            << "\ncalibrateCamera on OpenCV's corners: fx " << opencv.fx << " fy " << opencv.fy
            << " cx " << opencv.cx << " cy " << opencv.cy << " rms " << opencv.rms << "\n";
  for (const auto& [other, tolerance] : {std::pair{same_corners, 0.005}, std::pair{opencv, 0.05}}) {
    EXPECT_NEAR(iris.fx, other.fx, tolerance * other.fx);
    EXPECT_NEAR(iris.fy, other.fy, tolerance * other.fy);
    EXPECT_NEAR(iris.cx, other.cx, tolerance * other.cx);
    EXPECT_NEAR(iris.cy, other.cy, tolerance * other.cy);
  }
  // Iris's corners fit the lens more closely than OpenCV's do.
  EXPECT_LT(iris.rms, opencv.rms);
  // Same corners, same model: the two solvers reach the same fit.
  EXPECT_NEAR(iris.rms, same_corners.rms, 0.05 * same_corners.rms);
}

// One `iris grab` of the simulated checkerboard camera, shared by the tests
// below, as a user would take one: 20 frames with ground truth (camera.json,
// frame_*.json) and target.yaml. At 10 fps the simulator usually renders
// every frame in time; a frame skipped under load changes the views, not
// the truth, which frame_*.json gives for the sequence actually saved.
class IrisCalibrateSim : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    frames_ = new TempDir;
    grab_ = new CommandResult(
        RunIris("grab 'sim:checkerboard?motion=jump&blur=0.7&noise=2&seed=5&fps=10' --count 20 "
                "--out " +
                frames_->path()));
  }
  static void TearDownTestSuite() {
    delete frames_;
    delete grab_;
  }
  void SetUp() override { ASSERT_EQ(grab_->exit_code, 0) << grab_->output; }

  // A folder with the first `count` frames and the target.
  static void CopyFrames(int count, const TempDir& to) {
    for (int i = 0; i < count; ++i) {
      fs::copy_file(frames_->File(FrameName(i)), to.File(FrameName(i)));
    }
    fs::copy_file(frames_->File("target.yaml"), to.File("target.yaml"));
  }

  static TempDir* frames_;
  static CommandResult* grab_;
};

TempDir* IrisCalibrateSim::frames_ = nullptr;
CommandResult* IrisCalibrateSim::grab_ = nullptr;

TEST_F(IrisCalibrateSim, RecoversTheTrueLens) {
  TempDir out;
  // No --target: the folder's target.yaml, as iris grab wrote it.
  const CommandResult result =
      RunIris("calibrate --images " + frames_->path() + " --json " + out.File("calib.json"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const nlohmann::json truth = ReadJson(frames_->File("camera.json"));
  const nlohmann::json json = ReadJson(out.File("calib.json"));
  ASSERT_FALSE(json.is_discarded()) << result.output;
  EXPECT_EQ(json["model"], truth["model"]);
  for (const char* key : {"fx", "fy"}) {
    EXPECT_NEAR(json[key].get<double>(), truth[key].get<double>(), 0.005 * truth[key].get<double>())
        << key << "\n"
        << result.output;
  }
  for (const char* key : {"cx", "cy"}) {
    EXPECT_NEAR(json[key].get<double>(), truth[key].get<double>(), 5) << key << "\n"
                                                                      << result.output;
  }
  EXPECT_LT(json["rms_px"].get<double>(), 0.5) << result.output;
}

TEST_F(IrisCalibrateSim, SkipsACorruptImageWithTheReason) {
  TempDir dir;
  CopyFrames(6, dir);
  dir.File("frame_000099.png", "not a png");
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "frame_000099.png")) << result.output;
  EXPECT_TRUE(Contains(result.output, "rejected: cannot be read as an image")) << result.output;
  EXPECT_TRUE(Contains(result.output, "views    6 used, 1 rejected")) << result.output;
}

TEST_F(IrisCalibrateSim, SkipsAHugeImageSortedFirstWithTheReasonAndCalibratesTheRest) {
  TempDir dir;
  CopyFrames(6, dir);
  // 400 MP of zeros in ~400 KB, read before any frame (name order), and a
  // JPEG cut to 30%.
  const std::vector<uint8_t> huge = iris::testing::PngOfZeros(20000, 20000);
  std::ofstream(dir.File("a_huge.png"), std::ios::binary)
      .write(reinterpret_cast<const char*>(huge.data()), std::streamsize(huge.size()));
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", cv::imread(dir.File(FrameName(0))), jpeg));
  std::ofstream(dir.File("b_cut.jpg"), std::ios::binary)
      .write(reinterpret_cast<const char*>(jpeg.data()), std::streamsize(jpeg.size() * 3 / 10));
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "a_huge.png")) << result.output;
  EXPECT_TRUE(Contains(result.output, "rejected: too large: PNG declares 20000x20000 pixels"))
      << result.output;
  EXPECT_TRUE(Contains(result.output, "b_cut.jpg")) << result.output;
  EXPECT_TRUE(Contains(result.output, "Premature end of JPEG file")) << result.output;
  EXPECT_TRUE(Contains(result.output, "views    6 used, 2 rejected")) << result.output;
  // The limit is the user's to raise or lower.
  const CommandResult strict = RunIris("calibrate --images " + dir.path() + " --max-megapixels 1");
  EXPECT_EQ(strict.exit_code, 2) << strict.output;  // every frame (1.2 MP) skipped
  EXPECT_TRUE(Contains(strict.output, "over the limit of 1 MP")) << strict.output;
}

TEST_F(IrisCalibrateSim, WarnsAboutAnImageThatRepeatsAnother) {
  TempDir dir;
  CopyFrames(5, dir);
  fs::copy_file(dir.File(FrameName(2)), dir.File("frame_000002_copy.png"));
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "warning: frame_000002_copy.png nearly repeats " +
                                          FrameName(2) + " (the board moved 0% of the image"))
      << result.output;
  // The other frames are views of their own.
  size_t warnings = 0;
  for (size_t at = result.output.find("nearly repeats"); at != std::string::npos;
       at = result.output.find("nearly repeats", at + 1)) {
    ++warnings;
  }
  EXPECT_EQ(warnings, 1u) << result.output;
  // A warning only: the copy is calibrated with the others.
  EXPECT_TRUE(Contains(result.output, "views    6 used, 0 rejected")) << result.output;
}

TEST_F(IrisCalibrateSim, WritesJsonForAFileNameThatIsNotUtf8) {
  TempDir dir;
  CopyFrames(5, dir);
  // Latin-1 "é": a name Linux allows and JSON cannot hold as it is.
  fs::rename(dir.File(FrameName(3)), dir.File("frame_caf\xE9.png"));
  const CommandResult result =
      RunIris("calibrate --images " + dir.path() + " --json " + dir.File("calib.json"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  std::ifstream in(dir.File("calib.json"));
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(Contains(text, "\"frame_caf\\\\xE9.png\"")) << text;
}

TEST_F(IrisCalibrateSim, RefusesImagesOfDifferentSizes) {
  TempDir dir;
  CopyFrames(3, dir);
  cv::imwrite(dir.File("small.png"), cv::Mat::zeros(240, 320, CV_8UC1));
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.File("small.png") + " is 320x240")) << result.output;
  EXPECT_TRUE(Contains(result.output, "1280x960")) << result.output;
}

TEST_F(IrisCalibrateSim, RefusesOptionsTheModelDoesNotHave) {
  const CommandResult result = RunIris("calibrate --images " + frames_->path() + " --fix-k4");
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "model radtan5 has no k4")) << result.output;
  const CommandResult unknown =
      RunIris("calibrate --images " + frames_->path() + " --model fisheye9");
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_TRUE(Contains(unknown.output, "unknown camera model 'fisheye9'")) << unknown.output;
}

// The lens of a calib.json, as iris calibrate writes it.
geometry::Camera CameraFromJson(const nlohmann::json& json) {
  const absl::StatusOr<geometry::ModelId> model =
      geometry::ParseModelName(json.at("model").get<std::string>());
  EXPECT_TRUE(model.ok()) << json.dump();
  const absl::StatusOr<geometry::Camera> camera = geometry::Camera::Create(
      model.value_or(geometry::ModelId::kPinhole), json.at("width").get<int>(),
      json.at("height").get<int>(), json.at("fx").get<double>(), json.at("fy").get<double>(),
      json.at("cx").get<double>(), json.at("cy").get<double>(),
      json.at("distortion").get<std::vector<double>>());
  EXPECT_TRUE(camera.ok()) << json.dump();
  return camera.value_or(geometry::Camera{});
}

// A simulated image set as a user hands it to iris calibrate (frame_*.png
// and target.yaml in `dir`), with the frames and their truth kept here.
// Rendered in process rather than grabbed: frame n is view n of the scene on
// every run, whatever the load, where a free-running grab skips frames.
struct ImageSet {
  sim::SimScene scene;
  std::vector<iris::drivers::Frame> frames;
  std::vector<std::map<int, Eigen::Vector2d>> true_corners;  // per frame, by corner id
};

void RenderImageSet(const std::string& uri, int num_frames, const TempDir& dir, ImageSet* set) {
  const absl::StatusOr<iris::drivers::CameraUri> parsed = iris::drivers::ParseCameraUri(uri);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  absl::StatusOr<sim::SimScene> scene = sim::SceneFromUri(*parsed);
  ASSERT_TRUE(scene.ok()) << scene.status();
  set->scene = *std::move(scene);
  const absl::StatusOr<std::unique_ptr<sim::Renderer>> renderer = sim::Renderer::Create(set->scene);
  ASSERT_TRUE(renderer.ok()) << renderer.status();
  dir.File("target.yaml", geometry::TargetToYaml(set->scene.target));
  for (int i = 0; i < num_frames; ++i) {
    const iris::drivers::Frame frame =
        (*renderer)->Render(uint64_t(i), {set->scene.exposure_us, set->scene.gain_db});
    const cv::Mat grey(frame.height, frame.width, CV_8UC1, const_cast<uint8_t*>(frame.data.get()),
                       size_t(frame.stride));
    ASSERT_TRUE(cv::imwrite(dir.File(FrameName(i)), grey)) << dir.File(FrameName(i));
    std::map<int, Eigen::Vector2d> truth;
    for (const sim::CornerTruth& corner : sim::TruthForFrame(set->scene, uint64_t(i)).corners) {
      truth[corner.id] = Eigen::Vector2d(corner.pixel[0], corner.pixel[1]);
    }
    set->frames.push_back(frame);
    set->true_corners.push_back(std::move(truth));
  }
}

// Iris's detector on the frames of a set (the pixels of its PNGs), against
// their truth.
struct Detections {
  std::vector<calib::ViewObservations> views;                // where the board was found
  std::vector<std::map<int, Eigen::Vector2d>> true_corners;  // per view, by corner id
  std::vector<Eigen::Vector2d> seen;                         // true pixels of the corners found
  double sigma_px = 0;  // per-axis RMS error of the corners within 1 px of the truth
  int measured = 0;
  int gross = 0;  // corners more than 1 px off: outliers for the solver, not noise
};

Detections DetectAgainstTruth(const ImageSet& set) {
  Detections detections;
  double sum_squared = 0;
  for (size_t i = 0; i < set.frames.size(); ++i) {
    const iris::drivers::Frame& frame = set.frames[i];
    absl::StatusOr<calib::TargetDetection> found = calib::DetectTarget(
        set.scene.target,
        calib::GreyImage{frame.width, frame.height, frame.stride, frame.data.get()});
    if (!found.ok()) continue;
    const std::map<int, Eigen::Vector2d>& truth = set.true_corners[i];
    for (const calib::CornerObservation& corner : found->corners) {
      const Eigen::Vector2d& true_pixel = truth.at(corner.corner_id);
      detections.seen.push_back(true_pixel);
      const double error = (corner.pixel - true_pixel).norm();
      if (error > 1) {
        ++detections.gross;
      } else {
        sum_squared += error * error;
        ++detections.measured;
      }
    }
    detections.views.push_back({FrameName(int(i)), std::move(found->corners)});
    detections.true_corners.push_back(truth);
  }
  detections.sigma_px = std::sqrt(sum_squared / std::max(detections.measured, 1) / 2);
  return detections;
}

// Mean covered-region projection error of Iris's solver on the detected
// views' true corners plus N(0, sigma^2) per axis, over `draws` draws; the
// noise of set `seed` is independent of every other set's. 0 on failure.
double NoiseFloor(const geometry::TargetSpec& target, const geometry::Camera& truth,
                  const Detections& detections, const calib::SupportedRegion& covered,
                  uint64_t seed, int draws) {
  calib::CalibrationOptions options;  // iris calibrate's, for the model
  options.model = truth.model;
  options.compute_covariance = false;
  double floor = 0;
  for (int draw = 0; draw < draws; ++draw) {
    std::seed_seq seeds{uint32_t(seed), uint32_t(draw)};
    std::mt19937 rng(seeds);
    std::normal_distribution<double> noise(0.0, detections.sigma_px);
    std::vector<calib::ViewObservations> noisy = detections.views;
    for (size_t v = 0; v < noisy.size(); ++v) {
      for (calib::CornerObservation& corner : noisy[v].corners) {
        corner.pixel = detections.true_corners[v].at(corner.corner_id) +
                       Eigen::Vector2d(noise(rng), noise(rng));
      }
    }
    const absl::StatusOr<calib::CalibrationResult> solved =
        calib::Calibrate(target, noisy, truth.width, truth.height, options);
    EXPECT_TRUE(solved.ok()) << solved.status();
    if (!solved.ok()) return 0;
    const absl::StatusOr<calib::ModelDifference> difference =
        calib::CompareModels(truth, solved->camera, covered);
    EXPECT_TRUE(difference.ok()) << difference.status();
    if (!difference.ok()) return 0;
    floor += difference->inside_rms_px / draws;
  }
  return floor;
}

// One set's covered-region projection errors: iris calibrate's and the
// floor's, with what they rest on.
struct FloorComparison {
  double iris_px = 0;
  double floor_px = 0;
  double sigma_px = 0;
  double covered_fraction = 0;
  int views = 0;
  int gross = 0;
};

void CompareWithTheFloor(uint64_t seed, int num_frames, int draws, FloorComparison* comparison) {
  // Half the size and focal length of the fixture's camera (the same field
  // of view and distortion): a quarter of the pixels to render and detect.
  const std::string uri =
      "sim:checkerboard?motion=jump&width=640&height=480&fx=450&fy=450&blur=0.7&noise=2&seed=" +
      std::to_string(seed);
  TempDir dir("iris_calibrate_floor");
  ImageSet set;
  ASSERT_NO_FATAL_FAILURE(RenderImageSet(uri, num_frames, dir, &set));
  const CommandResult result =
      RunIris("calibrate --images " + dir.path() + " --json " + dir.File("calib.json"));
  ASSERT_EQ(result.exit_code, 0) << uri << "\n" << result.output;
  const geometry::Camera& truth = set.scene.camera;
  const geometry::Camera estimate = CameraFromJson(ReadJson(dir.File("calib.json")));
  ASSERT_EQ(estimate.model, truth.model) << result.output;

  const Detections detections = DetectAgainstTruth(set);
  ASSERT_GE(detections.views.size(), size_t(num_frames) * 3 / 4) << uri;
  ASSERT_GT(detections.measured, 0) << uri;
  const calib::SupportedRegion covered = calib::SupportedRegionOf(detections.seen, truth);
  const absl::StatusOr<calib::ModelDifference> iris =
      calib::CompareModels(truth, estimate, covered);
  ASSERT_TRUE(iris.ok()) << iris.status();
  comparison->iris_px = iris->inside_rms_px;
  comparison->floor_px = NoiseFloor(set.scene.target, truth, detections, covered, seed, draws);
  ASSERT_GT(comparison->floor_px, 0) << uri;
  comparison->sigma_px = detections.sigma_px;
  comparison->covered_fraction = covered.area_fraction;
  comparison->views = int(detections.views.size());
  comparison->gross = detections.gross;
}

// Acceptance: over the part of the image the views cover, the lens that
// `iris calibrate` recovers is within 1.2x of the noise floor, i.e. of what
// Iris's solver makes of the same views' true corners plus Gaussian noise at
// the detector's accuracy, measured on the same images.
//
// WARNING: one calibration's error is a single draw of a widely spread
// quantity (coefficient of variation ~0.45 over noise draws at the floor:
// even the floor's own draws exceed 1.2x their mean a quarter of the time),
// so one set cannot show it. The criterion is on expected values: the mean
// error over a fixed list of sets against the mean floor. The seeds are
// 1..kSets, chosen before any result; do not pick them by outcome.
TEST(IrisCalibrateNoiseFloor,
     MeanProjectionErrorOverTheCoveredImageIsWithinTwentyPercentOfTheFloor) {
  constexpr int kSets = 20;
  constexpr int kFrames = 20;
  // Per set. The criterion divides by the mean over all kSets * kDraws
  // draws, good to ~3% (CV 0.45 / sqrt(200)); more draws cost time for little.
  constexpr int kDraws = 10;
  double iris_sum = 0;
  double floor_sum = 0;
  std::string ratios;
  for (uint64_t seed = 1; seed <= kSets; ++seed) {
    FloorComparison set;
    ASSERT_NO_FATAL_FAILURE(CompareWithTheFloor(seed, kFrames, kDraws, &set)) << "seed " << seed;
    iris_sum += set.iris_px;
    floor_sum += set.floor_px;
    char line[200];
    std::snprintf(line, sizeof(line),
                  "seed %2d: %2d views, covered %2.0f%%, detector sigma %.4f px, %d gross; "
                  "iris %.4f px, floor %.4f px, ratio %.2f\n",
                  int(seed), set.views, 100 * set.covered_fraction, set.sigma_px, set.gross,
                  set.iris_px, set.floor_px, set.iris_px / set.floor_px);
    std::cout << line;
    std::snprintf(line, sizeof(line), " %.2f", set.iris_px / set.floor_px);
    ratios += line;
  }
  const double ratio = iris_sum / floor_sum;
  std::cout << "mean iris / mean floor over " << kSets << " sets: " << ratio << "\n";
  RecordProperty("covered_ratio_to_floor", std::to_string(ratio));
  RecordProperty("covered_ratio_to_floor_per_set", ratios);
  EXPECT_LE(ratio, 1.2) << "mean covered-region error over " << kSets << " sets: iris calibrate "
                        << iris_sum / kSets << " px RMS, noise floor " << floor_sum / kSets
                        << " px; per set:" << ratios;
}

TEST(IrisCalibrate, MissingFolderIsNamed) {
  const CommandResult result = RunIris("calibrate --images /nonexistent/iris/frames");
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "/nonexistent/iris/frames: no such folder")) << result.output;
}

TEST(IrisCalibrate, EmptyFolderIsNamed) {
  TempDir dir;
  dir.File("target.yaml", kCheckerboard9x6);
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.path() + ": no images")) << result.output;
}

TEST(IrisCalibrate, MalformedTargetIsNamed) {
  TempDir dir;
  dir.File("target.yaml", "target_type: checkerboard\ntargetCols: nine\n");
  const CommandResult result = RunIris(std::string("calibrate --target ") +
                                       dir.File("target.yaml") + " --images " + kRealImages);
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "target " + dir.File("target.yaml"))) << result.output;
}

TEST(IrisCalibrate, AbsurdTargetIsRefusedBeforeTheImagesAreRead) {
  TempDir dir;
  dir.File("target.yaml",
           "target_type: checkerboard\ntargetCols: 100000\ntargetRows: 6\n"
           "rowSpacingMeters: 0.025\ncolSpacingMeters: 0.025\n");
  const CommandResult result = RunIris(std::string("calibrate --target ") +
                                       dir.File("target.yaml") + " --images " + kRealImages);
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "'targetCols' is 100000: expected 2..1000 inner corners"))
      << result.output;
  EXPECT_FALSE(Contains(result.output, "detecting")) << result.output;
}

TEST(IrisCalibrate, MissingTargetSaysWhereItLooked) {
  TempDir dir;
  cv::imwrite(dir.File("a.png"), cv::Mat::zeros(48, 64, CV_8UC1));
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.File("target.yaml") + " does not exist"))
      << result.output;
}

TEST(IrisCalibrate, TooFewUsableViewsListsTheReasons) {
  TempDir dir;
  dir.File("target.yaml", kCheckerboard9x6);
  cv::imwrite(dir.File("blank1.png"), cv::Mat::zeros(240, 320, CV_8UC1));
  cv::imwrite(dir.File("blank2.png"), cv::Mat(240, 320, CV_8UC1, cv::Scalar(128)));
  const CommandResult result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "too few usable views")) << result.output;
  EXPECT_TRUE(Contains(result.output, "blank1.png: no checkerboard")) << result.output;
}

TEST(IrisCalibrate, MissingOutputFolderIsCaughtBeforeTheWork) {
  TempDir dir;
  dir.File("target.yaml", kCheckerboard9x6);
  const CommandResult result =
      RunIris("calibrate --target " + dir.File("target.yaml") + " --images " + kRealImages +
              " --out " + dir.File("no/such/calib.yaml"));
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "does not exist")) << result.output;
  EXPECT_FALSE(Contains(result.output, "detecting")) << result.output;
}

}  // namespace
