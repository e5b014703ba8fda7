#include "iris/drivers/v4l2/v4l2_backend.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <utility>

#include "absl/status/status.h"
#include "device.h"
#include "formats.h"
#include "v4l2_camera.h"

namespace iris::drivers::v4l2 {
namespace {

using internal::StreamDefaults;

constexpr int kMinBuffers = 2;
constexpr int kMaxBuffers = 32;

absl::StatusOr<StreamDefaults> DefaultsFromUri(const CameraUri& uri) {
  if (absl::Status status = uri.CheckKeys({"format", "width", "height", "fps", "buffers"});
      !status.ok()) {
    return status;
  }
  StreamDefaults defaults;
  if (const std::string format = uri.Get("format"); !format.empty()) {
    auto parsed = ParsePixelFormat(format);
    if (!parsed.ok()) return parsed.status();
    defaults.format = *parsed;
  }
  auto width = uri.GetInt("width", 0);
  auto height = uri.GetInt("height", 0);
  auto fps = uri.GetDouble("fps", 0);
  auto buffers = uri.GetIntInRange("buffers", defaults.buffers, kMinBuffers, kMaxBuffers,
                                   fmt::format("{} to {} buffers", kMinBuffers, kMaxBuffers));
  for (const absl::Status& status :
       {width.status(), height.status(), fps.status(), buffers.status()}) {
    if (!status.ok()) return status;
  }
  if (*width < 0 || *height < 0) {
    return absl::InvalidArgumentError(
        fmt::format("width={}&height={}: expected positive sizes in pixels", *width, *height));
  }
  if (*fps < 0) {
    return absl::InvalidArgumentError(fmt::format("fps={}: expected a positive frame rate", *fps));
  }
  defaults.width = *width;
  defaults.height = *height;
  defaults.fps = *fps;
  defaults.buffers = *buffers;
  return defaults;
}

// "v4l2:<path>[?k=v&...]", keys sorted (CameraUri keeps them in a map).
std::string UriText(const CameraUri& uri) {
  std::string text = fmt::format("{}:{}", kScheme, uri.path);
  char separator = '?';
  for (const auto& [key, value] : uri.query) {
    text += fmt::format("{}{}={}", separator, key, value);
    separator = '&';
  }
  return text;
}

class V4l2Backend : public CameraBackend {
 public:
  V4l2Backend(std::shared_ptr<V4l2Syscalls> syscalls, V4l2Options options)
      : syscalls_(std::move(syscalls)), options_(std::move(options)) {}

  std::string_view Scheme() const override { return kScheme; }

  absl::StatusOr<std::vector<CameraInfo>> Enumerate() override {
    std::vector<CameraInfo> cameras;
    absl::Status denied = absl::OkStatus();
    for (const std::string& path : syscalls_->ListDeviceNodes()) {
      auto device = internal::DeviceFd::Open(syscalls_, path);
      if (!device.ok()) {
        // Gone since the listing, busy exclusively, or not ours to open.
        if (device.status().code() == absl::StatusCode::kPermissionDenied && denied.ok()) {
          denied = device.status();
        }
        continue;
      }
      auto caps = internal::QueryCapabilities(**device);
      if (!caps.ok() || !internal::IsStreamingCapture(*caps)) continue;  // metadata nodes...
      auto offers = internal::EnumerateFormats(**device);
      if (!offers.ok()) continue;
      CameraInfo info;
      info.uri = fmt::format("{}:{}", kScheme, path);
      info.backend = std::string(kScheme);
      info.model = caps->card;
      info.serial = caps->bus_info;
      info.formats = internal::Descriptors(*offers);
      cameras.push_back(std::move(info));
    }
    // Cameras that cannot be opened must not vanish without a word.
    if (cameras.empty() && !denied.ok()) return denied;
    return cameras;
  }

  absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) override {
    if (uri.scheme != kScheme) {
      return absl::InvalidArgumentError(
          fmt::format("the V4L2 backend opens '{}:' URIs, got scheme '{}'", kScheme, uri.scheme));
    }
    auto defaults = DefaultsFromUri(uri);
    if (!defaults.ok()) {
      return absl::InvalidArgumentError(fmt::format("camera URI '{}': {}", UriText(uri),
                                                    std::string(defaults.status().message())));
    }
    auto camera =
        internal::V4l2Camera::Open(syscalls_, uri.path, UriText(uri), *defaults, options_);
    if (camera.status().code() == absl::StatusCode::kNotFound) {
      const std::vector<std::string> nodes = syscalls_->ListDeviceNodes();
      return absl::NotFoundError(fmt::format(
          "{}; {}", std::string(camera.status().message()),
          nodes.empty() ? std::string("there are no V4L2 devices (is the camera plugged in?)")
                        : fmt::format("V4L2 device nodes present: {}", fmt::join(nodes, ", "))));
    }
    if (!camera.ok()) return camera.status();
    return std::unique_ptr<FrameSource>(*std::move(camera));
  }

 private:
  const std::shared_ptr<V4l2Syscalls> syscalls_;
  const V4l2Options options_;
};

}  // namespace

std::unique_ptr<CameraBackend> MakeV4l2Backend(std::shared_ptr<V4l2Syscalls> syscalls,
                                               V4l2Options options) {
  return std::make_unique<V4l2Backend>(std::move(syscalls), std::move(options));
}

std::unique_ptr<CameraBackend> MakeV4l2Backend() { return MakeV4l2Backend(KernelV4l2Syscalls()); }

}  // namespace iris::drivers::v4l2
