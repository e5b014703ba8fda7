// rig.json, OpenCV's stereo YAML and Kalibr's camchain for a rig.
#include "iris/calib/rig_export.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "absl/status/status.h"

namespace iris::calib {
namespace {

using nlohmann::json;

json Number(double value) { return std::isfinite(value) ? json(value) : json(nullptr); }

json Numbers(std::span<const double> values) {
  json out = json::array();
  for (double value : values) out.push_back(Number(value));
  return out;
}

template <int kRows, int kCols>
std::array<double, size_t(kRows* kCols)> RowMajor(const Eigen::Matrix<double, kRows, kCols>& m) {
  std::array<double, size_t(kRows * kCols)> out{};
  for (int r = 0; r < kRows; ++r) {
    for (int c = 0; c < kCols; ++c) out[size_t(r * kCols + c)] = m(r, c);
  }
  return out;
}

cv::Mat Mat(const Eigen::MatrixXd& m) {
  cv::Mat out;
  cv::eigen2cv(m, out);
  return out;
}

cv::Mat Distortion(const geometry::Camera& camera) {
  return cv::Mat(OpenCvDistortion(camera), true).reshape(1, 1);
}

}  // namespace

RigRecord MakeRigRecord(const RigCalibrationResult& rig,
                        const std::vector<std::vector<std::string>>& not_found,
                        std::optional<StereoRectification> rectification) {
  RigRecord record;
  record.rig = rig;
  record.rectification = rectification;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const RigCameraResult& camera = rig.cameras[c];
    CalibrationResult result;
    result.camera = camera.camera;
    result.param_std = camera.param_std;
    result.rms_px = camera.rms_px;
    result.views = camera.views;
    CalibrationRecord& out = record.cameras.emplace_back(MakeCalibrationRecord(result));
    out.camera_name = camera.name;
    for (size_t v = 0; v < out.views.size(); ++v) {
      if (c < not_found.size() && v < not_found[c].size() && !not_found[c][v].empty()) {
        out.views[v].reason = not_found[c][v];
      }
    }
  }
  if (rectification && record.cameras.size() >= 2) {
    record.cameras[0].rectified =
        CalibrationRecord::Rectified{RowMajor<3, 3>(rectification->first_rotation),
                                     RowMajor<3, 4>(rectification->first_projection)};
    record.cameras[1].rectified =
        CalibrationRecord::Rectified{RowMajor<3, 3>(rectification->second_rotation),
                                     RowMajor<3, 4>(rectification->second_projection)};
  }
  return record;
}

std::string RigToJson(const RigRecord& record) {
  const RigCalibrationResult& rig = record.rig;
  json cameras = json::array();
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const RigCameraResult& camera = rig.cameras[c];
    json entry = json::parse(ToJson(record.cameras[c]));
    entry.erase("calibration_time");
    entry.erase("warnings");
    entry.erase("camera_name");
    entry["name"] = camera.name;
    entry["camera_from_rig"] = {{"rotation", camera.cam_from_rig.rotation},
                                {"translation_m", camera.cam_from_rig.translation}};
    entry["camera_from_rig_std"] = {{"rotation_deg", Numbers(camera.rotation_std_deg)},
                                    {"translation_mm", Numbers(camera.translation_std_mm)}};
    entry["baseline_m"] = camera.baseline_m;
    entry["baseline_std_mm"] = Number(camera.baseline_std_mm);
    entry["parent"] =
        camera.parent >= 0 ? json(rig.cameras[size_t(camera.parent)].name) : json(nullptr);
    cameras.push_back(entry);
  }
  json views = json::array();
  for (size_t v = 0; v < rig.rig_from_board.size(); ++v) {
    json seen_by = json::array();
    for (const RigCameraResult& camera : rig.cameras) {
      if (camera.views[v].corners_used > 0) seen_by.push_back(camera.name);
    }
    const std::string name = record.cameras.empty() ? "" : record.cameras[0].views[v].name;
    views.push_back({{"name", name}, {"seen_by", seen_by}});
  }
  json warnings = json::array();
  for (const Warning& warning : rig.warnings) {
    warnings.push_back({{"code", warning.code}, {"message", warning.message}});
  }
  json root = {{"cameras", cameras},
               {"rms_px", Number(rig.rms_px)},
               {"calibration_time", record.calibration_time},
               {"views", views},
               {"shared_views", rig.shared_views},
               {"warnings", warnings}};
  return root.dump(2) + "\n";
}

absl::StatusOr<std::string> ToStereoOpenCvYaml(const RigRecord& record) {
  if (!record.rectification || record.rig.cameras.size() < 2) {
    return absl::FailedPreconditionError(
        "the stereo YAML needs the rectification of cameras 0 and 1 (two perspective or two "
        "fisheye cameras)");
  }
  const RigCameraResult& first = record.rig.cameras[0];
  const RigCameraResult& second = record.rig.cameras[1];
  // cam1_from_rig is cam1_from_cam0: x2 = R x1 + T.
  const geometry::Rigid3& second_from_first = second.cam_from_rig;
  const EpipolarGeometry epipolar =
      EpipolarFromPose(first.camera, second.camera, second_from_first);
  const StereoRectification& rectification = *record.rectification;
  cv::FileStorage storage(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  storage << "calibration_time" << record.calibration_time;
  storage << "image_width" << first.camera.width << "image_height" << first.camera.height;
  storage << "camera_names" << std::vector<std::string>{first.name, second.name};
  storage << "M1" << Mat(CameraMatrix(first.camera)) << "D1" << Distortion(first.camera);
  storage << "M2" << Mat(CameraMatrix(second.camera)) << "D2" << Distortion(second.camera);
  storage << "R" << Mat(RotationMatrix(second_from_first));
  storage << "T" << Mat(Eigen::Vector3d(second_from_first.translation.data()));
  storage << "E" << Mat(epipolar.essential) << "F" << Mat(epipolar.fundamental);
  storage << "R1" << Mat(rectification.first_rotation) << "R2"
          << Mat(rectification.second_rotation);
  storage << "P1" << Mat(rectification.first_projection) << "P2"
          << Mat(rectification.second_projection);
  storage << "Q" << Mat(rectification.disparity_to_depth);
  storage << "rms_px" << record.rig.rms_px;
  storage << "baseline_m" << second.baseline_m << "baseline_std_mm" << second.baseline_std_mm;
  return storage.releaseAndGetString();
}

absl::StatusOr<std::string> ToKalibrCamchain(const RigRecord& record) {
  std::string yaml;
  const std::vector<RigCameraResult>& cameras = record.rig.cameras;
  for (size_t c = 0; c < cameras.size(); ++c) {
    const geometry::Camera& camera = cameras[c].camera;
    const auto p = camera.Params();
    std::string model;
    std::vector<double> terms(p.begin() + 4, p.end());
    std::string note;
    switch (camera.model) {
      case geometry::ModelId::kPinhole:
        model = "none";
        break;
      case geometry::ModelId::kRadTan5:
        model = "radtan";
        if (terms[4] != 0) {
          note = fmt::format(
              "  # k3 = {} is left out: Kalibr's radtan has k1 k2 p1 p2 (calibrate with k3 "
              "fixed for a faithful file)\n",
              terms[4]);
        }
        terms.resize(4);
        break;
      case geometry::ModelId::kKannalaBrandt4:
        model = "equidistant";
        break;
      case geometry::ModelId::kRadTan8:
        return absl::InvalidArgumentError(fmt::format(
            "camera {} is radtan8, which Kalibr has no model for: calibrate it as radtan5 (with "
            "k3 fixed) or kb4 for a camchain",
            cameras[c].name));
    }
    yaml += fmt::format("cam{}:\n", c);
    if (c > 0) {
      const geometry::Rigid3 from_previous =
          cameras[c].cam_from_rig * cameras[c - 1].cam_from_rig.Inverse();
      yaml += "  T_cn_cnm1:\n";
      for (int r = 0; r < 3; ++r) {
        yaml += fmt::format("  - [{}, {}, {}, {}]\n", from_previous.rotation[size_t(3 * r)],
                            from_previous.rotation[size_t(3 * r + 1)],
                            from_previous.rotation[size_t(3 * r + 2)],
                            from_previous.translation[size_t(r)]);
      }
      yaml += "  - [0.0, 0.0, 0.0, 1.0]\n";
    }
    yaml += "  camera_model: pinhole\n";
    yaml += fmt::format("  distortion_coeffs: [{}]\n", fmt::join(terms, ", "));
    yaml += fmt::format("  distortion_model: {}\n", model);
    yaml += note;
    yaml += fmt::format("  intrinsics: [{}, {}, {}, {}]\n", p[0], p[1], p[2], p[3]);
    yaml += fmt::format("  resolution: [{}, {}]\n", camera.width, camera.height);
    yaml += fmt::format("  rostopic: /{}/image_raw\n", cameras[c].name);
  }
  return yaml;
}

absl::StatusOr<RigCalibrationResult> ParseRigJson(std::string_view text) {
  const json root = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return absl::InvalidArgumentError("not valid JSON");
  if (!root.is_object() || !root.contains("cameras") || !root["cameras"].is_array() ||
      root["cameras"].size() < 2) {
    return absl::InvalidArgumentError(
        "a rig.json needs \"cameras\": a list of at least 2 (iris calibrate --images NAME=DIR "
        "... --json writes one)");
  }
  RigCalibrationResult rig;
  for (size_t c = 0; c < root["cameras"].size(); ++c) {
    const json& entry = root["cameras"][c];
    const auto bad = [&](std::string_view what) {
      return absl::InvalidArgumentError(fmt::format("cameras[{}]: {}", c, what));
    };
    if (!entry.is_object() || !entry.contains("name") || !entry["name"].is_string() ||
        entry["name"].get<std::string>().empty()) {
      return bad("needs a \"name\"");
    }
    const std::string name = entry["name"].get<std::string>();
    for (const RigCameraResult& other : rig.cameras) {
      if (other.name == name) return bad(fmt::format("name '{}' is given twice", name));
    }
    absl::StatusOr<CalibrationRecord> lens = ParseJson(entry.dump());
    if (!lens.ok()) return bad(fmt::format("{}: {}", name, std::string(lens.status().message())));
    const json pose = entry.value("camera_from_rig", json());
    const json rotation = pose.is_object() ? pose.value("rotation", json()) : json();
    const json translation = pose.is_object() ? pose.value("translation_m", json()) : json();
    const auto numbers = [](const json& list, size_t count) {
      if (!list.is_array() || list.size() != count) return false;
      for (const json& value : list) {
        if (!value.is_number() || !std::isfinite(value.get<double>())) return false;
      }
      return true;
    };
    if (!numbers(rotation, 9) || !numbers(translation, 3)) {
      return bad(
          fmt::format("{}: camera_from_rig needs \"rotation\" (9 numbers, row-major) and "
                      "\"translation_m\" (3 numbers)",
                      name));
    }
    RigCameraResult& camera = rig.cameras.emplace_back();
    camera.name = name;
    camera.camera = lens->camera;
    camera.param_std = lens->param_std;
    for (size_t i = 0; i < 9; ++i) camera.cam_from_rig.rotation[i] = rotation[i].get<double>();
    for (size_t i = 0; i < 3; ++i)
      camera.cam_from_rig.translation[i] = translation[i].get<double>();
    const Eigen::Matrix3d r = RotationMatrix(camera.cam_from_rig);
    if (!((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-6) ||
        !(std::abs(r.determinant() - 1) < 1e-6)) {
      return bad(fmt::format("{}: camera_from_rig's rotation is not a rotation matrix", name));
    }
    camera.baseline_m = Eigen::Vector3d(camera.cam_from_rig.translation.data()).norm();
    camera.parent = c == 0 ? -1 : 0;
  }
  return rig;
}

absl::StatusOr<RigCalibrationResult> LoadRigJson(const std::string& path) {
  absl::StatusOr<std::string> text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  absl::StatusOr<RigCalibrationResult> rig = ParseRigJson(*text);
  if (!rig.ok()) {
    return absl::Status(rig.status().code(),
                        fmt::format("{}: {}", path, std::string(rig.status().message())));
  }
  return rig;
}

}  // namespace iris::calib
