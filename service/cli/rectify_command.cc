// `iris rectify RIG.json --pair A,B --images A=DIR --images B=DIR --out DIR`:
// rectified images of two cameras of a calibrated rig, by the same
// fixed-point maps irisd streams with, and the pairs side by side with
// lines along the rows, where matching points must lie.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "commands.h"
#include "image_files.h"
#include "iris/calib/rig_export.h"
#include "iris/calib/stereo.h"
#include "iris/calib/undistort.h"
#include "iris/drivers/frame.h"
#include "iris/image/decode.h"

namespace iris::cli {
namespace {

namespace fs = std::filesystem;

struct RectifyOptions {
  std::string rig_json;
  std::string pair;                 // "A,B"; empty: the first two cameras
  std::vector<std::string> images;  // NAME=DIR
  std::string out_dir;
  double alpha = 0;
  int max_megapixels = int(image::kDefaultMaxPixels / 1'000'000);
};

int Fail(int code, const std::string& message) {
  std::cerr << "iris rectify: " << message << "\n";
  return code;
}

// The pinhole camera of a rectified projection matrix P (its left 3x3).
geometry::Camera RectifiedCamera(const Eigen::Matrix<double, 3, 4>& projection, int width,
                                 int height) {
  return *geometry::Camera::Create(geometry::ModelId::kPinhole, width, height, projection(0, 0),
                                   projection(1, 1), projection(0, 2), projection(1, 2), {});
}

std::array<double, 9> RowMajor(const Eigen::Matrix3d& m) {
  std::array<double, 9> out{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[size_t(3 * r + c)] = m(r, c);
  }
  return out;
}

// One image, decoded as Mono8 at `camera`'s size.
absl::StatusOr<drivers::Frame> ReadFrame(const fs::path& path, const geometry::Camera& camera,
                                         int64_t max_pixels) {
  absl::StatusOr<std::vector<uint8_t>> bytes = ReadImageFile(path, max_pixels);
  if (!bytes.ok()) return absl::InvalidArgumentError(SkipReason(path, bytes.status()));
  absl::StatusOr<image::GreyImageBuffer> grey =
      image::DecodeGrey(*bytes, {.max_pixels = max_pixels});
  if (!grey.ok()) return absl::InvalidArgumentError(SkipReason(path, grey.status()));
  if (grey->width != camera.width || grey->height != camera.height) {
    return absl::InvalidArgumentError(fmt::format("is {}x{} but the calibration is {}x{}",
                                                  grey->width, grey->height, camera.width,
                                                  camera.height));
  }
  return drivers::Frame::FromBytes(grey->width, grey->height, drivers::PixelFormat::kMono8,
                                   grey->pixels);
}

cv::Mat ToMat(const drivers::Frame& frame) {
  return cv::Mat(frame.height, frame.width, CV_8UC1, const_cast<uint8_t*>(frame.data.get()),
                 size_t(frame.stride));
}

int RunRectify(const RectifyOptions& options) {
  absl::StatusOr<calib::RigCalibrationResult> rig = calib::LoadRigJson(options.rig_json);
  if (!rig.ok()) return Fail(2, std::string(rig.status().message()));
  const auto find_camera = [&](const std::string& name) -> const calib::RigCameraResult* {
    for (const calib::RigCameraResult& camera : rig->cameras) {
      if (camera.name == name) return &camera;
    }
    return nullptr;
  };
  std::vector<std::string> names;
  if (options.pair.empty()) {
    names = {rig->cameras[0].name, rig->cameras[1].name};
  } else {
    const size_t comma = options.pair.find(',');
    names = {options.pair.substr(0, comma),
             comma == std::string::npos ? "" : options.pair.substr(comma + 1)};
  }
  std::vector<std::string> known;
  for (const calib::RigCameraResult& camera : rig->cameras) known.push_back(camera.name);
  const calib::RigCameraResult* first = find_camera(names[0]);
  const calib::RigCameraResult* second = find_camera(names[1]);
  if (first == nullptr || second == nullptr || first == second) {
    return Fail(2, fmt::format("--pair {}: give two cameras of {}: {}", options.pair,
                               options.rig_json, fmt::join(known, ", ")));
  }
  // --images NAME=DIR for both.
  std::vector<std::vector<fs::path>> paths(2);
  for (const std::string& entry : options.images) {
    const size_t equals = entry.find('=');
    const std::string name = entry.substr(0, equals);
    const int index = name == names[0] ? 0 : name == names[1] ? 1 : -1;
    if (equals == std::string::npos || index < 0) {
      return Fail(
          2, fmt::format("--images {}: give NAME=DIR for {} and {}", entry, names[0], names[1]));
    }
    absl::StatusOr<std::vector<fs::path>> listed = ListImageFiles(entry.substr(equals + 1));
    if (!listed.ok()) return Fail(2, std::string(listed.status().message()));
    paths[size_t(index)] = *std::move(listed);
  }
  for (int i = 0; i < 2; ++i) {
    if (paths[size_t(i)].empty())
      return Fail(2, fmt::format("no --images {}=DIR", names[size_t(i)]));
  }
  if (paths[0].size() != paths[1].size()) {
    return Fail(2, fmt::format("--images: {} has {} images and {} has {}: the folders must hold "
                               "one image per instant, paired by name order",
                               names[0], paths[0].size(), names[1], paths[1].size()));
  }

  // A rig.json is anyone's file: its sizes decide the maps' memory.
  const int64_t max_pixels = int64_t(options.max_megapixels) * 1'000'000;
  for (const calib::RigCameraResult* camera : {first, second}) {
    if (int64_t(camera->camera.width) * camera->camera.height > max_pixels) {
      return Fail(2,
                  fmt::format("{}: camera {} is {}x{}, over {} MP", options.rig_json, camera->name,
                              camera->camera.width, camera->camera.height, options.max_megapixels));
    }
  }
  const geometry::Rigid3 second_from_first = second->cam_from_rig * first->cam_from_rig.Inverse();
  absl::StatusOr<calib::StereoRectification> rectification =
      calib::RectifyStereo(first->camera, second->camera, second_from_first, options.alpha);
  if (!rectification.ok()) return Fail(2, std::string(rectification.status().message()));
  const int width = first->camera.width, height = first->camera.height;
  absl::StatusOr<calib::UndistortMap> first_map = calib::UndistortMap::Create(
      first->camera, RectifiedCamera(rectification->first_projection, width, height),
      RowMajor(rectification->first_rotation));
  absl::StatusOr<calib::UndistortMap> second_map = calib::UndistortMap::Create(
      second->camera, RectifiedCamera(rectification->second_projection, width, height),
      RowMajor(rectification->second_rotation));
  if (!first_map.ok() || !second_map.ok()) {
    return Fail(1,
                std::string((first_map.ok() ? second_map.status() : first_map.status()).message()));
  }

  std::error_code ec;
  const fs::path out(options.out_dir);
  for (const fs::path& dir : {out / names[0], out / names[1], out / "side_by_side"}) {
    fs::create_directories(dir, ec);
    if (ec) return Fail(1, fmt::format("--out: cannot create {}: {}", dir.string(), ec.message()));
  }
  int written = 0, skipped = 0;
  for (size_t i = 0; i < paths[0].size(); ++i) {
    cv::Mat rectified[2];
    bool ok = true;
    for (int k = 0; k < 2 && ok; ++k) {
      const calib::RigCameraResult& camera = k == 0 ? *first : *second;
      const fs::path& path = paths[size_t(k)][i];
      absl::StatusOr<drivers::Frame> frame = ReadFrame(path, camera.camera, max_pixels);
      absl::StatusOr<drivers::Frame> mapped =
          frame.ok() ? (k == 0 ? *first_map : *second_map).Apply(*frame, {.threads = 2})
                     : frame.status();
      if (!mapped.ok()) {
        std::cerr << fmt::format("skipped  {} and its pair: {} {}\n", path.filename().string(),
                                 path.string(), std::string(mapped.status().message()));
        ok = false;
        break;
      }
      rectified[k] = ToMat(*mapped).clone();
      const fs::path target = out / names[size_t(k)] / (path.stem().string() + ".png");
      if (!cv::imwrite(target.string(), rectified[k])) {
        return Fail(1, fmt::format("cannot write {}", target.string()));
      }
    }
    if (!ok) {
      ++skipped;
      continue;
    }
    // Side by side, lines every 32 rows: a match lies on the same line.
    cv::Mat both;
    cv::hconcat(rectified[0], rectified[1], both);
    cv::cvtColor(both, both, cv::COLOR_GRAY2BGR);
    for (int y = 16; y < both.rows; y += 32) {
      cv::line(both, cv::Point(0, y), cv::Point(both.cols - 1, y), cv::Scalar(0, 200, 0), 1);
    }
    const fs::path target = out / "side_by_side" / (paths[0][i].stem().string() + ".png");
    if (!cv::imwrite(target.string(), both)) {
      return Fail(1, fmt::format("cannot write {}", target.string()));
    }
    ++written;
  }
  const Eigen::Matrix<double, 3, 4>& p2 = rectification->second_projection;
  std::cout << fmt::format(
      "pair     {} -> {}: baseline {:.2f} mm, rectified f {:.2f} px, {} layout\n", names[0],
      names[1], Eigen::Vector3d(second_from_first.translation.data()).norm() * 1e3, p2(0, 0),
      rectification->vertical ? "vertical" : "horizontal");
  std::cout << fmt::format("valid    {}: x {} y {} {}x{}; {}: x {} y {} {}x{}\n", names[0],
                           rectification->first_valid[0], rectification->first_valid[1],
                           rectification->first_valid[2], rectification->first_valid[3], names[1],
                           rectification->second_valid[0], rectification->second_valid[1],
                           rectification->second_valid[2], rectification->second_valid[3]);
  std::cout << fmt::format("wrote    {} pairs to {} ({}/, {}/, side_by_side/){}\n", written,
                           out.string(), names[0], names[1],
                           skipped > 0 ? fmt::format("; {} skipped", skipped) : "");
  return written > 0 ? 0 : 1;
}

}  // namespace

void AddRectifyCommand(CLI::App& app, int* exit_code) {
  auto* rectify = app.add_subcommand(
      "rectify", "Rectify image pairs of two cameras of a rig calibrated by iris calibrate");
  auto options = std::make_shared<RectifyOptions>();
  rectify->add_option("rig", options->rig_json, "rig.json (iris calibrate --json)")->required();
  rectify->add_option("--pair", options->pair,
                      "The two cameras, FIRST,SECOND (default: the rig's first two)");
  rectify
      ->add_option("--images", options->images,
                   "NAME=DIR for each camera of the pair; the images pair up in name order")
      ->required();
  rectify->add_option("--out", options->out_dir, "Output folder")->required();
  rectify
      ->add_option("--alpha", options->alpha,
                   "0: only valid pixels; 1: every source pixel (cv::stereoRectify's alpha)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  rectify
      ->add_option("--max-megapixels", options->max_megapixels,
                   "Refuse cameras and images of more pixels (read from the header, before "
                   "decoding)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  rectify->callback([options, exit_code] { *exit_code = RunRectify(*options); });
}

}  // namespace iris::cli
