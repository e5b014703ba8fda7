// Runs the `iris` binary as a user would and checks what it prints and writes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using iris::test_support::CommandResult;

CommandResult RunIris(const std::string& args) {
  return iris::test_support::RunCommand(std::string(IRIS_CLI_PATH) + " " + args);
}

using iris::test_support::TempDir;

TEST(IrisList, ShowsTheSimulatedCameras) {
  const CommandResult result = RunIris("list");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("sim:checkerboard"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("backend sim"), std::string::npos) << result.output;
}

TEST(IrisList, JsonIsParseableAndNamesBackends) {
  const CommandResult result = RunIris("list --json 2>/dev/null");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const auto json = nlohmann::json::parse(result.output);
  ASSERT_TRUE(json.is_array());
  ASSERT_FALSE(json.empty());
  EXPECT_EQ(json[0]["backend"], "sim");
  EXPECT_FALSE(json[0]["formats"].empty());
}

TEST(IrisGrab, SavesFramesAndGroundTruthFromTheSimulator) {
  TempDir dir;
  const CommandResult result = RunIris(
      "grab 'sim:checkerboard?motion=jump&width=640&height=480&fx=500&fy=500&fps=60&seed=3' "
      "--count 3 --out " +
      dir.path());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("saved   3 frame(s)"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("drops"), std::string::npos) << result.output;

  const cv::Mat image = cv::imread(dir.path() + "/frame_000002.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 640);
  EXPECT_EQ(image.rows, 480);
  EXPECT_EQ(image.channels(), 1);

  std::ifstream camera_file(dir.path() + "/camera.json");
  const auto camera = nlohmann::json::parse(camera_file);
  EXPECT_EQ(camera["fx"], 500.0);
  EXPECT_EQ(camera["model"], "radtan5");

  std::ifstream truth_file(dir.path() + "/frame_000000.json");
  const auto truth = nlohmann::json::parse(truth_file);
  // The default checkerboard has 9x6 inner corners, all in view.
  EXPECT_EQ(truth["corners"].size(), 54u);
  for (const auto& corner : truth["corners"]) {
    EXPECT_GE(corner["x"].get<double>(), -0.5);
    EXPECT_LE(corner["x"].get<double>(), 639.5);
  }
  EXPECT_TRUE(fs::exists(dir.path() + "/target.yaml"));
}

TEST(IrisGrab, UnknownSchemeSaysWhatIsExpected) {
  TempDir dir;
  const CommandResult result = RunIris("grab 'usb:/dev/video0' --count 1 --out " + dir.path());
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("unknown scheme 'usb'"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("sim"), std::string::npos) << result.output;
}

TEST(IrisGrab, MalformedUriIsRejected) {
  TempDir dir;
  const CommandResult result = RunIris("grab 'checkerboard' --count 1 --out " + dir.path());
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("has no scheme"), std::string::npos) << result.output;
}

TEST(IrisGrab, BadSimulatorParameterNamesTheKey) {
  TempDir dir;
  const CommandResult result =
      RunIris("grab 'sim:checkerboard?fx=abc' --count 1 --out " + dir.path());
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("fx"), std::string::npos) << result.output;
}

TEST(IrisGrab, MissingArgumentsAreAUsageError) {
  const CommandResult result = RunIris("grab");
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("required"), std::string::npos) << result.output;
}

}  // namespace
