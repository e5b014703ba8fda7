#include "iris/sim/scene.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "iris/drivers/camera_uri.h"
#include "iris/sim/renderer.h"

namespace iris::sim {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

absl::StatusOr<SimScene> Scene(const std::string& uri_text) {
  auto uri = drivers::ParseCameraUri(uri_text);
  if (!uri.ok()) return uri.status();
  return SceneFromUri(*uri);
}

class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "iris_scene_test_XXXXXX").string();
    path_ = mkdtemp(pattern.data());
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string Write(const std::string& name, const std::string& text) const {
    const std::string path = (fs::path(path_) / name).string();
    std::ofstream(path) << text;
    return path;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// The error of `uri`, which must be InvalidArgument.
std::string InvalidArgumentMessage(const std::string& uri) {
  auto scene = Scene(uri);
  EXPECT_FALSE(scene.ok()) << uri;
  if (scene.ok()) return "";
  EXPECT_EQ(scene.status().code(), absl::StatusCode::kInvalidArgument) << scene.status();
  return std::string(scene.status().message());
}

TEST(SceneFromUri, CheckerboardDefaults) {
  auto scene = Scene("sim:checkerboard");
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->name, "checkerboard");
  const geometry::Camera& camera = scene->camera;
  EXPECT_EQ(camera.width, 1280);
  EXPECT_EQ(camera.height, 960);
  EXPECT_EQ(camera.model, geometry::ModelId::kRadTan5);
  EXPECT_EQ(camera.params[0], 900);
  EXPECT_EQ(camera.params[1], 900);
  EXPECT_EQ(camera.params[2], 639.5);
  EXPECT_EQ(camera.params[3], 479.5);
  const std::vector<double> dist(camera.Distortion().begin(), camera.Distortion().end());
  EXPECT_EQ(dist, (std::vector<double>{-0.12, 0.03, 0, 0, 0}));
  ASSERT_TRUE(scene->target.IsCheckerboard());
  const auto& cb = std::get<geometry::CheckerboardSpec>(scene->target.board);
  EXPECT_EQ(cb.cols, 9);
  EXPECT_EQ(cb.rows, 6);
  EXPECT_EQ(cb.row_spacing_m, 0.03);
  EXPECT_EQ(cb.col_spacing_m, 0.03);
  EXPECT_EQ(scene->format, drivers::PixelFormat::kMono8);
  EXPECT_EQ(scene->fps, 30);
  EXPECT_EQ(scene->seed, 1u);
  EXPECT_EQ(scene->hold_frames, 1);
  EXPECT_TRUE(scene->views.full_board);
  EXPECT_TRUE(scene->scripted_cam_from_board.empty());
  EXPECT_EQ(scene->disconnect_after_frames, 0);
}

TEST(SceneFromUri, AprilGridDefaultIsKalibrsSixBySix) {
  auto scene = Scene("sim:aprilgrid");
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_TRUE(scene->target.IsAprilGrid());
  const auto& grid = std::get<geometry::AprilGridSpec>(scene->target.board);
  EXPECT_EQ(grid.tag_cols, 6);
  EXPECT_EQ(grid.tag_rows, 6);
  EXPECT_EQ(grid.tag_size_m, 0.04);
  EXPECT_EQ(grid.tag_spacing, 0.3);
  EXPECT_EQ(grid.border_bits, 2);
  EXPECT_TRUE(scene->corner_squares);
}

TEST(SceneFromUri, CharucoDefaultIsOpenCvsTutorialBoard) {
  auto scene = Scene("sim:charuco");
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_TRUE(scene->target.IsCharuco());
  const auto& board = std::get<geometry::CharucoSpec>(scene->target.board);
  EXPECT_EQ(board.squares_x, 5);
  EXPECT_EQ(board.squares_y, 7);
  EXPECT_EQ(board.square_size_m, 0.04);
  EXPECT_EQ(board.marker_size_m, 0.02);
  EXPECT_EQ(board.dictionary, "DICT_6X6_250");
  EXPECT_FALSE(board.legacy_pattern);
}

TEST(SceneFromUri, ACharucoTargetFileReplacesTheBuiltInBoard) {
  const std::string path = ::testing::TempDir() + "/charuco_target.yaml";
  {
    std::ofstream out(path);
    out << "target_type: charuco\nsquaresX: 8\nsquaresY: 6\nsquareSizeMeters: 0.03\n"
           "markerSizeMeters: 0.022\ndictionary: DICT_5X5_100\nlegacyPattern: true\n";
  }
  auto scene = Scene("sim:checkerboard?target=" + path);
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_TRUE(scene->target.IsCharuco());
  const auto& board = std::get<geometry::CharucoSpec>(scene->target.board);
  EXPECT_EQ(board.squares_x, 8);
  EXPECT_EQ(board.dictionary, "DICT_5X5_100");
  EXPECT_TRUE(board.legacy_pattern);
}

TEST(SceneFromUri, DefaultDistortionFollowsTheModel) {
  auto kb4 = Scene("sim:checkerboard?model=kb4");
  ASSERT_TRUE(kb4.ok()) << kb4.status();
  EXPECT_EQ(kb4->camera.model, geometry::ModelId::kKannalaBrandt4);
  EXPECT_EQ(kb4->camera.Distortion().size(), 4u);
  auto pinhole = Scene("sim:checkerboard?model=pinhole");
  ASSERT_TRUE(pinhole.ok()) << pinhole.status();
  EXPECT_TRUE(pinhole->camera.Distortion().empty());
  auto cx = Scene("sim:checkerboard?width=640&height=480");
  ASSERT_TRUE(cx.ok());
  EXPECT_EQ(cx->camera.params[2], 319.5);
  EXPECT_EQ(cx->camera.params[3], 239.5);
}

TEST(SceneFromUri, ParsesEveryKey) {
  TempDir dir;
  const std::string target = dir.Write("target.yaml",
                                       "target_type: aprilgrid\ntagCols: 4\ntagRows: 3\n"
                                       "tagSize: 0.05\ntagSpacing: 0.25\ntagBorderBits: 1\n");
  auto scene = Scene(
      "sim:checkerboard?width=800&height=600&fx=700&fy=710&cx=401&cy=299&model=kb4"
      "&dist=0.1,0.01,-0.002,0.0003&target=" +
      target +
      "&format=mono16&fps=15&blur=0.8&noise=2.5&shot_noise=0&full_well=9000&vignetting=0.3"
      "&exposure_us=5000&gain_db=3&white=200&black=20&background=0.6&seed=18446744073709551615"
      "&hold=4&supersample=6&max_tilt=30&max_roll=10&full_board=0&min_distance=0.4"
      "&max_distance=0.9&disconnect_after=7&corner_squares=0");
  ASSERT_TRUE(scene.ok()) << scene.status();
  const geometry::Camera& camera = scene->camera;
  EXPECT_EQ(camera.width, 800);
  EXPECT_EQ(camera.height, 600);
  EXPECT_EQ(camera.model, geometry::ModelId::kKannalaBrandt4);
  EXPECT_EQ(camera.params[0], 700);
  EXPECT_EQ(camera.params[1], 710);
  EXPECT_EQ(camera.params[2], 401);
  EXPECT_EQ(camera.params[3], 299);
  EXPECT_EQ(camera.params[4], 0.1);
  EXPECT_EQ(camera.params[7], 0.0003);
  ASSERT_TRUE(scene->target.IsAprilGrid());
  const auto& grid = std::get<geometry::AprilGridSpec>(scene->target.board);
  EXPECT_EQ(grid.tag_cols, 4);
  EXPECT_EQ(grid.tag_rows, 3);
  EXPECT_EQ(grid.border_bits, 1);
  EXPECT_EQ(scene->format, drivers::PixelFormat::kMono16);
  EXPECT_EQ(scene->fps, 15);
  EXPECT_EQ(scene->blur_sigma_px, 0.8);
  EXPECT_EQ(scene->read_noise, 2.5);
  EXPECT_FALSE(scene->shot_noise);
  EXPECT_EQ(scene->full_well, 9000);
  EXPECT_EQ(scene->vignetting, 0.3);
  EXPECT_EQ(scene->exposure_us, 5000);
  EXPECT_EQ(scene->gain_db, 3);
  EXPECT_EQ(scene->white, 200);
  EXPECT_EQ(scene->black, 20);
  EXPECT_EQ(scene->background, 0.6);
  EXPECT_EQ(scene->seed, 18446744073709551615u);
  EXPECT_EQ(scene->hold_frames, 4);
  EXPECT_EQ(scene->supersample, 6);
  EXPECT_EQ(scene->views.max_tilt_deg, 30);
  EXPECT_EQ(scene->views.max_roll_deg, 10);
  EXPECT_FALSE(scene->views.full_board);
  EXPECT_EQ(scene->views.min_distance_m, 0.4);
  EXPECT_EQ(scene->views.max_distance_m, 0.9);
  EXPECT_EQ(scene->disconnect_after_frames, 7);
  EXPECT_FALSE(scene->corner_squares);
}

TEST(SceneFromUri, BoardMovesSmoothlyByDefaultAndHoldMeansJumping) {
  const auto smooth = Scene("sim:checkerboard");
  ASSERT_TRUE(smooth.ok()) << smooth.status();
  EXPECT_EQ(smooth->motion, SimScene::Motion::kSmooth);
  EXPECT_EQ(smooth->pause_s, 1);
  EXPECT_EQ(smooth->move_s, 1);
  const auto held = Scene("sim:checkerboard?hold=3");
  ASSERT_TRUE(held.ok()) << held.status();
  EXPECT_EQ(held->motion, SimScene::Motion::kJump);
  EXPECT_EQ(held->hold_frames, 3);
  const auto jump = Scene("sim:checkerboard?motion=jump");
  ASSERT_TRUE(jump.ok()) << jump.status();
  EXPECT_EQ(jump->motion, SimScene::Motion::kJump);
  EXPECT_EQ(jump->hold_frames, 1);
  const auto slow = Scene("sim:checkerboard?motion=smooth&pause=2.5&move=0.5");
  ASSERT_TRUE(slow.ok()) << slow.status();
  EXPECT_EQ(slow->motion, SimScene::Motion::kSmooth);
  EXPECT_EQ(slow->pause_s, 2.5);
  EXPECT_EQ(slow->move_s, 0.5);
}

TEST(SceneFromUri, UnknownKeyListsTheKnownOnes) {
  const std::string message = InvalidArgumentMessage("sim:checkerboard?fxx=900");
  EXPECT_THAT(message, HasSubstr("fxx"));
  EXPECT_THAT(message, HasSubstr("known keys"));
  EXPECT_THAT(message, HasSubstr("fx, fy"));
  EXPECT_THAT(message, HasSubstr("disconnect_after"));
}

TEST(SceneFromUri, BadValuesNameTheKeyTheValueAndWhatIsExpected) {
  struct Case {
    const char* query;
    const char* mentions;
  };
  for (const Case& c : std::initializer_list<Case>{
           {"fx=abc", "'fx=abc': expected a focal length"},
           {"fx=-3", "'fx=-3': expected"},
           {"fy=nan", "'fy=nan'"},
           {"width=0", "'width=0': expected an image width"},
           {"height=12.5", "'height=12.5'"},
           {"cx=5000", "'cx=5000': expected a principal point inside the image, 0..1279"},
           {"model=fisheye2", "'model=fisheye2': expected pinhole, radtan5, radtan8 or kb4"},
           {"format=rgb9", "mono8"},
           {"fps=0", "'fps=0': expected frames per second in 0.1..240"},
           {"blur=-1", "'blur=-1'"},
           {"noise=x", "'noise=x'"},
           {"shot_noise=2", "'shot_noise=2': expected 0 or 1"},
           {"vignetting=1.5", "'vignetting=1.5'"},
           {"exposure_us=1", "'exposure_us=1': expected an exposure of 10..1000000 us"},
           {"gain_db=30", "'gain_db=30'"},
           {"seed=-1", "'seed=-1': expected an unsigned whole number"},
           {"hold=0", "'hold=0'"},
           {"supersample=99", "'supersample=99'"},
           {"max_tilt=100", "'max_tilt=100'"},
           {"full_board=yes", "'full_board=yes': expected 0 or 1"},
           {"min_distance=2&max_distance=1", "at least min_distance"},
           {"black=240", "darker than white"},
           {"disconnect_after=-2", "'disconnect_after=-2'"},
           {"motion=wave", "'motion=wave': expected smooth or jump"},
           {"pause=0", "'pause=0': expected a pause of 0.001..3600 s"},
           {"move=-1", "'move=-1'"},
       }) {
    const std::string message = InvalidArgumentMessage(std::string("sim:checkerboard?") + c.query);
    EXPECT_THAT(message, HasSubstr(c.mentions)) << c.query;
  }
}

TEST(SceneFromUri, DistortionCountMustMatchTheModel) {
  EXPECT_THAT(InvalidArgumentMessage("sim:checkerboard?model=kb4&dist=0.1,0,0,0,0"),
              HasSubstr("'dist=0.1,0,0,0,0': expected 4 comma-separated numbers for model kb4"));
  EXPECT_THAT(InvalidArgumentMessage("sim:checkerboard?dist=-0.2,0.1"),
              HasSubstr("5 comma-separated numbers for model radtan5"));
  EXPECT_THAT(InvalidArgumentMessage("sim:checkerboard?model=pinhole&dist=0.1"),
              HasSubstr("0 comma-separated numbers"));
  EXPECT_THAT(InvalidArgumentMessage("sim:checkerboard?dist=a,b,c,d,e"), HasSubstr("'dist="));
}

TEST(SceneFromUri, MissingTargetFileIsInvalidArgumentNamingThePath) {
  TempDir dir;
  const std::string missing = (fs::path(dir.path()) / "nope.yaml").string();
  const std::string message = InvalidArgumentMessage("sim:checkerboard?target=" + missing);
  EXPECT_THAT(message, HasSubstr("target="));
  EXPECT_THAT(message, HasSubstr(missing));
}

TEST(SceneFromUri, MalformedTargetIsInvalidArgumentSayingWhatIsWrong) {
  TempDir dir;
  const std::string no_size =
      dir.Write("a.yaml", "target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSpacing: 0.3\n");
  EXPECT_THAT(InvalidArgumentMessage("sim:aprilgrid?target=" + no_size), HasSubstr("tagSize"));
  const std::string circles = dir.Write("b.yaml", "target_type: circles\n");
  EXPECT_THAT(InvalidArgumentMessage("sim:aprilgrid?target=" + circles), HasSubstr("circles"));
  const std::string not_yaml = dir.Write("c.yaml", "target_type: [unclosed\n");
  EXPECT_THAT(InvalidArgumentMessage("sim:aprilgrid?target=" + not_yaml), HasSubstr("YAML"));
}

constexpr const char* kSceneYaml = R"(
width: 640
height: 480
fx: 500
fy: 500
model: radtan5
dist: [-0.2, 0.05, 0, 0, 0]
seed: 9
target:
  target_type: checkerboard
  targetCols: 7
  targetRows: 5
  rowSpacingMeters: 0.02
  colSpacingMeters: 0.025
poses:
  - {angle_axis: [0, 0, 0], translation: [-0.075, -0.04, 0.4]}
  - {angle_axis: [0.2, -0.1, 0.05], translation: [-0.07, -0.05, 0.45]}
)";

TEST(LoadSceneYaml, ReadsKeysInlineTargetAndScriptedPoses) {
  TempDir dir;
  const std::string path = dir.Write("lab.yaml", kSceneYaml);
  auto scene = LoadSceneYaml(path);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->camera.width, 640);
  EXPECT_EQ(scene->camera.params[0], 500);
  EXPECT_EQ(scene->camera.params[4], -0.2);
  EXPECT_EQ(scene->seed, 9u);
  const auto& cb = std::get<geometry::CheckerboardSpec>(scene->target.board);
  EXPECT_EQ(cb.cols, 7);
  EXPECT_EQ(cb.col_spacing_m, 0.025);
  ASSERT_EQ(scene->scripted_cam_from_board.size(), 2u);
  EXPECT_EQ(scene->scripted_cam_from_board[1].translation,
            (std::array<double, 3>{-0.07, -0.05, 0.45}));
  // Frame n shows poses[n % 2].
  const auto pose = [&](uint64_t n) { return CamFromBoardForFrame(*scene, n); };
  EXPECT_EQ(pose(0).translation, scene->scripted_cam_from_board[0].translation);
  EXPECT_EQ(pose(3).rotation, scene->scripted_cam_from_board[1].rotation);
  EXPECT_EQ(pose(4).translation, scene->scripted_cam_from_board[0].translation);
  // The identity pose puts corner 0 at the principal point minus the offset.
  const FrameTruth truth = TruthForFrame(*scene, 0);
  EXPECT_EQ(int(truth.corners.size()), 35);
}

TEST(SceneFromUri, AFilePathOpensTheSceneFileAndQueryKeysOverrideIt) {
  TempDir dir;
  dir.Write("board.yaml",
            "target_type: aprilgrid\ntagCols: 3\ntagRows: 2\ntagSize: 0.05\ntagSpacing: 0.3\n");
  const std::string path = dir.Write("scene.yaml", "fx: 600\nseed: 4\ntarget: board.yaml\n");
  auto scene = Scene("sim:" + path + "?seed=5");
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->camera.params[0], 600);
  EXPECT_EQ(scene->seed, 5u);
  ASSERT_TRUE(scene->target.IsAprilGrid());  // resolved next to the scene file
  EXPECT_EQ(std::get<geometry::AprilGridSpec>(scene->target.board).tag_cols, 3);
  EXPECT_THAT(InvalidArgumentMessage("sim:" + path + "?bogus=1"), HasSubstr("bogus"));
}

TEST(LoadSceneYaml, ErrorsNameTheFileAndTheProblem) {
  TempDir dir;
  auto missing = LoadSceneYaml((fs::path(dir.path()) / "absent.yaml").string());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);

  struct Case {
    const char* yaml;
    const char* mentions;
  };
  for (const Case& c : std::initializer_list<Case>{
           {"fx: 500\nfocal: 3\n", "unknown key 'focal'"},
           {"fx: banana\n", "'fx=banana'"},
           {"poses: [{angle_axis: [0, 0], translation: [0, 0, 1]}]\n",
            "poses[0].angle_axis: expected a list of 3 numbers"},
           {"poses: [{angle_axis: [0, 0, 0], translation: [0, 0, 1], scale: 2}]\n",
            "unknown key 'scale'"},
           {"poses: 3\n", "'poses' must be a list"},
           {"target: {target_type: checkerboard, targetCols: 7}\n", "targetRows"},
           {"target: missing.yaml\n", "missing.yaml"},
           {"width: [1, 2]\n", "'width' must be a single value"},
           {"- just\n- a list\n", "expected a mapping"},
       }) {
    const std::string path = dir.Write("bad.yaml", c.yaml);
    auto scene = LoadSceneYaml(path);
    ASSERT_FALSE(scene.ok()) << c.yaml;
    EXPECT_EQ(scene.status().code(), absl::StatusCode::kInvalidArgument) << scene.status();
    EXPECT_THAT(std::string(scene.status().message()), HasSubstr(c.mentions)) << c.yaml;
    EXPECT_THAT(std::string(scene.status().message()), HasSubstr("bad.yaml")) << c.yaml;
  }
}

}  // namespace
}  // namespace iris::sim
