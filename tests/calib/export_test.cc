#include "iris/calib/export.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "test_support.h"

namespace iris::calib {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

using test_support::TempDir;

CalibrationRecord Record(geometry::ModelId model, std::vector<double> distortion) {
  CalibrationRecord record;
  record.camera =
      *geometry::Camera::Create(model, 640, 480, 536.07, 536.02, 342.37, 235.54, distortion);
  record.param_std.assign(size_t(geometry::NumParams(model)), 0.0);
  for (size_t i = 0; i < record.param_std.size(); ++i) record.param_std[i] = 0.01 * double(i + 1);
  record.rms_px = 0.4087;
  record.calibration_time = "2024-05-01T12:00:00Z";
  record.camera_name = "left \"cam\"";
  record.views = {{"left01.jpg", 0.23, 54, 0, false, ""},
                  {"left04.jpg", std::numeric_limits<double>::quiet_NaN(), 0, 0, true,
                   "no checkerboard found"}};
  record.warnings = {{"view_rms_high", "view 'left02.jpg' has RMS 1.2 px"}};
  return record;
}

CalibrationRecord RadTan5Record() {
  return Record(geometry::ModelId::kRadTan5, {-0.2634, -0.0377, 0.00178, -0.000319, 0.2437});
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(OpenCvYaml, IsReadByFileStorageWithOpenCvsNames) {
  TempDir dir;
  const CalibrationRecord record = RadTan5Record();
  ASSERT_TRUE(WriteOpenCvYaml(record, dir.File("calib.yaml")).ok());

  cv::FileStorage fs(dir.File("calib.yaml"), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  EXPECT_EQ(int(fs["image_width"]), 640);
  EXPECT_EQ(int(fs["image_height"]), 480);
  EXPECT_EQ(std::string(fs["calibration_time"]), "2024-05-01T12:00:00Z");
  EXPECT_DOUBLE_EQ(double(fs["avg_reprojection_error"]), 0.4087);
  EXPECT_EQ(std::string(fs["distortion_model"]), "radtan5");
  cv::Mat k, d, std_mat;
  fs["camera_matrix"] >> k;
  fs["distortion_coefficients"] >> d;
  fs["parameter_std"] >> std_mat;
  ASSERT_EQ(k.rows, 3);
  ASSERT_EQ(k.cols, 3);
  EXPECT_DOUBLE_EQ(k.at<double>(0, 0), 536.07);
  EXPECT_DOUBLE_EQ(k.at<double>(1, 1), 536.02);
  EXPECT_DOUBLE_EQ(k.at<double>(0, 2), 342.37);
  EXPECT_DOUBLE_EQ(k.at<double>(1, 2), 235.54);
  EXPECT_EQ(k.at<double>(0, 1), 0);
  EXPECT_EQ(k.at<double>(2, 2), 1);
  ASSERT_EQ(d.rows, 1);
  ASSERT_EQ(d.cols, 5);
  for (int i = 0; i < 5; ++i)
    EXPECT_DOUBLE_EQ(d.at<double>(0, i), record.camera.params[size_t(4 + i)]);
  ASSERT_EQ(std_mat.cols, 9);
  EXPECT_DOUBLE_EQ(std_mat.at<double>(0, 8), 0.09);
  std::vector<std::string> names;
  fs["parameter_names"] >> names;
  EXPECT_THAT(names, ::testing::ElementsAre("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"));
}

TEST(OpenCvYaml, RoundTripsEveryModel) {
  for (const CalibrationRecord& record :
       {RadTan5Record(), Record(geometry::ModelId::kPinhole, {}),
        Record(geometry::ModelId::kRadTan8, {-0.3, 0.1, 0.001, 0.002, 0.01, 0.05, 0.002, 0.0003}),
        Record(geometry::ModelId::kKannalaBrandt4, {0.02, -0.01, 0.003, -0.001})}) {
    const std::string text = ToOpenCvYaml(record);
    absl::StatusOr<CalibrationRecord> back = ParseOpenCvYaml(text);
    ASSERT_TRUE(back.ok()) << back.status() << "\n" << text;
    EXPECT_EQ(back->camera.model, record.camera.model);
    EXPECT_EQ(back->camera.width, 640);
    EXPECT_EQ(back->camera.height, 480);
    for (int i = 0; i < geometry::NumParams(record.camera.model); ++i) {
      EXPECT_DOUBLE_EQ(back->camera.params[size_t(i)], record.camera.params[size_t(i)]) << i;
    }
    EXPECT_EQ(back->param_std, record.param_std);
    EXPECT_DOUBLE_EQ(back->rms_px, record.rms_px);
    EXPECT_EQ(back->calibration_time, record.calibration_time);
  }
}

TEST(OpenCvYaml, WritesTheFourFisheyeTermsForKb4) {
  const CalibrationRecord record =
      Record(geometry::ModelId::kKannalaBrandt4, {0.02, -0.01, 0.003, -0.001});
  cv::FileStorage fs(ToOpenCvYaml(record), cv::FileStorage::READ | cv::FileStorage::MEMORY);
  cv::Mat d;
  fs["distortion_coefficients"] >> d;
  EXPECT_EQ(d.total(), 4u);
  EXPECT_EQ(std::string(fs["distortion_model"]), "kb4");
}

TEST(OpenCvYaml, ReadsOpenCvsOwnSampleOutput) {
  // As OpenCV's calibration sample writes it: 5x1 coefficients, no model.
  const std::string sample = R"(%YAML:1.0
---
calibration_time: "Thu 01 Jan 1970"
image_width: 640
image_height: 480
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.3592e+02, 0., 3.4228e+02, 0., 5.3592e+02, 2.3557e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -2.66e-01, -4.6e-02, 1.8e-03, -3.1e-04, 2.5e-01 ]
avg_reprojection_error: 3.93e-01
)";
  absl::StatusOr<CalibrationRecord> record = ParseOpenCvYaml(sample);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(record->camera.model, geometry::ModelId::kRadTan5);
  EXPECT_DOUBLE_EQ(record->camera.params[0], 535.92);
  EXPECT_DOUBLE_EQ(record->camera.params[8], 0.25);
  EXPECT_TRUE(record->param_std.empty());
  EXPECT_DOUBLE_EQ(record->rms_px, 0.393);
}

TEST(OpenCvYaml, ErrorsNameTheBadKey) {
  std::string text = ToOpenCvYaml(RadTan5Record());
  const size_t at = text.find("distortion_model: radtan5");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, 25, "distortion_model: kb4");
  absl::StatusOr<CalibrationRecord> wrong_count = ParseOpenCvYaml(text);
  EXPECT_EQ(wrong_count.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(wrong_count.status().message()),
              HasSubstr("kb4 takes 4 distortion_coefficients, got 5"));

  EXPECT_THAT(std::string(ParseOpenCvYaml("%YAML:1.0\n---\nimage_width: 640\n").status().message()),
              HasSubstr("image_height"));
  EXPECT_FALSE(ParseOpenCvYaml("{{{ not yaml").ok());

  TempDir dir;
  absl::StatusOr<CalibrationRecord> missing = LoadOpenCvYaml(dir.File("none.yaml"));
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("none.yaml"));
}

TEST(RosYaml, HasCameraInfoKeys) {
  const CalibrationRecord record = RadTan5Record();
  const YAML::Node ros = YAML::Load(ToRosYaml(record));
  EXPECT_EQ(ros["image_width"].as<int>(), 640);
  EXPECT_EQ(ros["image_height"].as<int>(), 480);
  EXPECT_EQ(ros["camera_name"].as<std::string>(), "left \"cam\"");
  EXPECT_EQ(ros["distortion_model"].as<std::string>(), "plumb_bob");
  EXPECT_EQ(ros["camera_matrix"]["rows"].as<int>(), 3);
  EXPECT_EQ(ros["camera_matrix"]["cols"].as<int>(), 3);
  const auto k = ros["camera_matrix"]["data"].as<std::vector<double>>();
  EXPECT_THAT(k, ::testing::ElementsAre(536.07, 0, 342.37, 0, 536.02, 235.54, 0, 0, 1));
  const auto d = ros["distortion_coefficients"]["data"].as<std::vector<double>>();
  ASSERT_EQ(d.size(), 5u);
  EXPECT_EQ(ros["distortion_coefficients"]["cols"].as<int>(), 5);
  for (size_t i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(d[i], record.camera.params[4 + i]);
  EXPECT_THAT(ros["rectification_matrix"]["data"].as<std::vector<double>>(),
              ::testing::ElementsAre(1, 0, 0, 0, 1, 0, 0, 0, 1));
  EXPECT_EQ(ros["projection_matrix"]["rows"].as<int>(), 3);
  EXPECT_EQ(ros["projection_matrix"]["cols"].as<int>(), 4);
  EXPECT_THAT(ros["projection_matrix"]["data"].as<std::vector<double>>(),
              ::testing::ElementsAre(536.07, 0, 342.37, 0, 0, 536.02, 235.54, 0, 0, 0, 1, 0));
}

TEST(RosYaml, NamesEachModelAsRosDoes) {
  EXPECT_EQ(YAML::Load(
                ToRosYaml(Record(geometry::ModelId::kRadTan8, {-0.3, 0.1, 0.001, 0.002, 0.01, 0.05,
                                                               0.002, 0.0003})))["distortion_model"]
                .as<std::string>(),
            "rational_polynomial");
  const YAML::Node kb4 =
      YAML::Load(ToRosYaml(Record(geometry::ModelId::kKannalaBrandt4, {0.02, -0.01, 0.003, 0})));
  EXPECT_EQ(kb4["distortion_model"].as<std::string>(), "equidistant");
  EXPECT_EQ(kb4["distortion_coefficients"]["data"].size(), 4u);
  const YAML::Node pinhole = YAML::Load(ToRosYaml(Record(geometry::ModelId::kPinhole, {})));
  EXPECT_EQ(pinhole["distortion_model"].as<std::string>(), "plumb_bob");
  EXPECT_EQ(pinhole["distortion_coefficients"]["data"].size(), 5u);
  // Every number has a '.', so YAML 1.1 readers (PyYAML) take it as a float.
  EXPECT_THAT(ToRosYaml(RadTan5Record()), HasSubstr("data: [1.0, 0.0, 0.0, 0.0, 1.0"));
}

TEST(Json, HasTheDocumentedFields) {
  CalibrationRecord record = RadTan5Record();
  record.param_std[8] = std::numeric_limits<double>::infinity();
  QualityReport quality;
  quality.coverage = {2, 1, {3, 0}, 0.5};
  quality.region.hull = {{1, 2}, {3, 4}, {5, 0}};
  quality.hfov_deg = 61.5;
  record.quality = quality;
  const nlohmann::json json = nlohmann::json::parse(ToJson(record));
  EXPECT_EQ(json["model"], "radtan5");
  EXPECT_EQ(json["width"], 640);
  EXPECT_EQ(json["height"], 480);
  EXPECT_EQ(json["fx"], 536.07);
  EXPECT_EQ(json["cy"], 235.54);
  EXPECT_EQ(json["distortion"].size(), 5u);
  EXPECT_EQ(json["rms_px"], 0.4087);
  EXPECT_EQ(json["std"]["fx"], 0.01);
  EXPECT_EQ(json["std"]["distortion"].size(), 5u);
  EXPECT_TRUE(json["std"]["distortion"][4].is_null());  // infinite
  ASSERT_EQ(json["views"].size(), 2u);
  EXPECT_EQ(json["views"][0]["name"], "left01.jpg");
  EXPECT_EQ(json["views"][0]["corners"], 54);
  EXPECT_EQ(json["views"][0]["outliers"], 0);
  EXPECT_EQ(json["views"][0]["rejected"], false);
  EXPECT_EQ(json["views"][1]["rejected"], true);
  EXPECT_EQ(json["views"][1]["reason"], "no checkerboard found");
  EXPECT_TRUE(json["views"][1]["rms_px"].is_null());
  EXPECT_EQ(json["warnings"][0]["code"], "view_rms_high");
  EXPECT_EQ(json["coverage"]["grid"]["counts"], nlohmann::json::parse("[[3, 0]]"));
  EXPECT_EQ(json["coverage"]["covered_fraction"], 0.5);
  EXPECT_EQ(json["validity"]["hull"].size(), 3u);
  EXPECT_EQ(json["validity"]["monotonic"], true);
  EXPECT_EQ(json["validity"]["hfov_deg"], 61.5);
}

TEST(Json, RoundTrips) {
  CalibrationRecord record = RadTan5Record();
  record.param_std[8] = std::numeric_limits<double>::infinity();
  TempDir dir;
  ASSERT_TRUE(WriteJson(record, dir.File("calib.json")).ok());
  absl::StatusOr<CalibrationRecord> back = LoadJson(dir.File("calib.json"));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->camera.model, geometry::ModelId::kRadTan5);
  EXPECT_EQ(back->camera.params, record.camera.params);
  EXPECT_EQ(back->param_std, record.param_std);
  EXPECT_EQ(back->rms_px, record.rms_px);
  EXPECT_EQ(back->camera_name, record.camera_name);
  ASSERT_EQ(back->views.size(), 2u);
  EXPECT_EQ(back->views[1].reason, "no checkerboard found");
  EXPECT_TRUE(std::isnan(back->views[1].rms_px));
  ASSERT_EQ(back->warnings.size(), 1u);
  EXPECT_EQ(back->warnings[0].code, "view_rms_high");
}

TEST(Json, WritesANameThatIsNotUtf8AsEscapedBytes) {
  CalibrationRecord record = RadTan5Record();
  // Latin-1 "café", a stray continuation byte, an overlong '/', a cut
  // sequence; and valid multi-byte UTF-8, kept as it is.
  record.views[0].name = "caf\xE9.jpg";
  record.views[1].name =
      "a\x80"
      "b\xC0\xAF\xE2\x82";
  record.camera_name = "caméra ☺";
  TempDir dir;
  ASSERT_TRUE(WriteJson(record, dir.File("calib.json")).ok());
  absl::StatusOr<CalibrationRecord> back = LoadJson(dir.File("calib.json"));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->views.size(), 2u);
  EXPECT_EQ(back->views[0].name, "caf\\xE9.jpg");
  EXPECT_EQ(back->views[1].name, "a\\x80b\\xC0\\xAF\\xE2\\x82");
  EXPECT_EQ(back->camera_name, "caméra ☺");
}

TEST(Json, CameraAloneIsTheExportsLeadingFieldsAndLoadsBack) {
  const CalibrationRecord record = RadTan5Record();
  const nlohmann::json camera = nlohmann::json::parse(CameraToJson(record.camera));
  const nlohmann::json full = nlohmann::json::parse(ToJson(record));
  EXPECT_EQ(camera.size(), 8u);
  for (const auto& [key, value] : camera.items()) EXPECT_EQ(full.at(key), value) << key;
  absl::StatusOr<CalibrationRecord> back = ParseJson(CameraToJson(record.camera));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->camera.params, record.camera.params);
}

TEST(Json, ErrorsNameTheBadField) {
  EXPECT_THAT(std::string(ParseJson("{\"model\": \"radtan5\"}").status().message()),
              HasSubstr("'width'"));
  EXPECT_THAT(std::string(ParseJson("[1, 2").status().message()), HasSubstr("not valid JSON"));
  nlohmann::json json = nlohmann::json::parse(ToJson(RadTan5Record()));
  json["distortion"] = {0.1, 0.2};
  EXPECT_THAT(std::string(ParseJson(json.dump()).status().message()),
              HasSubstr("radtan5 takes 5 distortion terms, got 2"));
}

TEST(WriteFileAtomically, ReplacesTheFileAndLeavesNoTemporaries) {
  TempDir dir;
  const std::string path = dir.File("calib.yaml");
  ASSERT_TRUE(WriteFileAtomically(path, "old\n").ok());
  ASSERT_TRUE(WriteFileAtomically(path, "new\n").ok());
  EXPECT_EQ(ReadAll(path), "new\n");
  int files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);
  EXPECT_EQ(fs::status(path).permissions() & fs::perms::others_read, fs::perms::others_read);
}

TEST(WriteFileAtomically, FailsWithThePathWhenTheFolderIsMissing) {
  TempDir dir;
  const std::string path = dir.File("no/such/folder/calib.yaml");
  const absl::Status status = WriteFileAtomically(path, "x");
  EXPECT_FALSE(status.ok());
  EXPECT_THAT(std::string(status.message()), HasSubstr(path));
  EXPECT_FALSE(fs::exists(path));
}

TEST(MakeCalibrationRecord, MarksViewsTheSolverCouldNotUse) {
  CalibrationResult result;
  result.camera = RadTan5Record().camera;
  result.rms_px = 0.3;
  ViewResult used;
  used.name = "a.png";
  used.rms_px = 0.3;
  used.corners_used = 50;
  used.outliers = 4;
  ViewResult unused;
  unused.name = "b.png";
  unused.rms_px = std::numeric_limits<double>::quiet_NaN();
  unused.corners_used = 0;
  unused.outliers = 0;
  result.views = {used, unused};
  QualityReport quality;
  quality.warnings = {{"few_views", "only 1 view(s) used"}};
  const CalibrationRecord record = MakeCalibrationRecord(result, &quality);
  ASSERT_EQ(record.views.size(), 2u);
  EXPECT_FALSE(record.views[0].rejected);
  EXPECT_EQ(record.views[0].corners, 50);
  EXPECT_EQ(record.views[0].outliers, 4);
  EXPECT_TRUE(record.views[1].rejected);
  EXPECT_THAT(record.views[1].reason, HasSubstr("fewer than 4"));
  ASSERT_EQ(record.warnings.size(), 1u);
  EXPECT_TRUE(record.quality.has_value());
}

}  // namespace
}  // namespace iris::calib
