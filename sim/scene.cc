#include "iris/sim/scene.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <optional>
#include <span>
#include <sstream>
#include <string_view>
#include <utility>

#include "absl/status/status.h"

namespace iris::sim {
namespace {

using drivers::CameraUri;
using geometry::TargetSpec;

const std::vector<std::string_view>& KnownKeys() {
  static const std::vector<std::string_view> keys = {
      "width",
      "height",
      "fx",
      "fy",
      "cx",
      "cy",
      "model",
      "dist",
      "target",
      "format",
      "fps",
      "blur",
      "noise",
      "shot_noise",
      "full_well",
      "vignetting",
      "exposure_us",
      "gain_db",
      "white",
      "black",
      "background",
      "seed",
      "hold",
      "motion",
      "pause",
      "move",
      "supersample",
      "max_tilt",
      "max_roll",
      "full_board",
      "min_distance",
      "max_distance",
      "disconnect_after",
      "corner_squares",
      "invert",
      "gradient",
      "glare",
      "jpeg_quality",
  };
  return keys;
}

TargetSpec DefaultCheckerboard() {
  return TargetSpec{geometry::CheckerboardSpec{
      .cols = 9, .rows = 6, .row_spacing_m = 0.03, .col_spacing_m = 0.03}};
}

TargetSpec DefaultAprilGrid() {
  return TargetSpec{geometry::AprilGridSpec{
      .tag_cols = 6, .tag_rows = 6, .tag_size_m = 0.04, .tag_spacing = 0.3, .border_bits = 2}};
}

// OpenCV's ChArUco tutorial board.
TargetSpec DefaultCharuco() {
  return TargetSpec{geometry::CharucoSpec{.squares_x = 5,
                                          .squares_y = 7,
                                          .square_size_m = 0.04,
                                          .marker_size_m = 0.02,
                                          .dictionary = "DICT_6X6_250"}};
}

// Everything a scene is built from, before validation: the scalar keys as
// text (URI query, or a scene file's scalars), and what only a file can give.
struct SceneSource {
  std::string name;
  CameraUri keys;
  std::optional<TargetSpec> target;  // from a scene file; the `target` key wins
  std::vector<geometry::Rigid3> poses;
  // A scene file's `rig:` list (its lens keys are in `keys` as cam<i>.<key>);
  // empty without one.
  std::vector<geometry::Rigid3> file_cam_from_rig;
};

// Reads and validates the keys of one SceneSource; every error names the
// key, its value and what was expected.
class KeyReader {
 public:
  // `spelled`: how the user wrote a key where it differs (cam1.fx for fx).
  explicit KeyReader(const CameraUri& keys, std::map<std::string, std::string> spelled = {})
      : keys_(keys), spelled_(std::move(spelled)) {}

  bool Has(std::string_view key) const { return keys_.query.count(std::string(key)) > 0; }
  std::string Raw(std::string_view key) const { return keys_.Get(key); }

  absl::Status Error(std::string_view key, std::string_view expected) const {
    const auto spelled = spelled_.find(std::string(key));
    return absl::InvalidArgumentError(fmt::format("'{}={}': expected {}",
                                                  spelled == spelled_.end() ? key : spelled->second,
                                                  keys_.Get(key), expected));
  }

  // A finite number in [lo, hi]; `expected` says so in words.
  absl::Status Double(std::string_view key, double lo, double hi, std::string_view expected,
                      double* value) const {
    if (!Has(key)) return absl::OkStatus();
    auto parsed = keys_.GetDouble(key, *value);
    if (!parsed.ok() || !std::isfinite(*parsed) || *parsed < lo || *parsed > hi) {
      return Error(key, expected);
    }
    *value = *parsed;
    return absl::OkStatus();
  }

  absl::Status Int(std::string_view key, int lo, int hi, std::string_view expected,
                   int* value) const {
    if (!Has(key)) return absl::OkStatus();
    auto parsed = keys_.GetInt(key, *value);
    if (!parsed.ok() || *parsed < lo || *parsed > hi) return Error(key, expected);
    *value = *parsed;
    return absl::OkStatus();
  }

  absl::Status Bool(std::string_view key, bool* value) const {
    if (!Has(key)) return absl::OkStatus();
    const std::string text = Raw(key);
    if (text == "1" || text == "true") {
      *value = true;
    } else if (text == "0" || text == "false") {
      *value = false;
    } else {
      return Error(key, "0 or 1");
    }
    return absl::OkStatus();
  }

  absl::Status Uint64(std::string_view key, uint64_t* value) const {
    if (!Has(key)) return absl::OkStatus();
    const std::string text = Raw(key);
    uint64_t parsed = 0;
    auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), parsed);
    if (text.empty() || ec != std::errc() || ptr != text.data() + text.size()) {
      return Error(key, "an unsigned whole number");
    }
    *value = parsed;
    return absl::OkStatus();
  }

 private:
  const CameraUri& keys_;
  const std::map<std::string, std::string> spelled_;
};

#define IRIS_RETURN_IF_ERROR(expr)          \
  do {                                      \
    if (absl::Status s = (expr); !s.ok()) { \
      return s;                             \
    }                                       \
  } while (false)

absl::StatusOr<geometry::Camera> ReadCamera(const KeyReader& keys) {
  int width = 1280;
  int height = 960;
  IRIS_RETURN_IF_ERROR(keys.Int("width", 16, 16384, "an image width of 16..16384 pixels", &width));
  IRIS_RETURN_IF_ERROR(
      keys.Int("height", 16, 16384, "an image height of 16..16384 pixels", &height));
  double fx = 900;
  double fy = 900;
  IRIS_RETURN_IF_ERROR(keys.Double("fx", 1e-3, 1e7, "a focal length > 0 in pixels", &fx));
  IRIS_RETURN_IF_ERROR(keys.Double("fy", 1e-3, 1e7, "a focal length > 0 in pixels", &fy));
  double cx = (width - 1) / 2.0;
  double cy = (height - 1) / 2.0;
  IRIS_RETURN_IF_ERROR(
      keys.Double("cx", 0, width - 1,
                  fmt::format("a principal point inside the image, 0..{}", width - 1), &cx));
  IRIS_RETURN_IF_ERROR(
      keys.Double("cy", 0, height - 1,
                  fmt::format("a principal point inside the image, 0..{}", height - 1), &cy));

  geometry::ModelId model = geometry::ModelId::kRadTan5;
  if (keys.Has("model")) {
    auto parsed = geometry::ParseModelName(keys.Raw("model"));
    if (!parsed.ok()) return keys.Error("model", geometry::ModelNameList());
    model = *parsed;
  }
  const int num_dist = geometry::NumParams(model) - 4;
  const std::span<const double> default_dist = geometry::DefaultDistortion(model);
  std::vector<double> dist(default_dist.begin(), default_dist.end());
  if (keys.Has("dist")) {
    CameraUri one;
    one.query["dist"] = keys.Raw("dist");
    auto parsed = one.GetDoubles("dist");
    bool finite = parsed.ok();
    if (finite)
      for (double d : *parsed) finite = finite && std::isfinite(d);
    if (!finite || int(parsed->size()) != num_dist) {
      return keys.Error("dist", fmt::format("{} comma-separated numbers for model {}", num_dist,
                                            geometry::ModelName(model)));
    }
    dist = *parsed;
  }
  return geometry::Camera::Create(model, width, height, fx, fy, cx, cy, dist);
}

absl::StatusOr<TargetSpec> ReadTargetFile(const std::string& key_value, const std::string& path) {
  auto target = geometry::LoadTargetYaml(path);
  if (target.ok()) return target;
  return absl::InvalidArgumentError(
      fmt::format("'target={}': expected a readable Kalibr target.yaml: {}", key_value,
                  std::string(target.status().message())));
}

absl::Status ReadPrintEffects(const KeyReader& keys, SimScene* scene) {
  IRIS_RETURN_IF_ERROR(keys.Bool("invert", &scene->invert));
  IRIS_RETURN_IF_ERROR(
      keys.Double("gradient", 0, 0.99, "a fraction of light lost in 0..0.99", &scene->gradient));
  IRIS_RETURN_IF_ERROR(
      keys.Double("glare", 0, 10, "a glare strength of 0..10 (times white)", &scene->glare));
  IRIS_RETURN_IF_ERROR(
      keys.Int("jpeg_quality", 0, 100, "a JPEG quality of 1..100 (0: off)", &scene->jpeg_quality));
  if (scene->jpeg_quality > 0 && scene->format == drivers::PixelFormat::kMono16) {
    return keys.Error("jpeg_quality", "0 with format mono16 (JPEG frames are 8-bit)");
  }
  return absl::OkStatus();
}

absl::StatusOr<SimScene> BuildScene(const SceneSource& source) {
  if (auto s = source.keys.CheckKeys(KnownKeys()); !s.ok()) return s;
  const KeyReader keys(source.keys);
  SimScene scene;
  scene.name = source.name;

  auto camera = ReadCamera(keys);
  if (!camera.ok()) return camera.status();
  scene.camera = *camera;

  if (keys.Has("target")) {
    auto target = ReadTargetFile(keys.Raw("target"), keys.Raw("target"));
    if (!target.ok()) return target.status();
    scene.target = *target;
  } else if (source.target) {
    scene.target = *source.target;
  } else {
    scene.target = source.name == "aprilgrid" ? DefaultAprilGrid()
                   : source.name == "charuco" ? DefaultCharuco()
                                              : DefaultCheckerboard();
  }

  if (keys.Has("format")) {
    auto format = drivers::ParsePixelFormat(keys.Raw("format"));
    if (!format.ok()) {
      return keys.Error("format", fmt::format("a pixel format name ({})",
                                              std::string(format.status().message())));
    }
    scene.format = *format;
  }

  IRIS_RETURN_IF_ERROR(keys.Double("fps", 0.1, 240, "frames per second in 0.1..240", &scene.fps));
  IRIS_RETURN_IF_ERROR(
      keys.Double("blur", 0, 20, "a blur sigma of 0..20 pixels", &scene.blur_sigma_px));
  IRIS_RETURN_IF_ERROR(
      keys.Double("noise", 0, 100, "a read noise sigma of 0..100 grey levels", &scene.read_noise));
  IRIS_RETURN_IF_ERROR(keys.Bool("shot_noise", &scene.shot_noise));
  IRIS_RETURN_IF_ERROR(
      keys.Double("full_well", 1, 1e9, "a full-well capacity >= 1 electron", &scene.full_well));
  IRIS_RETURN_IF_ERROR(
      keys.Double("vignetting", 0, 0.99, "a fraction of light lost in 0..0.99", &scene.vignetting));
  IRIS_RETURN_IF_ERROR(
      keys.Double("exposure_us", 10, 1e6, "an exposure of 10..1000000 us", &scene.exposure_us));
  IRIS_RETURN_IF_ERROR(keys.Double("gain_db", 0, 24, "a gain of 0..24 dB", &scene.gain_db));
  IRIS_RETURN_IF_ERROR(keys.Double("white", 1, 255, "a grey level of 1..255", &scene.white));
  IRIS_RETURN_IF_ERROR(keys.Double("black", 0, 254, "a grey level of 0..254", &scene.black));
  if (scene.black >= scene.white) {
    return keys.Error(keys.Has("black") ? "black" : "white",
                      fmt::format("black ({}) darker than white ({})", scene.black, scene.white));
  }
  IRIS_RETURN_IF_ERROR(keys.Double("background", 0, 1, "an albedo of 0..1", &scene.background));
  IRIS_RETURN_IF_ERROR(keys.Uint64("seed", &scene.seed));
  IRIS_RETURN_IF_ERROR(
      keys.Int("hold", 1, 1 << 30, "a whole number of frames >= 1", &scene.hold_frames));
  if (keys.Has("motion")) {
    const std::string motion = keys.Raw("motion");
    if (motion == "smooth") {
      scene.motion = SimScene::Motion::kSmooth;
    } else if (motion == "jump") {
      scene.motion = SimScene::Motion::kJump;
    } else {
      return keys.Error("motion", "smooth or jump");
    }
  } else if (keys.Has("hold")) {
    scene.motion = SimScene::Motion::kJump;  // `hold` counts frames of jumping views
  }
  IRIS_RETURN_IF_ERROR(
      keys.Double("pause", 0.001, 3600, "a pause of 0.001..3600 s", &scene.pause_s));
  IRIS_RETURN_IF_ERROR(keys.Double("move", 0, 3600, "a move of 0..3600 s", &scene.move_s));
  IRIS_RETURN_IF_ERROR(
      keys.Int("supersample", 1, 16, "1..16 samples per pixel edge", &scene.supersample));

  ViewRange& views = scene.views;
  IRIS_RETURN_IF_ERROR(
      keys.Double("max_tilt", 0, 75, "a tilt of 0..75 degrees", &views.max_tilt_deg));
  IRIS_RETURN_IF_ERROR(
      keys.Double("max_roll", 0, 180, "a roll of 0..180 degrees", &views.max_roll_deg));
  IRIS_RETURN_IF_ERROR(keys.Bool("full_board", &views.full_board));
  IRIS_RETURN_IF_ERROR(keys.Bool("corner_squares", &scene.corner_squares));
  IRIS_RETURN_IF_ERROR(ReadPrintEffects(keys, &scene));
  IRIS_RETURN_IF_ERROR(keys.Double("min_distance", 0, 1e4,
                                   "a distance of 0..10000 m (0: from the focal length)",
                                   &views.min_distance_m));
  IRIS_RETURN_IF_ERROR(keys.Double("max_distance", 0, 1e4,
                                   "a distance of 0..10000 m (0: from the focal length)",
                                   &views.max_distance_m));
  if (views.min_distance_m > 0 && views.max_distance_m > 0 &&
      views.min_distance_m > views.max_distance_m) {
    return keys.Error("max_distance",
                      fmt::format("at least min_distance ({})", views.min_distance_m));
  }
  IRIS_RETURN_IF_ERROR(keys.Int("disconnect_after", 0, 1 << 30,
                                "a whole number of frames >= 0 (0: never)",
                                &scene.disconnect_after_frames));
  scene.scripted_cam_from_board = source.poses;
  return scene;
}

// ---- Rigs ----------------------------------------------------------------

constexpr int kMaxRigCameras = 8;
constexpr std::array<std::string_view, 4> kRigKeys = {"cameras", "camera", "baseline",
                                                      "toe_in_deg"};
constexpr std::array<std::string_view, 8> kLensKeys = {"model", "width", "height", "fx",
                                                       "fy",    "cx",    "cy",     "dist"};
constexpr std::string_view kLensKeyList = "model, width, height, fx, fy, cx, cy or dist";
constexpr double kDegree = std::numbers::pi / 180;

bool IsRigKey(std::string_view key) {
  return std::find(kRigKeys.begin(), kRigKeys.end(), key) != kRigKeys.end();
}
bool IsLensKey(std::string_view key) {
  return std::find(kLensKeys.begin(), kLensKeys.end(), key) != kLensKeys.end();
}

// "cam<i>.<key>" as (i, key); nullopt for any other key. The index is spelled
// without leading zeros, so that one camera's key has one spelling.
std::optional<std::pair<int, std::string>> SplitCameraKey(std::string_view key) {
  if (!key.starts_with("cam")) return std::nullopt;
  const size_t dot = key.find('.');
  if (dot == std::string_view::npos) return std::nullopt;
  const std::string_view digits = key.substr(3, dot - 3);
  int index = 0;
  auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), index);
  if (digits.empty() || digits[0] < '0' || digits[0] > '9' || ec != std::errc() ||
      ptr != digits.data() + digits.size() || (digits.size() > 1 && digits[0] == '0')) {
    return std::nullopt;
  }
  return std::pair{index, std::string(key.substr(dot + 1))};
}

absl::Status KeyError(const std::string& key, const std::string& value, std::string_view expected) {
  return absl::InvalidArgumentError(fmt::format("'{}={}': expected {}", key, value, expected));
}

struct LensKeys {
  CameraUri keys;
  std::map<std::string, std::string> spelled;  // fx -> cam1.fx
};

bool SameModel(const CameraUri& a, const CameraUri& b) {
  auto model_a = geometry::ParseModelName(a.Get("model", "radtan5"));
  auto model_b = geometry::ParseModelName(b.Get("model", "radtan5"));
  return model_a.ok() && model_b.ok() && *model_a == *model_b;
}

// Camera i's lens: the unprefixed lens keys, overridden by its cam<i>.*
// keys. A camera with its own model does not take another model's `dist`,
// nor one with its own width (height) the shared `cx` (`cy`): they would
// rarely fit it.
absl::StatusOr<std::vector<geometry::Camera>> ReadRigLenses(
    const CameraUri& shared, const std::map<std::string, std::string>& camera_keys,
    int num_cameras) {
  std::vector<LensKeys> lenses(static_cast<size_t>(num_cameras));
  CameraUri shared_lens;
  for (const auto& [key, value] : shared.query) {
    if (IsLensKey(key)) shared_lens.query[key] = value;
  }
  for (const auto& [key, value] : camera_keys) {
    const auto split = SplitCameraKey(key);
    if (!split || split->first >= num_cameras) {
      return KeyError(key, value,
                      fmt::format("a key of a camera of the rig, cam0..cam{} (cameras={})",
                                  num_cameras - 1, num_cameras));
    }
    const auto& [index, lens_key] = *split;
    if (!IsLensKey(lens_key)) {
      return KeyError(key, value,
                      fmt::format("a lens key of camera {}: cam{}.<key> with <key> one of {}",
                                  index, index, kLensKeyList));
    }
    lenses[size_t(index)].keys.query[lens_key] = value;
    lenses[size_t(index)].spelled[lens_key] = key;
  }
  std::vector<geometry::Camera> cameras;
  for (int i = 0; i < num_cameras; ++i) {
    LensKeys& lens = lenses[size_t(i)];
    CameraUri own = lens.keys;
    lens.keys = shared_lens;
    if (own.query.count("model") && !own.query.count("dist") && !SameModel(own, shared_lens)) {
      lens.keys.query.erase("dist");
    }
    if (own.query.count("width")) lens.keys.query.erase("cx");
    if (own.query.count("height")) lens.keys.query.erase("cy");
    for (const auto& [key, value] : own.query) lens.keys.query[key] = value;
    auto camera = ReadCamera(KeyReader(lens.keys, lens.spelled));
    if (!camera.ok()) {
      return absl::Status(
          camera.status().code(),
          fmt::format("camera {} of the rig: {}", i, std::string(camera.status().message())));
    }
    cameras.push_back(*camera);
  }
  return cameras;
}

// The cameras of `source`'s rig, and in `selected` its `camera` key; a
// scene that is not a rig is a rig of one camera, built as always.
absl::StatusOr<SimRig> BuildRig(const SceneSource& source, int* selected) {
  *selected = 0;
  SceneSource shared = source;  // what every camera has in common
  CameraUri rig_keys;
  std::map<std::string, std::string> camera_keys;
  for (auto it = shared.keys.query.begin(); it != shared.keys.query.end();) {
    if (IsRigKey(it->first)) {
      rig_keys.query.insert(*it);
    } else if (SplitCameraKey(it->first)) {
      camera_keys.insert(*it);
    } else {
      ++it;
      continue;
    }
    it = shared.keys.query.erase(it);
  }
  const int file_cameras = int(source.file_cam_from_rig.size());
  const bool is_rig = source.name == "rig" || file_cameras > 0 || rig_keys.query.count("cameras");
  if (!is_rig) {
    if (!rig_keys.query.empty() || !camera_keys.empty()) {
      const auto& [key, value] =
          !rig_keys.query.empty() ? *rig_keys.query.begin() : *camera_keys.begin();
      return KeyError(key, value,
                      "a rig for this key (sim:rig, the key cameras=N or a scene file with rig:)");
    }
    auto scene = BuildScene(source);
    if (!scene.ok()) return scene.status();
    return SimRig{.cameras = {*scene}, .cam_from_rig = {geometry::Rigid3{}}};
  }

  const KeyReader keys(rig_keys);
  int num_cameras = file_cameras > 0 ? file_cameras : 2;
  if (file_cameras > 0) {
    for (std::string_view key : {"cameras", "baseline", "toe_in_deg"}) {
      if (keys.Has(key)) {
        return keys.Error(key, fmt::format("no {} key: the scene file's rig: lists {} cameras "
                                           "and their poses",
                                           key, file_cameras));
      }
    }
  }
  IRIS_RETURN_IF_ERROR(keys.Int("cameras", 2, kMaxRigCameras,
                                fmt::format("a number of cameras in 2..{}", kMaxRigCameras),
                                &num_cameras));
  IRIS_RETURN_IF_ERROR(
      keys.Int("camera", 0, num_cameras - 1,
               fmt::format("a camera of the rig, 0..{} (cameras={})", num_cameras - 1, num_cameras),
               selected));
  double baseline = 0.12;
  double toe_in_deg = 0;
  IRIS_RETURN_IF_ERROR(keys.Double("baseline", -100, 100, "a baseline of -100..100 m", &baseline));
  IRIS_RETURN_IF_ERROR(
      keys.Double("toe_in_deg", -45, 45, "a toe-in of -45..45 degrees", &toe_in_deg));

  auto scene = BuildScene(shared);
  if (!scene.ok()) return scene.status();
  auto lenses = ReadRigLenses(shared.keys, camera_keys, num_cameras);
  if (!lenses.ok()) return lenses.status();

  SimRig rig;
  for (int i = 0; i < num_cameras; ++i) {
    geometry::Rigid3 cam_from_rig;  // camera 0: the rig frame
    if (file_cameras > 0) {
      cam_from_rig = source.file_cam_from_rig[size_t(i)];
    } else if (i > 0) {
      cam_from_rig =
          geometry::Rigid3::FromAngleAxis({0, -toe_in_deg * kDegree, 0}, {i * baseline, 0, 0})
              .Inverse();
    }
    SimScene camera = *scene;
    camera.camera = (*lenses)[size_t(i)];
    camera.rig = SimScene::RigMember{
        .index = i, .cam_from_rig = cam_from_rig, .views_camera = lenses->front()};
    rig.cameras.push_back(std::move(camera));
    rig.cam_from_rig.push_back(cam_from_rig);
  }
  return rig;
}

// ---- Scene files ---------------------------------------------------------

absl::Status FileError(const std::string& path, std::string_view what) {
  return absl::InvalidArgumentError(fmt::format("scene file '{}': {}", path, what));
}

absl::StatusOr<std::array<double, 3>> ReadVector3(const YAML::Node& node, const std::string& path,
                                                  const std::string& where) {
  if (!node || !node.IsSequence() || node.size() != 3) {
    return FileError(path, fmt::format("{}: expected a list of 3 numbers", where));
  }
  std::array<double, 3> v{};
  for (size_t i = 0; i < 3; ++i) {
    try {
      v[i] = node[i].as<double>();
    } catch (const YAML::Exception&) {
      return FileError(path, fmt::format("{}: item {} is not a number", where, i));
    }
  }
  return v;
}

absl::StatusOr<geometry::Rigid3> ReadPose(const YAML::Node& pose, const std::string& path,
                                          const std::string& where) {
  if (!pose.IsMap()) {
    return FileError(path,
                     fmt::format("{}: expected {{angle_axis: [3], translation: [3]}}", where));
  }
  for (const auto& item : pose) {
    const std::string key = item.first.as<std::string>();
    if (key != "angle_axis" && key != "translation") {
      return FileError(path, fmt::format("{}: unknown key '{}'; expected angle_axis and "
                                         "translation",
                                         where, key));
    }
  }
  auto angle_axis = ReadVector3(pose["angle_axis"], path, where + ".angle_axis");
  if (!angle_axis.ok()) return angle_axis.status();
  auto translation = ReadVector3(pose["translation"], path, where + ".translation");
  if (!translation.ok()) return translation.status();
  return geometry::Rigid3::FromAngleAxis(*angle_axis, *translation);
}

absl::StatusOr<std::vector<geometry::Rigid3>> ReadPoses(const YAML::Node& node,
                                                        const std::string& path) {
  if (!node.IsSequence()) {
    return FileError(path, "'poses' must be a list of {angle_axis: [3], translation: [3]}");
  }
  std::vector<geometry::Rigid3> poses;
  for (size_t i = 0; i < node.size(); ++i) {
    auto pose = ReadPose(node[i], path, fmt::format("poses[{}]", i));
    if (!pose.ok()) return pose.status();
    poses.push_back(*pose);
  }
  return poses;
}

bool IsIdentity(const geometry::Rigid3& pose) {
  constexpr double kTolerance = 1e-12;
  const geometry::Rigid3 identity;
  for (size_t i = 0; i < 9; ++i) {
    if (std::abs(pose.rotation[i] - identity.rotation[i]) > kTolerance) return false;
  }
  for (double t : pose.translation) {
    if (std::abs(t) > kTolerance) return false;
  }
  return true;
}

// A `rig:` list: each camera's lens keys go to `keys` as cam<i>.<key> (so
// that query keys override them), its cam_from_rig to file_cam_from_rig.
absl::Status ReadRig(const YAML::Node& node, const std::string& path, SceneSource* source) {
  if (!node.IsSequence() || node.size() < 2 || node.size() > size_t(kMaxRigCameras)) {
    return FileError(path, fmt::format("'rig' must be a list of 2..{} cameras, each a mapping of "
                                       "lens keys and cam_from_rig",
                                       kMaxRigCameras));
  }
  source->file_cam_from_rig.clear();
  for (size_t i = 0; i < node.size(); ++i) {
    const YAML::Node camera = node[i];
    const std::string where = fmt::format("rig[{}]", i);
    if (!camera.IsMap()) {
      return FileError(path, fmt::format("{}: expected a mapping of lens keys ({}) and "
                                         "cam_from_rig",
                                         where, kLensKeyList));
    }
    std::optional<geometry::Rigid3> cam_from_rig;
    for (const auto& item : camera) {
      const std::string key = item.first.as<std::string>();
      const YAML::Node& value = item.second;
      const std::string camera_key = fmt::format("cam{}.{}", i, key);
      if (key == "cam_from_rig") {
        auto pose = ReadPose(value, path, where + ".cam_from_rig");
        if (!pose.ok()) return pose.status();
        cam_from_rig = *pose;
      } else if (!IsLensKey(key)) {
        return FileError(path, fmt::format("{}: unknown key '{}'; expected cam_from_rig or a "
                                           "lens key: {}",
                                           where, key, kLensKeyList));
      } else if (key == "dist" && value.IsSequence()) {
        std::string joined;
        for (const auto& d : value) joined += (joined.empty() ? "" : ",") + d.Scalar();
        source->keys.query[camera_key] = joined;
      } else if (value.IsScalar()) {
        source->keys.query[camera_key] = value.Scalar();
      } else {
        return FileError(path, fmt::format("{}: key '{}' must be a single value", where, key));
      }
    }
    if (i == 0 && cam_from_rig && !IsIdentity(*cam_from_rig)) {
      return FileError(path,
                       "rig[0].cam_from_rig: camera 0's frame is the rig frame; expected "
                       "it left out or the identity");
    }
    if (i > 0 && !cam_from_rig) {
      return FileError(path, fmt::format("{}: expected cam_from_rig: {{angle_axis: [3], "
                                         "translation: [3]}} (camera {} in camera 0's frame)",
                                         where, i));
    }
    source->file_cam_from_rig.push_back(i == 0 ? geometry::Rigid3{} : *cam_from_rig);
  }
  return absl::OkStatus();
}

absl::Status ReadSceneKeys(const YAML::Node& root, const std::string& path, SceneSource* source) {
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  for (const auto& item : root) {
    const std::string key = item.first.as<std::string>();
    const YAML::Node& value = item.second;
    if (key == "poses") {
      auto poses = ReadPoses(value, path);
      if (!poses.ok()) return poses.status();
      source->poses = *std::move(poses);
    } else if (key == "rig") {
      if (absl::Status s = ReadRig(value, path, source); !s.ok()) return s;
    } else if (key == "target" && value.IsMap()) {
      auto target = geometry::ParseTargetYaml(YAML::Dump(value));
      if (!target.ok()) {
        return FileError(path,
                         fmt::format("inline target: {}", std::string(target.status().message())));
      }
      source->target = *target;
    } else if (key == "target" && value.IsScalar()) {
      const std::string target_path = (dir / value.Scalar()).string();
      auto target = ReadTargetFile(value.Scalar(), target_path);
      if (!target.ok()) return FileError(path, std::string(target.status().message()));
      source->target = *target;
    } else if (key == "target") {
      return FileError(path, "'target' must be a Kalibr target mapping or a path");
    } else if (key == "dist" && value.IsSequence()) {
      std::string joined;
      for (const auto& d : value) joined += (joined.empty() ? "" : ",") + d.Scalar();
      source->keys.query[key] = joined;
    } else if (value.IsScalar()) {
      source->keys.query[key] = value.Scalar();
    } else {
      return FileError(path, fmt::format("key '{}' must be a single value", key));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SceneSource> ReadSceneFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot open scene file '{}'", path));
  std::stringstream text;
  text << in.rdbuf();
  SceneSource source;
  source.name = path;
  source.keys.scheme = "sim";
  source.keys.path = path;
  try {
    const YAML::Node root = YAML::Load(text.str());
    if (!root.IsMap()) return FileError(path, "expected a mapping of scene keys");
    if (absl::Status s = ReadSceneKeys(root, path, &source); !s.ok()) return s;
  } catch (const YAML::Exception& e) {
    return FileError(path, fmt::format("not valid YAML: {}", e.what()));
  }
  return source;
}

template <typename T>
absl::StatusOr<T> WithFileContext(absl::StatusOr<T> value, const std::string& path) {
  if (value.ok() || value.status().message().find("scene file") == 0) return value;
  return absl::Status(value.status().code(), fmt::format("scene file '{}': {}", path,
                                                         std::string(value.status().message())));
}

bool IsBuiltIn(std::string_view name) {
  return name == "checkerboard" || name == "aprilgrid" || name == "charuco" || name == "rig";
}

// The rig of a URI (a built-in scene or a file whose keys the query
// overrides), and in `selected` its `camera` key.
absl::StatusOr<SimRig> RigOfUri(const drivers::CameraUri& uri, int* selected) {
  if (IsBuiltIn(uri.path)) {
    SceneSource source;
    source.name = uri.path;
    source.keys = uri;
    return BuildRig(source, selected);
  }
  auto source = ReadSceneFile(uri.path);
  if (!source.ok()) return source.status();
  // Query keys override the file's; unknown ones still fail in BuildScene.
  for (const auto& [key, value] : uri.query) {
    source->keys.query[key] = value;
    if (key == "target") source->target.reset();
  }
  return WithFileContext(BuildRig(*source, selected), uri.path);
}

}  // namespace

absl::StatusOr<SimScene> SceneFromUri(const drivers::CameraUri& uri) {
  int selected = 0;
  auto rig = RigOfUri(uri, &selected);
  if (!rig.ok()) return rig.status();
  return std::move(rig->cameras[size_t(selected)]);
}

absl::StatusOr<SimRig> RigFromUri(const drivers::CameraUri& uri) {
  int selected = 0;
  return RigOfUri(uri, &selected);
}

absl::StatusOr<SimScene> LoadSceneYaml(const std::string& path) {
  auto source = ReadSceneFile(path);
  if (!source.ok()) return source.status();
  // A `target:` path was already resolved against the file's directory.
  int selected = 0;
  auto rig = WithFileContext(BuildRig(*source, &selected), path);
  if (!rig.ok()) return rig.status();
  return std::move(rig->cameras[size_t(selected)]);
}

}  // namespace iris::sim
