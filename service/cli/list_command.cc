#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "commands.h"
#include "iris/backends/backends.h"

namespace iris::cli {
namespace {

// "mono8 1280x960@30, bgr8 1280x960@30" folded to one line per camera.
std::string FormatSummary(const drivers::CameraInfo& camera) {
  std::string summary;
  for (const auto& f : camera.formats) {
    summary += fmt::format("{}{} {}x{}@{:g}", summary.empty() ? "" : ", ",
                           drivers::PixelFormatName(f.format), f.width, f.height, f.max_fps);
  }
  return summary.empty() ? "-" : summary;
}

nlohmann::json ToJson(const drivers::CameraInfo& camera) {
  nlohmann::json formats = nlohmann::json::array();
  for (const auto& f : camera.formats) {
    formats.push_back({{"format", std::string(drivers::PixelFormatName(f.format))},
                       {"width", f.width},
                       {"height", f.height},
                       {"max_fps", f.max_fps}});
  }
  return {{"uri", camera.uri},
          {"backend", camera.backend},
          {"model", camera.model},
          {"serial", camera.serial},
          {"formats", formats}};
}

int RunList(bool as_json) {
  const drivers::EnumerationResult result = backends::AllBackends().EnumerateAll();
  // One physical camera can show up under two backends (a UVC camera through
  // V4L2 and libcamera): same serial, different backend.
  std::map<std::string, std::set<std::string>> backends_by_serial;
  for (const auto& camera : result.cameras) {
    if (!camera.serial.empty()) backends_by_serial[camera.serial].insert(camera.backend);
  }
  if (as_json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& camera : result.cameras) {
      nlohmann::json entry = ToJson(camera);
      const auto& seen_by = backends_by_serial[camera.serial];
      if (seen_by.size() > 1) entry["also_seen_by"] = seen_by;
      out.push_back(entry);
    }
    std::cout << out.dump(2) << "\n";
  } else {
    std::cout << fmt::format("{} camera(s)\n", result.cameras.size());
    for (const auto& camera : result.cameras) {
      std::cout << fmt::format("{}\n  backend {}  model {}  serial {}\n  formats {}\n", camera.uri,
                               camera.backend, camera.model, camera.serial, FormatSummary(camera));
      if (backends_by_serial[camera.serial].size() > 1) {
        std::cout << "  note: the same camera is also listed by another backend\n";
      }
    }
  }
  for (const auto& error : result.errors) {
    std::cerr << "iris list: warning: " << error.message() << "\n";
  }
  return 0;
}

}  // namespace

void AddListCommand(CLI::App& app, int* exit_code) {
  auto* list = app.add_subcommand("list", "List the cameras of every backend");
  auto as_json = std::make_shared<bool>(false);
  list->add_flag("--json", *as_json, "Print JSON instead of text");
  list->callback([exit_code, as_json] { *exit_code = RunList(*as_json); });
}

}  // namespace iris::cli
