#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "commands.h"
#include "iris/backends/backends.h"
#include "iris/calib/export.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/grabber.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::cli {
namespace {

struct GrabOptions {
  std::string uri;
  int count = 10;
  std::string out_dir;
  double timeout_s = 5;
  std::string format;
};

// PNG keeps every bit: Mono8 and Mono16 as grey, everything else as BGR.
absl::Status SavePng(const drivers::Frame& frame, const std::string& path) {
  drivers::Frame image = frame;
  if (frame.format != drivers::PixelFormat::kMono8 &&
      frame.format != drivers::PixelFormat::kMono16) {
    auto bgr = drivers::ToBgr8(frame);
    if (!bgr.ok()) return bgr.status();
    image = *bgr;
  }
  const int type = image.format == drivers::PixelFormat::kMono16  ? CV_16UC1
                   : image.format == drivers::PixelFormat::kMono8 ? CV_8UC1
                                                                  : CV_8UC3;
  const cv::Mat mat(image.height, image.width, type, const_cast<uint8_t*>(image.data.get()),
                    size_t(image.stride));
  if (!cv::imwrite(path, mat)) {
    return absl::InternalError(fmt::format("could not write {}", path));
  }
  return absl::OkStatus();
}

nlohmann::json TruthJson(const sim::FrameTruth& truth) {
  nlohmann::json corners = nlohmann::json::array();
  for (const auto& corner : truth.corners) {
    corners.push_back({{"id", corner.id}, {"x", corner.pixel[0]}, {"y", corner.pixel[1]}});
  }
  return {{"sequence", truth.sequence},
          {"cam_from_board",
           {{"rotation", truth.cam_from_board.rotation},
            {"angle_axis", truth.cam_from_board.AngleAxis()},
            {"translation", truth.cam_from_board.translation}}},
          {"corners", corners}};
}

absl::Status WriteText(const std::string& text, const std::string& path) {
  std::ofstream out(path);
  out << text;
  if (!out) return absl::InternalError(fmt::format("could not write {}", path));
  return absl::OkStatus();
}

int Fail(std::string_view what, const absl::Status& status, int code) {
  std::cerr << fmt::format("iris grab: {}: {}\n", what, std::string(status.message()));
  return code;
}

int RunGrab(const GrabOptions& options) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(options.out_dir, ec);
  if (ec) {
    std::cerr << fmt::format("iris grab: cannot create {}: {}\n", options.out_dir, ec.message());
    return 2;
  }

  // The simulator's scene gives ground truth for every frame it renders.
  std::optional<sim::SimScene> scene;
  if (auto uri = drivers::ParseCameraUri(options.uri); uri.ok() && uri->scheme == "sim") {
    auto parsed = sim::SceneFromUri(*uri);
    if (!parsed.ok()) return Fail(options.uri, parsed.status(), 2);
    scene = *parsed;
  }

  auto source = backends::AllBackends().Open(options.uri);
  if (!source.ok()) return Fail(options.uri, source.status(), 2);
  drivers::GrabberOptions grabber_options;
  if (!options.format.empty()) {
    auto format = drivers::ParsePixelFormat(options.format);
    if (!format.ok()) return Fail("--format", format.status(), 2);
    grabber_options.stream.format = *format;
  }
  auto grabber = drivers::Grabber::Start(std::move(*source), grabber_options);
  if (!grabber.ok()) return Fail(options.uri, grabber.status(), 1);
  // Saving PNGs is slower than some cameras: buffer a few frames and count
  // what still has to be dropped.
  auto queue = (*grabber)->Subscribe({drivers::QueuePolicy::kDropOldest, 16});

  if (scene) {
    if (auto s = WriteText(calib::CameraToJson(scene->camera), options.out_dir + "/camera.json");
        !s.ok())
      return Fail("camera.json", s, 1);
    std::ofstream(options.out_dir + "/target.yaml") << geometry::TargetToYaml(scene->target);
  }

  const bool interactive = isatty(STDERR_FILENO);
  const auto start = std::chrono::steady_clock::now();
  int saved = 0;
  while (saved < options.count) {
    auto frame = queue->Next(absl::Seconds(options.timeout_s));
    if (!frame.ok()) {
      std::cerr << "\n";
      return Fail(fmt::format("after {} frame(s)", saved), frame.status(), 1);
    }
    const std::string stem = fmt::format("{}/frame_{:06d}", options.out_dir, saved);
    if (auto s = SavePng(*frame, stem + ".png"); !s.ok()) return Fail(stem, s, 1);
    if (scene) {
      if (auto s = WriteText(TruthJson(sim::TruthForFrame(*scene, frame->sequence)).dump(2) + "\n",
                             stem + ".json");
          !s.ok())
        return Fail(stem, s, 1);
    }
    ++saved;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::string progress = fmt::format("[{}/{}] {:.1f} fps, {} dropped", saved, options.count,
                                             elapsed > 0 ? saved / elapsed : 0.0,
                                             queue->dropped() + (*grabber)->Stats().frames_missed);
    if (interactive) {
      std::cerr << "\r" << progress << std::flush;
    } else if (saved % 10 == 0 || saved == options.count) {
      std::cerr << progress << "\n";
    }
  }
  if (interactive) std::cerr << "\n";
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const drivers::GrabberStats stats = (*grabber)->Stats();
  (*grabber)->Stop();
  std::cout << fmt::format(
      "camera  {}\nsaved   {} frame(s) to {}{}\nrate    {:.1f} fps over {:.2f} s\n"
      "drops   {} in the queue, {} at the camera\n",
      (*grabber)->Info().uri, saved, options.out_dir, scene ? " with ground truth" : "",
      saved / elapsed, elapsed, queue->dropped(), stats.frames_missed);
  return 0;
}

}  // namespace

void AddGrabCommand(CLI::App& app, int* exit_code) {
  auto* grab = app.add_subcommand("grab", "Save frames from a camera as PNG");
  auto options = std::make_shared<GrabOptions>();
  grab->add_option("uri", options->uri, "Camera URI, e.g. sim:checkerboard or v4l2:/dev/video0")
      ->required();
  grab->add_option("--count,-n", options->count, "Frames to save")->check(CLI::PositiveNumber);
  grab->add_option("--out,-o", options->out_dir, "Output folder")->required();
  grab->add_option("--timeout", options->timeout_s, "Seconds to wait for each frame")
      ->check(CLI::PositiveNumber);
  grab->add_option("--format", options->format, "Pixel format to request (e.g. mono8, yuyv)");
  grab->callback([exit_code, options] { *exit_code = RunGrab(*options); });
}

}  // namespace iris::cli
