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
#include <iostream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <vector>

#include "commands.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/detect.h"
#include "iris/calib/export.h"
#include "iris/calib/quality.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"
#include "live_calibrate.h"

namespace iris::cli {
namespace {

namespace fs = std::filesystem;

struct CalibrateOptions {
  std::string target_path;
  std::string images_dir;
  std::string model = "radtan5";
  std::string out_yaml;
  std::string out_json;
  std::string out_ros;
  std::string camera_name = "camera";
  bool fix_principal_point = false;
  bool fix_aspect_ratio = false;
  std::vector<std::string> fixed_terms;  // "k1", "p1", ...
  bool sector_based = true;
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

bool IsImageFile(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
         ext == ".tiff";
}

std::optional<Failure> ListImages(const std::string& dir, std::vector<fs::path>* images) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return Failure{2, fmt::format("--images {}: no such folder", dir)};
  if (!fs::is_directory(dir, ec)) {
    return Failure{2, fmt::format("--images {}: not a folder", dir)};
  }
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_regular_file(ec) && IsImageFile(it->path())) images->push_back(it->path());
  }
  if (ec) return Failure{2, fmt::format("--images {}: cannot list: {}", dir, ec.message())};
  if (images->empty()) {
    return Failure{
        2, fmt::format("--images {}: no images (png, jpg, jpeg, bmp, tif) in the folder", dir)};
  }
  std::sort(images->begin(), images->end());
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
        std::pair("--ros", &options.out_ros)}) {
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

struct Image {
  std::string name;
  std::optional<calib::ViewObservations> view;  // empty when rejected
  std::string reason;
};

void PrintSummary(const std::string& images_dir, const geometry::TargetSpec& target,
                  const std::vector<Image>& images, const calib::CalibrationResult& result,
                  const calib::QualityReport& quality, const std::string& model_note) {
  const auto names = calib::ParameterNames(result.camera.model);
  const int rejected = int(
      std::count_if(images.begin(), images.end(), [](const Image& image) { return !image.view; }));
  int solver_rejected = 0;
  std::map<std::string, const calib::ViewResult*> by_name;
  for (const calib::ViewResult& view : result.views) {
    by_name[view.name] = &view;
    solver_rejected += view.corners_used == 0;
  }
  std::string out = fmt::format("images   {} in {}\ntarget   {}\n", images.size(), images_dir,
                                DescribeTarget(target));
  out += fmt::format("views    {} used, {} rejected\n", quality.views_used,
                     rejected + solver_rejected);
  for (const Image& image : images) {
    if (!image.view) {
      out += fmt::format("  {:<24} rejected: {}\n", image.name, image.reason);
      continue;
    }
    const calib::ViewResult& view = *by_name.at(image.name);
    if (view.corners_used == 0) {
      out += fmt::format("  {:<24} rejected by the solver: too few usable corners\n", image.name);
    } else {
      out += fmt::format("  {:<24} {:3d} corners{}  rms {:.3f} px\n", image.name, view.corners_used,
                         view.outliers > 0 ? fmt::format(" ({} outliers)", view.outliers) : "",
                         view.rms_px);
    }
  }
  out += fmt::format("model    {}{}\n", geometry::ModelName(result.camera.model), model_note);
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
  if (quality.warnings.empty()) {
    out += "warnings none\n";
  } else {
    out += fmt::format("warnings {}\n", quality.warnings.size());
    for (const calib::Warning& warning : quality.warnings) {
      out += fmt::format("  {}: {}\n", warning.code, warning.message);
    }
  }
  std::cout << out;
}

int RunCalibrate(const CalibrateOptions& options) {
  std::vector<fs::path> paths;
  if (auto failure = ListImages(options.images_dir, &paths)) return Report(*failure);
  if (auto failure = CheckOutputs(options)) return Report(*failure);

  const std::string target_path = !options.target_path.empty()
                                      ? options.target_path
                                      : (fs::path(options.images_dir) / "target.yaml").string();
  if (options.target_path.empty() && !fs::exists(target_path)) {
    return Report({2, fmt::format("no --target given and {} does not exist (iris grab writes it "
                                  "for sim cameras)",
                                  target_path)});
  }
  absl::StatusOr<geometry::TargetSpec> target = geometry::LoadTargetYaml(target_path);
  if (!target.ok()) {
    return Report(
        {2, fmt::format("target {}: {}", target_path, std::string(target.status().message()))});
  }

  absl::StatusOr<std::vector<geometry::ModelId>> models = ParseModels(options.model);
  if (!models.ok()) {
    return Report(
        {2, fmt::format("--model {}: {}", options.model, std::string(models.status().message()))});
  }
  calib::CalibrationOptions calibration;
  calibration.model = models->front();
  calibration.fix_principal_point = options.fix_principal_point;
  calibration.fix_aspect_ratio = options.fix_aspect_ratio;
  absl::StatusOr<std::vector<int>> fixed = FixedDistortion(options.fixed_terms, *models);
  if (!fixed.ok()) return Report({2, std::string(fixed.status().message())});
  calibration.fixed_distortion = *fixed;

  // Detection, with progress: slow per image when the fallback detector has
  // to run (iris_detect_bench times both).
  calib::DetectOptions detect;
  detect.sector_based_fallback = options.sector_based;
  const bool interactive = isatty(STDERR_FILENO);
  std::vector<Image> images;
  std::vector<calib::ViewObservations> views;
  int width = 0, height = 0;
  std::string first_image;
  for (size_t i = 0; i < paths.size(); ++i) {
    Image& image = images.emplace_back();
    image.name = paths[i].filename().string();
    const cv::Mat grey = cv::imread(paths[i].string(), cv::IMREAD_GRAYSCALE);
    if (grey.empty()) {
      image.reason = "cannot be read as an image (corrupt, truncated or not an image)";
    } else if (width == 0) {
      width = grey.cols;
      height = grey.rows;
      first_image = paths[i].string();
    } else if (grey.cols != width || grey.rows != height) {
      if (interactive) std::cerr << "\n";
      return Report(
          {2, fmt::format("{} is {}x{} but {} is {}x{}: all images must come from one "
                          "camera at one resolution",
                          paths[i].string(), grey.cols, grey.rows, first_image, width, height)});
    }
    if (!grey.empty()) {
      const calib::GreyImage view_image{grey.cols, grey.rows, int(grey.step), grey.data};
      absl::StatusOr<calib::TargetDetection> detection =
          calib::DetectTarget(*target, view_image, detect);
      if (detection.ok()) {
        image.view = calib::ViewObservations{image.name, std::move(detection->corners)};
        views.push_back(*image.view);
      } else {
        image.reason = std::string(detection.status().message());
      }
    }
    const std::string progress =
        fmt::format("detecting [{}/{}] {} target(s) found", i + 1, paths.size(), views.size());
    if (interactive) {
      std::cerr << "\r" << progress << std::flush;
    } else if ((i + 1) % 10 == 0 || i + 1 == paths.size()) {
      std::cerr << progress << "\n";
    }
  }
  if (interactive) std::cerr << "\n";

  const size_t min_views = options.fix_principal_point ? 1 : 2;
  if (views.size() < min_views) {
    std::string reasons;
    for (const Image& image : images) {
      if (!image.view) reasons += fmt::format("\n  {}: {}", image.name, image.reason);
    }
    return Report(
        {2, fmt::format("{}: too few usable views: the target was found in {} of {} "
                        "image(s), at least {} needed{}",
                        options.images_dir, views.size(), images.size(), min_views, reasons)});
  }

  calib::CalibrationResult result;
  std::string model_note;
  if (models->size() == 1) {
    absl::StatusOr<calib::CalibrationResult> solved =
        calib::Calibrate(*target, views, width, height, calibration);
    if (!solved.ok()) {
      const int code = solved.status().code() == absl::StatusCode::kInternal ? 1 : 2;
      return Report({code, fmt::format("{}: {}", options.images_dir,
                                       std::string(solved.status().message()))});
    }
    result = *std::move(solved);
  } else {
    absl::StatusOr<calib::ModelChoice> choice =
        calib::ChooseModel(*target, views, width, height, *models, calibration);
    if (!choice.ok()) {
      const int code = choice.status().code() == absl::StatusCode::kInternal ? 1 : 2;
      return Report({code, fmt::format("{}: {}", options.images_dir,
                                       std::string(choice.status().message()))});
    }
    result = choice->result();
    model_note = fmt::format(" (of {}: {})", options.model, choice->reason);
  }
  absl::StatusOr<calib::QualityReport> quality = calib::AssessCalibration(*target, views, result);
  if (!quality.ok()) return Report({1, std::string(quality.status().message())});
  PrintSummary(options.images_dir, *target, images, result, *quality, model_note);

  // The record lists every image, in folder order.
  calib::CalibrationRecord solved = calib::MakeCalibrationRecord(result, &*quality);
  calib::CalibrationRecord record = solved;
  record.views.clear();
  record.calibration_time = UtcNow();
  record.camera_name = options.camera_name;
  size_t next_solved = 0;
  for (const Image& image : images) {
    if (image.view) {
      record.views.push_back(solved.views[next_solved++]);
    } else {
      record.views.push_back({.name = image.name, .rejected = true, .reason = image.reason});
    }
  }
  std::vector<std::string> written;
  for (const auto& [path, write] : {std::pair(&options.out_yaml, &calib::WriteOpenCvYaml),
                                    std::pair(&options.out_json, &calib::WriteJson),
                                    std::pair(&options.out_ros, &calib::WriteRosYaml)}) {
    if (path->empty()) continue;
    if (absl::Status status = write(record, *path); !status.ok()) {
      return Report({1, std::string(status.message())});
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
  return 0;
}

}  // namespace

void AddCalibrateCommand(CLI::App& app, int* exit_code) {
  auto* calibrate = app.add_subcommand(
      "calibrate",
      "Calibrate a camera from a folder of images of a calibration target (--images), or live "
      "on an irisd (--camera)");
  auto options = std::make_shared<CalibrateOptions>();
  calibrate->add_option("--images", options->images_dir,
                        "Folder of images (png, jpg, jpeg, bmp, tif), read in name order");
  calibrate->add_option("--target", options->target_path,
                        "Kalibr target.yaml (default: target.yaml in the images folder, as "
                        "`iris grab` writes for sim cameras)");
  calibrate
      ->add_option("--model", options->model,
                   "Lens model: pinhole, radtan5, radtan8, kb4; or a comma list, simplest "
                   "first, to choose from (auto = radtan5,radtan8)")
      ->capture_default_str();
  calibrate->add_option("--out", options->out_yaml,
                        "Write calib.yaml (OpenCV FileStorage: camera_matrix, "
                        "distortion_coefficients, ...)");
  calibrate->add_option("--json", options->out_json,
                        "Write JSON with the parameters, their std, views, warnings, coverage");
  calibrate->add_option("--ros", options->out_ros, "Write a ROS camera_info YAML");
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
  calibrate->add_flag_callback(
      "--no-sector-based", [options] { options->sector_based = false; },
      "Checkerboards: skip OpenCV's slower sector-based detector when the classic one fails");
  // --camera ID: a live session on an irisd instead (live_calibrate.h).
  auto live = std::make_shared<LiveCalibrateOptions>();
  AddLiveCalibrateOptions(calibrate, live.get());
  calibrate->callback([exit_code, options, live] {
    if (!live->camera_id.empty()) {
      *exit_code = RunLiveCalibrate(
          *live, {options->target_path, options->model, options->out_json, options->out_yaml,
                  options->out_ros, options->fix_principal_point, options->fix_aspect_ratio,
                  options->fixed_terms});
    } else if (options->images_dir.empty()) {
      *exit_code = Report({2, "give --images DIR (offline) or --camera ID (live, over gRPC)"});
    } else {
      *exit_code = RunCalibrate(*options);
    }
  });
}

}  // namespace iris::cli
