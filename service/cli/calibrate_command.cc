// `iris calibrate`: detect the target in a folder of images, solve, check
// the result and write it for OpenCV, ROS and people.
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <string>
#include <vector>

#include "commands.h"
#include "image_files.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/calibrate_views.h"
#include "iris/calib/detect.h"
#include "iris/calib/export.h"
#include "iris/calib/quality.h"
#include "iris/calib/rig.h"
#include "iris/calib/rig_export.h"
#include "iris/calib/stereo.h"
#include "iris/calib/view_selector.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"
#include "iris/image/decode.h"
#include "live_calibrate.h"

namespace iris::cli {
namespace {

namespace fs = std::filesystem;

struct CalibrateOptions {
  std::string target_path;
  // One folder (one camera), or NAME=DIR per camera of a rig.
  std::vector<std::string> images;
  std::string images_dir;  // the one camera's folder
  std::string model = "radtan5";
  std::string out_yaml;
  std::string out_json;
  std::string out_ros;
  std::string out_kalibr;  // rigs: Kalibr camchain.yaml
  double baseline_m = 0;   // rigs: camera 1's nominal distance from camera 0; 0 none
  std::string camera_name = "camera";
  bool fix_principal_point = false;
  bool fix_aspect_ratio = false;
  std::vector<std::string> fixed_terms;  // "k1", "p1", ...
  bool sector_based = true;
  int max_megapixels = int(image::kDefaultMaxPixels / 1'000'000);
};

// What went wrong, and the exit code it earns (2 bad input, 1 failure while running).
struct Failure {
  int exit_code;
  std::string message;
};

int Report(const Failure& failure) {
  std::cerr << "iris calibrate: " << failure.message << "\n";
  return failure.exit_code;
}

std::optional<Failure> ListImages(const std::string& dir, std::vector<fs::path>* images) {
  absl::StatusOr<std::vector<fs::path>> listed = ListImageFiles(dir);
  if (!listed.ok()) return Failure{2, std::string(listed.status().message())};
  *images = *std::move(listed);
  return std::nullopt;
}

absl::StatusOr<std::vector<geometry::ModelId>> ParseModels(const std::string& text) {
  const std::string list = text == "auto" ? "radtan5,radtan8" : text;
  std::vector<geometry::ModelId> models;
  size_t begin = 0;
  while (begin <= list.size()) {
    const size_t end = std::min(list.find(',', begin), list.size());
    absl::StatusOr<geometry::ModelId> model =
        geometry::ParseModelName(std::string_view(list).substr(begin, end - begin));
    if (!model.ok()) return model.status();
    models.push_back(*model);
    begin = end + 1;
  }
  return models;
}

// Indices into the distortion terms of every model in `models` (the same in
// each, or an error).
absl::StatusOr<std::vector<int>> FixedDistortion(const std::vector<std::string>& terms,
                                                 const std::vector<geometry::ModelId>& models) {
  std::vector<int> indices;
  for (const std::string& term : terms) {
    std::optional<int> index;
    for (geometry::ModelId model : models) {
      const std::vector<std::string> names = calib::ParameterNames(model);
      const auto it = std::find(names.begin() + 4, names.end(), term);
      if (it == names.end()) {
        std::string have;
        for (auto n = names.begin() + 4; n != names.end(); ++n) have += " " + *n;
        return absl::InvalidArgumentError(fmt::format("--fix-{}: model {} has no {} (its terms:{})",
                                                      term, geometry::ModelName(model), term,
                                                      have.empty() ? " none" : have));
      }
      const int i = int(it - names.begin()) - 4;
      if (index && *index != i) {
        return absl::InvalidArgumentError(
            fmt::format("--fix-{}: {} is a different term in the models compared", term, term));
      }
      index = i;
    }
    indices.push_back(*index);
  }
  return indices;
}

std::string DescribeTarget(const geometry::TargetSpec& target) {
  if (const auto* board = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    return fmt::format("checkerboard {}x{} inner corners, {:g} x {:g} m", board->cols, board->rows,
                       board->col_spacing_m, board->row_spacing_m);
  }
  if (const auto* board = std::get_if<geometry::CharucoSpec>(&target.board)) {
    return fmt::format("charuco {}x{} squares of {:g} m, {} markers of {:g} m{}", board->squares_x,
                       board->squares_y, board->square_size_m, board->dictionary,
                       board->marker_size_m, board->legacy_pattern ? " (legacy pattern)" : "");
  }
  const auto& grid = std::get<geometry::AprilGridSpec>(target.board);
  return fmt::format("aprilgrid {}x{} tags of {:g} m", grid.tag_cols, grid.tag_rows,
                     grid.tag_size_m);
}

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

// Every output's folder must exist before the long work starts.
std::optional<Failure> CheckOutputs(const CalibrateOptions& options) {
  for (const auto& [flag, path] :
       {std::pair("--out", &options.out_yaml), std::pair("--json", &options.out_json),
        std::pair("--ros", &options.out_ros), std::pair("--kalibr", &options.out_kalibr)}) {
    if (path->empty()) continue;
    const fs::path parent = fs::path(*path).parent_path();
    std::error_code ec;
    if (!parent.empty() && !fs::is_directory(parent, ec)) {
      return Failure{2,
                     fmt::format("{} {}: folder {} does not exist", flag, *path, parent.string())};
    }
    if (fs::is_directory(*path, ec)) {
      return Failure{2, fmt::format("{} {}: is a folder, expected a file name", flag, *path)};
    }
  }
  return std::nullopt;
}

// What the run works from, once the flags and the target are read.
struct Inputs {
  std::vector<fs::path> paths;  // the images, in name order
  geometry::TargetSpec target;
  std::vector<geometry::ModelId> models;  // simplest first
  calib::CalibrationOptions calibration;
};

// --target, or target.yaml in `images_dir`.
absl::StatusOr<geometry::TargetSpec> LoadTarget(const CalibrateOptions& options,
                                                const std::string& images_dir) {
  const std::string target_path = !options.target_path.empty()
                                      ? options.target_path
                                      : (fs::path(images_dir) / "target.yaml").string();
  if (options.target_path.empty() && !fs::exists(target_path)) {
    return absl::InvalidArgumentError(
        fmt::format("no --target given and {} does not exist (iris grab writes it for sim "
                    "cameras)",
                    target_path));
  }
  absl::StatusOr<geometry::TargetSpec> target = geometry::LoadTargetYaml(target_path);
  if (!target.ok()) {
    // The message starts with the path.
    return absl::InvalidArgumentError(
        fmt::format("target {}", std::string(target.status().message())));
  }
  return target;
}

std::optional<Failure> LoadInputs(const CalibrateOptions& options, Inputs* inputs) {
  if (auto failure = ListImages(options.images_dir, &inputs->paths)) return failure;
  if (auto failure = CheckOutputs(options)) return failure;

  absl::StatusOr<geometry::TargetSpec> target = LoadTarget(options, options.images_dir);
  if (!target.ok()) return Failure{2, std::string(target.status().message())};
  inputs->target = *std::move(target);

  absl::StatusOr<std::vector<geometry::ModelId>> models = ParseModels(options.model);
  if (!models.ok()) {
    return Failure{
        2, fmt::format("--model {}: {}", options.model, std::string(models.status().message()))};
  }
  inputs->models = *std::move(models);
  calib::CalibrationOptions& calibration = inputs->calibration;
  calibration.model = inputs->models.front();
  calibration.fix_principal_point = options.fix_principal_point;
  calibration.fix_aspect_ratio = options.fix_aspect_ratio;
  absl::StatusOr<std::vector<int>> fixed = FixedDistortion(options.fixed_terms, inputs->models);
  if (!fixed.ok()) return Failure{2, std::string(fixed.status().message())};
  calibration.fixed_distortion = *fixed;
  return std::nullopt;
}

// The images read and searched for the target: one view per image, in
// folder order.
struct Detected {
  std::vector<calib::CalibrationView> views;
  int width = 0;  // of every readable image
  int height = 0;
};

// Detection, with progress: slow per image when the fallback detector has
// to run (iris_detect_bench times both). Each image's header is read before
// it is decoded: one too large or corrupt is skipped with the reason, one of
// another size than the first readable image stops the run.
std::optional<Failure> DetectViews(const CalibrateOptions& options,
                                   const geometry::TargetSpec& target,
                                   const std::vector<fs::path>& paths, const std::string& label,
                                   Detected* detected) {
  calib::DetectOptions detect;
  detect.sector_based_fallback = options.sector_based;
  const int64_t max_pixels = int64_t(options.max_megapixels) * 1'000'000;
  const bool interactive = isatty(STDERR_FILENO);
  std::string first_image;
  int found = 0;
  for (size_t i = 0; i < paths.size(); ++i) {
    const std::string name = paths[i].filename().string();
    absl::StatusOr<image::GreyImageBuffer> grey = [&]() -> absl::StatusOr<image::GreyImageBuffer> {
      absl::StatusOr<std::vector<uint8_t>> bytes = ReadImageFile(paths[i], max_pixels);
      if (!bytes.ok()) return bytes.status();
      absl::StatusOr<image::ImageHeader> header = image::ReadImageHeader(*bytes);
      if (!header.ok()) return header.status();
      if (header->Pixels() > max_pixels) {
        return absl::ResourceExhaustedError(
            fmt::format("{} declares {}x{} pixels ({:.1f} MP), over the limit of {} MP",
                        image::FormatName(header->format), header->width, header->height,
                        double(header->Pixels()) * 1e-6, options.max_megapixels));
      }
      if (detected->width != 0 &&
          (header->width != detected->width || header->height != detected->height)) {
        return absl::FailedPreconditionError(
            fmt::format("{} is {}x{} but {} is {}x{}: all images must come from one camera at "
                        "one resolution",
                        paths[i].string(), header->width, header->height, first_image,
                        detected->width, detected->height));
      }
      return image::DecodeGrey(*bytes, {.max_pixels = max_pixels});
    }();
    if (grey.status().code() == absl::StatusCode::kFailedPrecondition) {
      if (interactive) std::cerr << "\n";
      return Failure{2, std::string(grey.status().message())};
    }
    if (!grey.ok()) {
      detected->views.push_back(
          calib::CalibrationView::Rejected(name, SkipReason(paths[i], grey.status())));
    } else {
      if (detected->width == 0) {
        detected->width = grey->width;
        detected->height = grey->height;
        first_image = paths[i].string();
      }
      const calib::GreyImage pixels{grey->width, grey->height, grey->width, grey->pixels.data()};
      absl::StatusOr<calib::TargetDetection> detection = absl::InternalError("not run");
      try {
        detection = calib::DetectTarget(target, pixels, detect);
      } catch (const std::exception& e) {  // OpenCV's, e.g. out of memory
        detection = absl::InternalError(fmt::format("detection failed: {}", e.what()));
      }
      if (detection.ok()) {
        detected->views.push_back(
            calib::CalibrationView::Found({name, std::move(detection->corners)}));
        ++found;
      } else {
        detected->views.push_back(
            calib::CalibrationView::Rejected(name, std::string(detection.status().message())));
      }
    }
    const std::string progress =
        fmt::format("{}detecting [{}/{}] {} target(s) found", label, i + 1, paths.size(), found);
    if (interactive) {
      std::cerr << "\r" << progress << std::flush;
    } else if ((i + 1) % 10 == 0 || i + 1 == paths.size()) {
      std::cerr << progress << "\n";
    }
  }
  if (interactive) std::cerr << "\n";
  return std::nullopt;
}

// "img_03.png nearly repeats img_02.png (...)" for each found view that the
// live session's "new" test would take for a repeat of an earlier one: such
// an image adds little information, though it is still used.
std::vector<std::string> RepeatedViews(const geometry::TargetSpec& target,
                                       const Detected& detected) {
  absl::StatusOr<calib::ViewSelector> selector =
      calib::ViewSelector::Create(target, detected.width, detected.height);
  if (!selector.ok()) return {};
  std::vector<std::string> repeats;
  for (const calib::CalibrationView& view : detected.views) {
    if (!view.found) continue;
    const std::vector<calib::CornerObservation>& corners = view.observations.corners;
    if (std::optional<calib::ViewRepeat> repeat = selector->FindRepeat(corners)) {
      repeats.push_back(fmt::format(
          "{} nearly repeats {} (the board moved {:.0f}% of the image, turned {:.0f} deg, "
          "changed size {:.0f}%): it adds little; move or tilt the board more between images",
          view.observations.name, selector->taken()[repeat->taken].name, 100 * repeat->moved,
          repeat->turned_deg, 100 * repeat->scale_change));
    }
    selector->Take(view.observations.name, corners);
  }
  return repeats;
}

// The images: used, or rejected by the detector or by the solver, and the
// near-duplicates among them.
std::string DescribeViews(const std::string& images_dir, const geometry::TargetSpec& target,
                          const Detected& detected, const calib::ViewsCalibration& calibration) {
  const std::vector<calib::ViewRecord>& records = calibration.record.views;
  const int rejected = int(std::count_if(
      records.begin(), records.end(), [](const calib::ViewRecord& view) { return view.rejected; }));
  std::string out = fmt::format("images   {} in {}\ntarget   {}\n", detected.views.size(),
                                images_dir, DescribeTarget(target));
  out += fmt::format("views    {} used, {} rejected\n", calibration.quality.views_used, rejected);
  // One record per view, in the same order (CalibrateViews).
  for (size_t i = 0; i < records.size(); ++i) {
    const calib::ViewRecord& view = records[i];
    if (!detected.views[i].found) {
      out += fmt::format("  {:<24} rejected: {}\n", view.name, view.reason);
    } else if (view.rejected) {
      out += fmt::format("  {:<24} rejected by the solver: too few usable corners\n", view.name);
    } else {
      out += fmt::format("  {:<24} {:3d} corners{}  rms {:.3f} px\n", view.name, view.corners,
                         view.outliers > 0 ? fmt::format(" ({} outliers)", view.outliers) : "",
                         view.rms_px);
    }
  }
  for (const std::string& repeat : RepeatedViews(target, detected)) {
    out += fmt::format("  warning: {}\n", repeat);
  }
  return out;
}

// "warnings none", or their count and one line each.
std::string DescribeWarnings(const std::vector<calib::Warning>& warnings) {
  if (warnings.empty()) return "warnings none\n";
  std::string out = fmt::format("warnings {}\n", warnings.size());
  for (const calib::Warning& warning : warnings) {
    out += fmt::format("  {}: {}\n", warning.code, warning.message);
  }
  return out;
}

// The lens, its uncertainty, and how well the views support it.
std::string DescribeFit(const calib::CalibrationResult& result, const calib::QualityReport& quality,
                        const std::string& model_note) {
  const auto names = calib::ParameterNames(result.camera.model);
  std::string out =
      fmt::format("model    {}{}\n", geometry::ModelName(result.camera.model), model_note);
  out += fmt::format("rms      {:.4f} px over {} corners, {} outlier(s)\n", result.rms_px,
                     result.corners_used, result.outliers);
  const auto params = result.camera.Params();
  for (size_t i = 0; i < params.size(); ++i) {
    const std::string std =
        i < result.param_std.size() ? fmt::format("{:.4g}", result.param_std[i]) : "?";
    out += i < 4 ? fmt::format("{:<8} {:.3f} ± {} px\n", names[i], params[i], std)
                 : fmt::format("{:<8} {:.6f} ± {}\n", names[i], params[i], std);
  }
  const calib::CoverageGrid& grid = quality.coverage;
  out += fmt::format(
      "coverage {:.0f}% of {}x{} cells hold corners; hull {:.0f}% of the image; data reach "
      "{:.0f} of {:.0f} px from the principal point\n",
      100 * grid.covered_fraction, grid.cols, grid.rows, 100 * quality.region.area_fraction,
      quality.region.max_radius_px, quality.region.corner_radius_px);
  for (int row = 0; row < grid.rows; ++row) {
    out += "        ";
    for (int col = 0; col < grid.cols; ++col) out += fmt::format(" {:4d}", grid.Count(row, col));
    out += "\n";
  }
  const calib::Histogram& tilt = quality.poses.tilt_deg;
  out += "tilt     ";
  for (size_t b = 0; b < tilt.counts.size(); ++b) {
    if (tilt.counts[b] == 0) continue;
    out += fmt::format(" {:.0f}-{:.0f} deg: {}", tilt.lo + double(b) * tilt.BinWidth(),
                       tilt.lo + double(b + 1) * tilt.BinWidth(), tilt.counts[b]);
  }
  out += fmt::format("  (normals span {:.1f} deg)\n", quality.poses.tilt_spread_deg);
  const calib::Histogram& distance = quality.poses.distance_m;
  out += fmt::format("distance {:.3f}..{:.3f} m:", distance.lo, distance.hi);
  for (int count : distance.counts) out += fmt::format(" {}", count);
  out += fmt::format("\nfov      {:.1f} deg horizontal; distortion {}\n", quality.hfov_deg,
                     quality.distortion.monotonic ? "monotonic over the image"
                                                  : fmt::format("folds back at {:.0f} px",
                                                                quality.distortion.fold_radius_px));
  return out + DescribeWarnings(quality.warnings);
}

// The record to every file asked for, and which were written.
std::optional<Failure> WriteOutputs(const CalibrateOptions& options,
                                    const calib::CalibrationRecord& record) {
  std::vector<std::string> written;
  for (const auto& [path, write] : {std::pair(&options.out_yaml, &calib::WriteOpenCvYaml),
                                    std::pair(&options.out_json, &calib::WriteJson),
                                    std::pair(&options.out_ros, &calib::WriteRosYaml)}) {
    if (path->empty()) continue;
    if (absl::Status status = write(record, *path); !status.ok()) {
      return Failure{1, std::string(status.message())};
    }
    written.push_back(*path);
  }
  if (written.empty()) {
    std::cout << "wrote    nothing (use --out calib.yaml, --json FILE or --ros FILE)\n";
  } else {
    std::string list;
    for (const std::string& path : written) list += (list.empty() ? "" : ", ") + path;
    std::cout << "wrote    " << list << "\n";
  }
  return std::nullopt;
}

int RunCalibrate(const CalibrateOptions& options) {
  if (!options.out_kalibr.empty() || options.baseline_m > 0) {
    return Report({2, "--kalibr and --baseline-m are for rigs: give --images NAME=DIR per camera"});
  }
  Inputs inputs;
  if (auto failure = LoadInputs(options, &inputs)) return Report(*failure);
  Detected detected;
  if (auto failure = DetectViews(options, inputs.target, inputs.paths, "", &detected)) {
    return Report(*failure);
  }

  absl::StatusOr<calib::ViewsCalibration> calibration =
      calib::CalibrateViews(inputs.target, detected.views, detected.width, detected.height,
                            inputs.models, inputs.calibration);
  if (!calibration.ok()) {
    const int code = calibration.status().code() == absl::StatusCode::kInternal ? 1 : 2;
    return Report({code, fmt::format("{}: {}", options.images_dir,
                                     std::string(calibration.status().message()))});
  }
  const std::string model_note =
      calibration->model_choice
          ? fmt::format(" (of {}: {})", options.model, calibration->model_choice->reason)
          : "";
  std::cout << DescribeViews(options.images_dir, inputs.target, detected, *calibration)
            << DescribeFit(calibration->result, calibration->quality, model_note);

  calib::CalibrationRecord& record = calibration->record;
  record.calibration_time = UtcNow();
  record.camera_name = options.camera_name;
  if (auto failure = WriteOutputs(options, record)) return Report(*failure);
  return 0;
}

// A rig: --images NAME=DIR per camera, the folders' images paired by name order.
struct RigCameraInput {
  std::string name;
  std::string dir;
  geometry::ModelId model = geometry::ModelId::kRadTan5;
  std::vector<fs::path> paths;
  Detected detected;
};

std::optional<Failure> ParseRigCameras(const CalibrateOptions& options,
                                       std::vector<RigCameraInput>* cameras) {
  for (const std::string& entry : options.images) {
    const size_t equals = entry.find('=');
    if (equals == std::string::npos || equals == 0 || equals + 1 == entry.size()) {
      return Failure{2, fmt::format("--images {}: for a rig give NAME=DIR for every camera, e.g. "
                                    "--images left=DIR0 --images right=DIR1",
                                    entry)};
    }
    RigCameraInput camera{entry.substr(0, equals), entry.substr(equals + 1)};
    for (const RigCameraInput& other : *cameras) {
      if (other.name == camera.name) {
        return Failure{2, fmt::format("--images: camera name '{}' is given twice", camera.name)};
      }
    }
    cameras->push_back(std::move(camera));
  }
  if (cameras->size() < 2) {
    return Failure{2, fmt::format("--images {}: a rig needs at least 2 cameras (NAME=DIR each); "
                                  "for one camera give the folder alone",
                                  options.images[0])};
  }
  // --model: one model for all, or NAME=MODEL per camera.
  if (options.model.find('=') == std::string::npos) {
    absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(options.model);
    if (!model.ok()) {
      return Failure{2, fmt::format("--model {}: a rig takes one model for every camera, or "
                                    "NAME=MODEL per camera (e.g. left=radtan5,right=kb4): {}",
                                    options.model, std::string(model.status().message()))};
    }
    for (RigCameraInput& camera : *cameras) camera.model = *model;
    return std::nullopt;
  }
  std::vector<bool> given(cameras->size(), false);
  for (size_t begin = 0; begin <= options.model.size();) {
    const size_t end = std::min(options.model.find(',', begin), options.model.size());
    const std::string item = options.model.substr(begin, end - begin);
    begin = end + 1;
    const size_t equals = item.find('=');
    const std::string name = item.substr(0, equals);
    auto it = std::find_if(cameras->begin(), cameras->end(),
                           [&](const RigCameraInput& camera) { return camera.name == name; });
    if (equals == std::string::npos || it == cameras->end()) {
      return Failure{2, fmt::format("--model {}: '{}' is not NAME=MODEL for a camera of "
                                    "--images",
                                    options.model, item)};
    }
    absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(item.substr(equals + 1));
    if (!model.ok()) {
      return Failure{
          2, fmt::format("--model {}: {}", options.model, std::string(model.status().message()))};
    }
    it->model = *model;
    given[size_t(it - cameras->begin())] = true;
  }
  for (size_t c = 0; c < cameras->size(); ++c) {
    if (!given[c]) {
      return Failure{
          2, fmt::format("--model {}: no model for camera {}", options.model, (*cameras)[c].name)};
    }
  }
  return std::nullopt;
}

std::string DescribeRig(const std::vector<RigCameraInput>& inputs, const calib::RigRecord& record,
                        const std::optional<std::string>& rectification_note) {
  const calib::RigCalibrationResult& rig = record.rig;
  std::string out = fmt::format(
      "rig      {} cameras, {} views each; rms {:.4f} px over {} "
      "corners, {} outlier(s), {:.2f} s\n",
      rig.cameras.size(), rig.rig_from_board.size(), rig.rms_px, rig.corners_used, rig.outliers,
      rig.solve_seconds);
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const calib::RigCameraResult& camera = rig.cameras[c];
    const auto p = camera.camera.Params();
    out +=
        fmt::format("{:<8} {} ({} images): target in {}, {} {}x{}, rms {:.4f} px ({:.4f} alone)\n",
                    camera.name, inputs[c].dir, inputs[c].paths.size(), camera.views_seen,
                    geometry::ModelName(camera.camera.model), camera.camera.width,
                    camera.camera.height, camera.rms_px, camera.rms_alone_px);
    out += fmt::format(
        "         fx {:.3f} ± {:.3g}  fy {:.3f} ± {:.3g}  cx {:.3f} ± {:.3g}  cy "
        "{:.3f} ± {:.3g} px\n",
        p[0], camera.param_std[0], p[1], camera.param_std[1], p[2], camera.param_std[2], p[3],
        camera.param_std[3]);
    for (const calib::ViewRecord& view : record.cameras[c].views) {
      if (view.rejected) out += fmt::format("  {:<24} rejected: {}\n", view.name, view.reason);
    }
    if (c == 0) continue;
    const std::array<double, 3> angle_axis = camera.cam_from_rig.AngleAxis();
    const double angle_deg =
        std::sqrt(angle_axis[0] * angle_axis[0] + angle_axis[1] * angle_axis[1] +
                  angle_axis[2] * angle_axis[2]) *
        180 / 3.14159265358979323846;
    const auto& t = camera.cam_from_rig.translation;
    out += fmt::format(
        "         from {}: baseline {:.2f} ± {:.3f} mm, t [{:.2f} {:.2f} {:.2f}] ± [{:.3f} {:.3f} "
        "{:.3f}] mm, rotation {:.3f} deg (± [{:.4f} {:.4f} {:.4f}]), {} shared views\n",
        rig.cameras[0].name, camera.baseline_m * 1e3, camera.baseline_std_mm, t[0] * 1e3,
        t[1] * 1e3, t[2] * 1e3, camera.translation_std_mm[0], camera.translation_std_mm[1],
        camera.translation_std_mm[2], angle_deg, camera.rotation_std_deg[0],
        camera.rotation_std_deg[1], camera.rotation_std_deg[2], rig.shared_views[0][c]);
  }
  if (rectification_note) out += fmt::format("rectify  {}\n", *rectification_note);
  return out + DescribeWarnings(rig.warnings);
}

std::optional<Failure> WriteRigOutputs(const CalibrateOptions& options,
                                       const calib::RigRecord& record) {
  std::vector<std::string> written;
  auto write = [&](const std::string& path, const std::string& text) -> std::optional<Failure> {
    if (absl::Status status = calib::WriteFileAtomically(path, text); !status.ok()) {
      return Failure{1, std::string(status.message())};
    }
    written.push_back(path);
    return std::nullopt;
  };
  if (!options.out_json.empty()) {
    if (auto failure = write(options.out_json, calib::RigToJson(record))) return failure;
  }
  if (!options.out_yaml.empty()) {
    absl::StatusOr<std::string> yaml = calib::ToStereoOpenCvYaml(record);
    if (!yaml.ok())
      return Failure{2, fmt::format("--out: {}", std::string(yaml.status().message()))};
    if (auto failure = write(options.out_yaml, *yaml)) return failure;
  }
  if (!options.out_kalibr.empty()) {
    absl::StatusOr<std::string> yaml = calib::ToKalibrCamchain(record);
    if (!yaml.ok()) {
      return Failure{2, fmt::format("--kalibr: {}", std::string(yaml.status().message()))};
    }
    if (auto failure = write(options.out_kalibr, *yaml)) return failure;
  }
  if (!options.out_ros.empty()) {
    const fs::path ros(options.out_ros);
    for (const calib::CalibrationRecord& camera : record.cameras) {
      const fs::path path = ros.parent_path() / (ros.stem().string() + "_" + camera.camera_name +
                                                 ros.extension().string());
      if (auto failure = write(path.string(), calib::ToRosYaml(camera))) return failure;
    }
  }
  std::cout << "wrote    "
            << (written.empty() ? "nothing (use --json rig.json, --out stereo.yaml, --kalibr "
                                  "camchain.yaml or --ros FILE)"
                                : fmt::format("{}", fmt::join(written, ", ")))
            << "\n";
  return std::nullopt;
}

int RunCalibrateRig(const CalibrateOptions& options) {
  std::vector<RigCameraInput> cameras;
  if (auto failure = ParseRigCameras(options, &cameras)) return Report(*failure);
  for (RigCameraInput& camera : cameras) {
    if (auto failure = ListImages(camera.dir, &camera.paths)) {
      return Report(
          {failure->exit_code, fmt::format("camera {}: {}", camera.name, failure->message)});
    }
  }
  for (const RigCameraInput& camera : cameras) {
    if (camera.paths.size() != cameras[0].paths.size()) {
      return Report({2, fmt::format("--images: {} has {} images but {} has {}: the folders must "
                                    "hold one image per instant, paired by name order",
                                    camera.dir, camera.paths.size(), cameras[0].dir,
                                    cameras[0].paths.size())});
    }
  }
  if (auto failure = CheckOutputs(options)) return Report(*failure);
  if (options.fix_principal_point || options.fix_aspect_ratio) {
    return Report({2,
                   "--fix-principal-point and --fix-aspect-ratio are for one camera; a rig "
                   "holds distortion terms only (--fix-k3, --fix-tangential, ...)"});
  }
  std::vector<geometry::ModelId> models;
  for (const RigCameraInput& camera : cameras) models.push_back(camera.model);
  absl::StatusOr<std::vector<int>> fixed = FixedDistortion(options.fixed_terms, models);
  if (!fixed.ok()) return Report({2, std::string(fixed.status().message())});
  absl::StatusOr<geometry::TargetSpec> target = LoadTarget(options, cameras[0].dir);
  if (!target.ok()) return Report({2, std::string(target.status().message())});

  std::vector<calib::RigCameraViews> views;
  std::vector<std::vector<std::string>> not_found;
  for (RigCameraInput& camera : cameras) {
    if (auto failure =
            DetectViews(options, *target, camera.paths, camera.name + ": ", &camera.detected)) {
      return Report(*failure);
    }
    calib::RigCameraViews& out = views.emplace_back();
    out.name = camera.name;
    out.model = camera.model;
    out.width = camera.detected.width;
    out.height = camera.detected.height;
    std::vector<std::string>& reasons = not_found.emplace_back();
    for (const calib::CalibrationView& view : camera.detected.views) {
      out.views.push_back(view.found ? view.observations
                                     : calib::ViewObservations{view.observations.name, {}});
      reasons.push_back(view.found ? "" : view.reason);
    }
  }
  calib::RigCalibrationOptions rig_options;
  rig_options.solve.fixed_distortion = *fixed;
  if (options.baseline_m > 0) rig_options.nominal_baseline_m = options.baseline_m;
  absl::StatusOr<calib::RigCalibrationResult> rig =
      calib::CalibrateRig(*target, views, rig_options);
  if (!rig.ok()) {
    const int code = rig.status().code() == absl::StatusCode::kInternal ? 1 : 2;
    return Report({code, std::string(rig.status().message())});
  }
  std::optional<calib::StereoRectification> rectification;
  std::optional<std::string> rectification_note;
  absl::StatusOr<calib::StereoRectification> rectified = calib::RectifyStereo(
      rig->cameras[0].camera, rig->cameras[1].camera, rig->cameras[1].cam_from_rig);
  if (rectified.ok()) {
    rectification = *rectified;
  } else {
    rectification_note =
        fmt::format("{} and {} not rectified: {}", rig->cameras[0].name, rig->cameras[1].name,
                    std::string(rectified.status().message()));
  }
  calib::RigRecord record = calib::MakeRigRecord(*rig, not_found, rectification);
  record.calibration_time = UtcNow();
  std::cout << fmt::format("target   {}\n", DescribeTarget(*target))
            << DescribeRig(cameras, record, rectification_note);
  if (auto failure = WriteRigOutputs(options, record)) return Report(*failure);
  return 0;
}

}  // namespace

void AddCalibrateCommand(CLI::App& app, int* exit_code) {
  auto* calibrate = app.add_subcommand(
      "calibrate",
      "Calibrate a camera from a folder of images of a calibration target (--images), or live "
      "on an irisd (--camera)");
  auto options = std::make_shared<CalibrateOptions>();
  calibrate->add_option(
      "--images", options->images,
      "Folder of PNG and JPEG images, read in name order (bmp, tif: skipped, with the reason); "
      "for a rig, NAME=DIR once per camera, the folders' images paired by name order");
  calibrate->add_option("--target", options->target_path,
                        "Kalibr target.yaml (default: target.yaml in the images folder, as "
                        "`iris grab` writes for sim cameras)");
  calibrate
      ->add_option("--model", options->model,
                   "Lens model: " + geometry::ModelNameList() +
                       "; or a comma list, simplest first, to choose from (auto = "
                       "radtan5,radtan8)")
      ->capture_default_str();
  calibrate->add_option("--out", options->out_yaml,
                        "Write calib.yaml (OpenCV FileStorage: camera_matrix, "
                        "distortion_coefficients, ...)");
  calibrate->add_option("--json", options->out_json,
                        "Write JSON with the parameters, their std, views, warnings, coverage");
  calibrate->add_option("--ros", options->out_ros,
                        "Write a ROS camera_info YAML (a rig: one per camera, FILE's name + _NAME, "
                        "the first two rectified)");
  calibrate->add_option("--kalibr", options->out_kalibr, "Rigs: write Kalibr's camchain.yaml");
  calibrate
      ->add_option("--baseline-m", options->baseline_m,
                   "Rigs: the nominal distance from the first camera to the second, metres: "
                   "warn when the calibrated one is far from it")
      ->check(CLI::PositiveNumber);
  calibrate->add_option("--camera-name", options->camera_name, "camera_name in the ROS file")
      ->capture_default_str();
  calibrate->add_flag("--fix-principal-point", options->fix_principal_point,
                      "Hold cx, cy at the image centre");
  calibrate->add_flag("--fix-aspect-ratio", options->fix_aspect_ratio, "Solve with fx = fy");
  for (const char* term : {"k1", "k2", "k3", "k4", "k5", "k6"}) {
    calibrate->add_flag_callback(
        fmt::format("--fix-{}", term), [options, term] { options->fixed_terms.push_back(term); },
        fmt::format("Hold distortion term {} at 0", term));
  }
  calibrate->add_flag_callback(
      "--fix-tangential",
      [options] {
        options->fixed_terms.insert(options->fixed_terms.end(), {"p1", "p2"});
      },
      "Hold the tangential terms p1, p2 at 0");
  calibrate
      ->add_option("--max-megapixels", options->max_megapixels,
                   "Skip images declaring more pixels (read from the header, before decoding)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  calibrate->add_flag_callback(
      "--no-sector-based", [options] { options->sector_based = false; },
      "Checkerboards: skip OpenCV's slower sector-based detector when the classic one fails");
  // --camera ID: a live session on an irisd instead (live_calibrate.h).
  auto live = std::make_shared<LiveCalibrateOptions>();
  AddLiveCalibrateOptions(calibrate, live.get());
  calibrate->callback([exit_code, options, live] {
    if (live->camera_id.find(',') != std::string::npos) {
      *exit_code = Report(
          {2, fmt::format("--camera {}: live rig sessions are not in irisd yet; save "
                          "synchronised frames of each camera (iris grab) and calibrate them "
                          "with --images NAME=DIR per camera",
                          live->camera_id)});
    } else if (!live->camera_id.empty()) {
      *exit_code = RunLiveCalibrate(
          *live, {options->target_path, options->model, options->out_json, options->out_yaml,
                  options->out_ros, options->fix_principal_point, options->fix_aspect_ratio,
                  options->fixed_terms});
    } else if (options->images.empty()) {
      *exit_code = Report({2, "give --images DIR (offline) or --camera ID (live, over gRPC)"});
    } else if (options->images.size() == 1 && options->images[0].find('=') == std::string::npos) {
      options->images_dir = options->images[0];
      *exit_code = RunCalibrate(*options);
    } else {
      *exit_code = RunCalibrateRig(*options);
    }
  });
}

}  // namespace iris::cli
