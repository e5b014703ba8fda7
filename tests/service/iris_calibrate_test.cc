// Runs `iris calibrate` as a user would: on OpenCV's real sample images, on
// frames `iris grab` saved from the simulator (against its ground truth), and
// on the bad inputs a user will hand it.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

namespace {

namespace fs = std::filesystem;

constexpr char kRealImages[] = "../shared/data/opencv-chessboard-left";

struct Result {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

Result RunIris(const std::string& args) {
  const std::string command = std::string(IRIS_CLI_PATH) + " " + args + " 2>&1";
  Result result;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  std::array<char, 4096> chunk;
  size_t n;
  while ((n = fread(chunk.data(), 1, chunk.size(), pipe)) > 0)
    result.output.append(chunk.data(), n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

class TempDir {
 public:
  TempDir() {
    char pattern[] = "/tmp/iris_calibrate_test_XXXXXX";
    path_ = mkdtemp(pattern);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string File(const std::string& name) const { return path_ + "/" + name; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

constexpr char kCheckerboard9x6[] =
    "target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 0.025\n"
    "colSpacingMeters: 0.025\n";

TEST(IrisCalibrate, CalibratesOpenCvsSampleImagesLikeOpenCv) {
  TempDir dir;
  WriteText(dir.File("target.yaml"), kCheckerboard9x6);
  const Result result = RunIris("calibrate --target " + dir.File("target.yaml") + " --images " +
                                kRealImages + " --out " + dir.File("calib.yaml") + " --json " +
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
  // OpenCV 4.6 on the same images (../shared/data/README.md): fx 536.07,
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

// One `iris grab` of the simulated checkerboard camera, shared by the tests
// below: 20 frames with ground truth (camera.json) and target.yaml.
class IrisCalibrateSim : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    frames_ = new TempDir;
    grab_ =
        new Result(RunIris("grab 'sim:checkerboard?blur=0.7&noise=2&seed=5&fps=60' --count 20 "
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
      const std::string name =
          "frame_" + std::string(6 - std::to_string(i).size(), '0') + std::to_string(i) + ".png";
      fs::copy_file(frames_->File(name), to.File(name));
    }
    fs::copy_file(frames_->File("target.yaml"), to.File("target.yaml"));
  }

  static TempDir* frames_;
  static Result* grab_;
};

TempDir* IrisCalibrateSim::frames_ = nullptr;
Result* IrisCalibrateSim::grab_ = nullptr;

TEST_F(IrisCalibrateSim, RecoversTheTrueLens) {
  TempDir out;
  // No --target: the folder's target.yaml, as iris grab wrote it.
  const Result result =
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
  WriteText(dir.File("frame_000099.png"), "not a png");
  const Result result = RunIris("calibrate --images " + dir.path());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_TRUE(Contains(result.output, "frame_000099.png")) << result.output;
  EXPECT_TRUE(Contains(result.output, "rejected: cannot be read as an image")) << result.output;
  EXPECT_TRUE(Contains(result.output, "views    6 used, 1 rejected")) << result.output;
}

TEST_F(IrisCalibrateSim, RefusesImagesOfDifferentSizes) {
  TempDir dir;
  CopyFrames(3, dir);
  cv::imwrite(dir.File("small.png"), cv::Mat::zeros(240, 320, CV_8UC1));
  const Result result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.File("small.png") + " is 320x240")) << result.output;
  EXPECT_TRUE(Contains(result.output, "1280x960")) << result.output;
}

TEST_F(IrisCalibrateSim, RefusesOptionsTheModelDoesNotHave) {
  const Result result = RunIris("calibrate --images " + frames_->path() + " --fix-k4");
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "model radtan5 has no k4")) << result.output;
  const Result unknown = RunIris("calibrate --images " + frames_->path() + " --model fisheye9");
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_TRUE(Contains(unknown.output, "unknown camera model 'fisheye9'")) << unknown.output;
}

TEST(IrisCalibrate, MissingFolderIsNamed) {
  const Result result = RunIris("calibrate --images /nonexistent/iris/frames");
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "/nonexistent/iris/frames: no such folder")) << result.output;
}

TEST(IrisCalibrate, EmptyFolderIsNamed) {
  TempDir dir;
  WriteText(dir.File("target.yaml"), kCheckerboard9x6);
  const Result result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.path() + ": no images")) << result.output;
}

TEST(IrisCalibrate, MalformedTargetIsNamed) {
  TempDir dir;
  WriteText(dir.File("target.yaml"), "target_type: checkerboard\ntargetCols: nine\n");
  const Result result = RunIris(std::string("calibrate --target ") + dir.File("target.yaml") +
                                " --images " + kRealImages);
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "target " + dir.File("target.yaml"))) << result.output;
}

TEST(IrisCalibrate, MissingTargetSaysWhereItLooked) {
  TempDir dir;
  cv::imwrite(dir.File("a.png"), cv::Mat::zeros(48, 64, CV_8UC1));
  const Result result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, dir.File("target.yaml") + " does not exist"))
      << result.output;
}

TEST(IrisCalibrate, TooFewUsableViewsListsTheReasons) {
  TempDir dir;
  WriteText(dir.File("target.yaml"), kCheckerboard9x6);
  cv::imwrite(dir.File("blank1.png"), cv::Mat::zeros(240, 320, CV_8UC1));
  cv::imwrite(dir.File("blank2.png"), cv::Mat(240, 320, CV_8UC1, cv::Scalar(128)));
  const Result result = RunIris("calibrate --images " + dir.path());
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "too few usable views")) << result.output;
  EXPECT_TRUE(Contains(result.output, "blank1.png: no checkerboard")) << result.output;
}

TEST(IrisCalibrate, MissingOutputFolderIsCaughtBeforeTheWork) {
  TempDir dir;
  WriteText(dir.File("target.yaml"), kCheckerboard9x6);
  const Result result = RunIris("calibrate --target " + dir.File("target.yaml") + " --images " +
                                kRealImages + " --out " + dir.File("no/such/calib.yaml"));
  EXPECT_EQ(result.exit_code, 2) << result.output;
  EXPECT_TRUE(Contains(result.output, "does not exist")) << result.output;
  EXPECT_FALSE(Contains(result.output, "detecting")) << result.output;
}

}  // namespace
