#include "iris/drivers/aravis/aravis_backend.h"

#include <arpa/inet.h>
#include <fmt/format.h>

#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "aravis_camera.h"
#include "errors.h"

namespace iris::drivers::aravis {
namespace {

constexpr std::string_view kScheme = "aravis";

// Aravis's interfaces and device list are process-wide and not thread-safe.
std::mutex& AravisMutex() {
  static std::mutex* const mutex = new std::mutex;
  return *mutex;
}

bool IsIpv4Address(const std::string& text) {
  in_addr address{};
  return inet_pton(AF_INET, text.c_str(), &address) == 1;
}

struct DeviceEntry {
  std::string id, physical_id, address, vendor, model, serial, protocol;
};

std::string Text(const char* text) { return text != nullptr ? text : ""; }

// The devices of the last discovery, with AravisMutex held.
std::vector<DeviceEntry> ListedLocked() {
  std::vector<DeviceEntry> devices;
  const unsigned n = arv_get_n_devices();
  for (unsigned i = 0; i < n; ++i) {
    devices.push_back({Text(arv_get_device_id(i)), Text(arv_get_device_physical_id(i)),
                       Text(arv_get_device_address(i)), Text(arv_get_device_vendor(i)),
                       Text(arv_get_device_model(i)), Text(arv_get_device_serial_nbr(i)),
                       Text(arv_get_device_protocol(i))});
  }
  return devices;
}

std::vector<DeviceEntry> DiscoverLocked() {
  arv_update_device_list();
  return ListedLocked();
}

// The device id of the device that `path` names by id, serial or address.
std::optional<std::string> MatchDevice(const std::vector<DeviceEntry>& devices,
                                       const std::string& path) {
  for (const DeviceEntry& d : devices) {
    if (path == d.id || path == d.physical_id || path == d.serial || path == d.address) {
      return d.id;
    }
  }
  return std::nullopt;
}

// "Aravis-Fake-GV01 (serial GV01, GigEVision at 127.0.0.1), Fake_1 (serial 1, Fake)"
std::string DescribeDevices(const std::vector<DeviceEntry>& devices) {
  if (devices.empty()) {
    return "Aravis found no camera (GigE Vision discovery on every interface, USB3 Vision; "
           "a GigE Vision camera on another subnet opens by address, aravis:<IPv4>)";
  }
  std::string text;
  for (const DeviceEntry& d : devices) {
    const bool has_address = !d.address.empty() && d.address != "0.0.0.0";
    text += fmt::format("{}{} (serial {}, {}{}{})", text.empty() ? "" : ", ", d.id, d.serial,
                        d.protocol, has_address ? " at " : "", has_address ? d.address : "");
  }
  return "Aravis has " + text;
}

absl::StatusOr<StreamOptions> ParseStreamOptions(const CameraUri& uri) {
  if (absl::Status status = uri.CheckKeys({"buffers", "packet_size", "packet_resend"});
      !status.ok()) {
    return status;
  }
  StreamOptions options;
  absl::StatusOr<int> buffers =
      uri.GetIntInRange("buffers", options.buffers, 2, 64, "2..64 stream buffers");
  if (!buffers.ok()) return buffers.status();
  absl::StatusOr<int> packet_size =
      uri.GetIntInRange("packet_size", options.packet_size, 0, 65535,
                        "0 (the camera's) or a size in bytes up to 65535");
  if (!packet_size.ok()) return packet_size.status();
  absl::StatusOr<int> resend = uri.GetIntInRange("packet_resend", 1, 0, 1, "0 or 1");
  if (!resend.ok()) return resend.status();
  options.buffers = *buffers;
  options.packet_size = *packet_size;
  options.packet_resend = *resend == 1;
  return options;
}

absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) {
  absl::StatusOr<StreamOptions> options = ParseStreamOptions(uri);
  if (!options.ok()) return options.status();
  const std::string& path = uri.path;
  if (path.empty()) {
    return absl::InvalidArgumentError(
        "camera URI 'aravis:': expected aravis:<device id | serial | IPv4 address>");
  }
  GObjectPtr<ArvCamera> camera;
  {
    std::lock_guard lock(AravisMutex());
    if (path.rfind("Fake_", 0) == 0) arv_enable_interface("Fake");
    std::string device_id = path;
    if (!IsIpv4Address(path)) {
      // The last discovery first (one costs about a second), then a new one.
      std::vector<DeviceEntry> devices = ListedLocked();
      std::optional<std::string> match = MatchDevice(devices, path);
      if (!match) {
        devices = DiscoverLocked();
        match = MatchDevice(devices, path);
      }
      if (!match) {
        return absl::NotFoundError(
            fmt::format("no Aravis camera '{}'; {}", path, DescribeDevices(devices)));
      }
      device_id = *match;
    }
    GErrorPtr error;
    camera = GObjectPtr<ArvCamera>::Adopt(arv_camera_new(device_id.c_str(), error.out()));
    if (!camera) {
      absl::Status status = StatusFromGError(error.get(), fmt::format("opening camera {}", path));
      if (status.code() == absl::StatusCode::kNotFound && IsIpv4Address(path)) {
        return absl::NotFoundError(fmt::format("no GigE Vision camera answers at {} ({})", path,
                                               std::string(status.message())));
      }
      return status;
    }
  }
  return MakeAravisSource(std::move(camera), uri.ToString(), *options);
}

class AravisBackend final : public CameraBackend {
 public:
  explicit AravisBackend(AravisBackendOptions options) : options_(options) {}

  std::string_view Scheme() const override { return kScheme; }

  absl::StatusOr<std::vector<CameraInfo>> Enumerate() override {
    std::vector<DeviceEntry> devices;
    {
      std::lock_guard lock(AravisMutex());
      if (options_.fake_interface) arv_enable_interface("Fake");
      devices = DiscoverLocked();
    }
    std::vector<CameraInfo> cameras;
    for (const DeviceEntry& device : devices) {
      CameraInfo info;
      info.uri = fmt::format("{}:{}", kScheme, device.id);
      info.backend = std::string(kScheme);
      info.model =
          device.vendor.empty() ? device.model : fmt::format("{} {}", device.vendor, device.model);
      info.serial = device.serial;
      if (std::optional<CameraInfo> open = FindOpenCamera(info.model, info.serial)) {
        info.formats = open->formats;
      } else {
        std::lock_guard lock(AravisMutex());
        GErrorPtr error;
        GObjectPtr<ArvCamera> camera =
            GObjectPtr<ArvCamera>::Adopt(arv_camera_new(device.id.c_str(), error.out()));
        if (camera) info.formats = DescribeFormats(camera.get());
      }
      cameras.push_back(std::move(info));
    }
    return cameras;
  }

  absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) override {
    return aravis::Open(uri);
  }

 private:
  const AravisBackendOptions options_;
};

}  // namespace

std::unique_ptr<CameraBackend> MakeAravisBackend(AravisBackendOptions options) {
  return std::make_unique<AravisBackend>(options);
}

absl::StatusOr<std::unique_ptr<FrameSource>> OpenAravisCamera(std::string_view uri) {
  absl::StatusOr<CameraUri> parsed = ParseCameraUri(uri);
  if (!parsed.ok()) return parsed.status();
  if (parsed->scheme != kScheme) {
    return absl::InvalidArgumentError(
        fmt::format("camera URI '{}': expected the scheme aravis:", uri));
  }
  return Open(*parsed);
}

}  // namespace iris::drivers::aravis
