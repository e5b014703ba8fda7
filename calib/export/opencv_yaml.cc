// calib.yaml through cv::FileStorage itself, so that OpenCV reads exactly
// what it would have written.
#include <fmt/format.h>

#include <cmath>
#include <exception>
#include <opencv2/core.hpp>
#include <string>

#include "iris/calib/export.h"

namespace iris::calib {
namespace {

absl::Status Bad(std::string_view message) {
  return absl::InvalidArgumentError(std::string(message));
}

// The terms of an Nx1 or 1xN matrix; nullopt for another shape.
std::optional<std::vector<double>> VectorOf(const cv::Mat& mat) {
  if (mat.empty()) return std::vector<double>{};
  if (mat.rows != 1 && mat.cols != 1) return std::nullopt;
  cv::Mat doubles;
  mat.convertTo(doubles, CV_64F);
  doubles = doubles.reshape(1, 1);
  return std::vector<double>(doubles.begin<double>(), doubles.end<double>());
}

// The matrix at `node` (empty when the key is absent). OpenCV allocates what
// the header's rows and cols say before it reads the data, so a few bytes
// could ask for gigabytes: the header is checked first, single-channel and
// at most 64x64, as every calibration matrix is.
absl::Status ReadMatrix(const cv::FileNode& node, std::string_view key, cv::Mat* out) {
  *out = cv::Mat();
  if (node.empty()) return absl::OkStatus();
  constexpr int kMaxSide = 64;
  const cv::FileNode rows = node["rows"], cols = node["cols"], dt = node["dt"];
  const bool sized = node.isMap() && rows.isInt() && cols.isInt() && int(rows) >= 0 &&
                     int(rows) <= kMaxSide && int(cols) >= 0 && int(cols) <= kMaxSide;
  const bool single_channel = dt.isString() && std::string(dt).size() == 1 &&
                              std::string("ucwsifd").find(std::string(dt)) != std::string::npos;
  if (!sized || !single_channel) {
    return Bad(
        fmt::format("{} must be an opencv-matrix of at most {}x{} with integer rows and cols and a "
                    "one-letter dt (u c w s i f d)",
                    key, kMaxSide, kMaxSide));
  }
  node >> *out;
  return absl::OkStatus();
}

absl::StatusOr<geometry::ModelId> ModelOf(const cv::FileNode& name_node, size_t num_terms) {
  if (!name_node.empty()) {
    if (!name_node.isString()) return Bad("distortion_model must be a string");
    return geometry::ParseModelName(std::string(name_node));
  }
  // OpenCV's sample: 4 or 5 terms are plain calibrateCamera, 8 the rational model.
  if (num_terms == 4 || num_terms == 5) return geometry::ModelId::kRadTan5;
  if (num_terms == 8) return geometry::ModelId::kRadTan8;
  return Bad(fmt::format(
      "no distortion_model and {} distortion_coefficients: cannot tell the model (expected 4, "
      "5 or 8 terms)",
      num_terms));
}

absl::StatusOr<CalibrationRecord> ParseFileStorage(const cv::FileStorage& fs) {
  CalibrationRecord record;
  const cv::FileNode width = fs["image_width"], height = fs["image_height"];
  if (!width.isInt() || !height.isInt()) {
    return Bad("image_width and image_height must be present as integers");
  }
  cv::Mat k;
  if (absl::Status read = ReadMatrix(fs["camera_matrix"], "camera_matrix", &k); !read.ok()) {
    return read;
  }
  if (k.rows != 3 || k.cols != 3) {
    return Bad(fmt::format("camera_matrix must be a 3x3 matrix, got {}x{}", k.rows, k.cols));
  }
  k.convertTo(k, CV_64F);
  const double fx = k.at<double>(0, 0), fy = k.at<double>(1, 1);
  const double cx = k.at<double>(0, 2), cy = k.at<double>(1, 2);
  if (std::abs(k.at<double>(0, 1)) > 1e-9 * std::abs(fx) || k.at<double>(1, 0) != 0 ||
      k.at<double>(2, 0) != 0 || k.at<double>(2, 1) != 0 || k.at<double>(2, 2) != 1) {
    return Bad(fmt::format(
        "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew), got [{} {} {}; {} {} {}; "
        "{} {} {}]",
        fx, k.at<double>(0, 1), cx, k.at<double>(1, 0), fy, cy, k.at<double>(2, 0),
        k.at<double>(2, 1), k.at<double>(2, 2)));
  }
  cv::Mat d;
  if (absl::Status read = ReadMatrix(fs["distortion_coefficients"], "distortion_coefficients", &d);
      !read.ok()) {
    return read;
  }
  std::optional<std::vector<double>> terms = VectorOf(d);
  if (!terms) {
    return Bad(
        fmt::format("distortion_coefficients must be 1xN or Nx1, got {}x{}", d.rows, d.cols));
  }
  absl::StatusOr<geometry::ModelId> model = ModelOf(fs["distortion_model"], terms->size());
  if (!model.ok()) return model.status();
  const size_t expected = size_t(geometry::NumParams(*model) - 4);
  if (*model == geometry::ModelId::kPinhole) {
    for (double term : *terms) {
      if (term != 0) return Bad("distortion_model pinhole with non-zero distortion_coefficients");
    }
    terms->clear();
  } else if (*model == geometry::ModelId::kRadTan5 && terms->size() == 4 &&
             fs["distortion_model"].empty()) {
    *terms = {(*terms)[0], (*terms)[1], (*terms)[2], (*terms)[3], 0.0};  // k3 = 0
  }
  if (terms->size() != expected) {
    return Bad(fmt::format("distortion_model {} takes {} distortion_coefficients, got {}",
                           geometry::ModelName(*model), expected, terms->size()));
  }
  absl::StatusOr<geometry::Camera> camera =
      geometry::Camera::Create(*model, int(width), int(height), fx, fy, cx, cy, *terms);
  if (!camera.ok()) return Bad(std::string(camera.status().message()));
  record.camera = *camera;
  if (const cv::FileNode rms = fs["avg_reprojection_error"]; rms.isReal() || rms.isInt()) {
    record.rms_px = double(rms);
  }
  if (const cv::FileNode time = fs["calibration_time"]; time.isString()) {
    record.calibration_time = std::string(time);
  }
  if (!fs["parameter_std"].empty()) {
    cv::Mat std_mat;
    if (absl::Status read = ReadMatrix(fs["parameter_std"], "parameter_std", &std_mat);
        !read.ok()) {
      return read;
    }
    std::optional<std::vector<double>> std_terms = VectorOf(std_mat);
    if (!std_terms || std_terms->size() != size_t(geometry::NumParams(*model))) {
      return Bad(fmt::format("parameter_std must hold {} values (fx fy cx cy and distortion)",
                             geometry::NumParams(*model)));
    }
    record.param_std = *std_terms;
  }
  return record;
}

}  // namespace

std::string ToOpenCvYaml(const CalibrationRecord& record) {
  const geometry::Camera& camera = record.camera;
  const auto params = camera.Params();
  cv::FileStorage fs("calib.yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY |
                                       cv::FileStorage::FORMAT_YAML);
  fs << "calibration_time" << record.calibration_time;
  fs << "image_width" << camera.width;
  fs << "image_height" << camera.height;
  const cv::Mat k =
      (cv::Mat_<double>(3, 3) << params[0], 0, params[2], 0, params[1], params[3], 0, 0, 1);
  fs << "camera_matrix" << k;
  // OpenCV's functions want distortion even for a pinhole: five zeros.
  std::vector<double> distortion(params.begin() + 4, params.end());
  if (distortion.empty()) distortion.assign(5, 0.0);
  fs << "distortion_coefficients" << cv::Mat(1, int(distortion.size()), CV_64F, distortion.data());
  fs << "avg_reprojection_error" << record.rms_px;
  fs << "distortion_model" << std::string(geometry::ModelName(camera.model));
  if (record.param_std.size() == params.size()) {
    fs << "parameter_names"
       << "[";
    for (const std::string& name : ParameterNames(camera.model)) fs << name;
    fs << "]";
    std::vector<double> std_terms = record.param_std;
    fs << "parameter_std" << cv::Mat(1, int(std_terms.size()), CV_64F, std_terms.data());
  }
  return fs.releaseAndGetString();
}

absl::StatusOr<CalibrationRecord> ParseOpenCvYaml(std::string_view text) {
  try {
    const cv::FileStorage fs(std::string(text), cv::FileStorage::READ | cv::FileStorage::MEMORY |
                                                    cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) return Bad("not an OpenCV YAML file");
    return ParseFileStorage(fs);
  } catch (const cv::Exception& e) {
    return Bad(fmt::format("not an OpenCV YAML file: {}", e.err));
  } catch (const std::exception& e) {
    // OpenCV 4.6's YAML reader also lets std::length_error out of crafted
    // text (fuzz/corpus/opencv_yaml_fuzzer/regression_length_error).
    return Bad(fmt::format("not an OpenCV YAML file: {}", e.what()));
  }
}

}  // namespace iris::calib
