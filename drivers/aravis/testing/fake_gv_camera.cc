#include "iris/drivers/aravis/testing/fake_gv_camera.h"

#include <arpa/inet.h>
#include <arv.h>
#include <fmt/format.h>

#include <atomic>
#include <mutex>

#include "iris/drivers/aravis/pixel_formats.h"

namespace iris::drivers::aravis {

struct FakeGvCamera::State {
  std::mutex mutex;
  FakeImageSource source;
  std::atomic<uint64_t> filled{0};
};

namespace {

ArvGvFakeCamera* AsGvFake(void* camera) { return static_cast<ArvGvFakeCamera*>(camera); }

// Runs on the fake's thread, with the fake's fill lock held. The buffer's
// size reads 0 in here (Aravis sets it after the callback): the frame's
// extent comes from its width, height and format.
void Fill(ArvBuffer* buffer, void* data, guint32 exposure_time_us, guint32 gain,
          ArvPixelFormat pixel_format) {
  auto* state = static_cast<FakeGvCamera::State*>(data);
  const GenicamPixelFormat* format = FindGenicamFormat(uint32_t(pixel_format));
  std::lock_guard lock(state->mutex);
  if (!state->source || format == nullptr) return;
  FakeFrameRequest request;
  request.frame_id = arv_buffer_get_frame_id(buffer);
  request.width = arv_buffer_get_image_width(buffer);
  request.height = arv_buffer_get_image_height(buffer);
  request.format = format->delivers;
  request.exposure_us = exposure_time_us;
  request.gain_raw = gain;
  const size_t size =
      size_t(PackedStride(format->delivers, request.width)) * size_t(request.height);
  // Aravis fills its own buffers through this same pointer.
  auto* pixels = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, nullptr)));
  if (pixels == nullptr || size == 0) return;
  request.pixels = std::span<uint8_t>(pixels, size);
  state->source(request);
  ++state->filled;
}

}  // namespace

absl::StatusOr<std::unique_ptr<FakeGvCamera>> FakeGvCamera::Create(FakeGvCameraOptions options) {
  if (!(options.lost_packet_ratio >= 0 && options.lost_packet_ratio <= 1)) {
    return absl::InvalidArgumentError(
        fmt::format("fake GigE Vision camera: lost_packet_ratio = {}: expected 0..1",
                    options.lost_packet_ratio));
  }
  if (options.serial.empty() || options.serial.size() >= 16) {
    return absl::InvalidArgumentError(fmt::format(
        "fake GigE Vision camera: serial '{}': expected 1 to 15 characters", options.serial));
  }
  ArvGvFakeCamera* camera =
      arv_gv_fake_camera_new_full(options.address.c_str(), options.serial.c_str(), nullptr);
  if (camera == nullptr || !arv_gv_fake_camera_is_running(camera)) {
    if (camera != nullptr) g_object_unref(camera);
    return absl::UnavailableError(fmt::format(
        "cannot run a fake GigE Vision camera on '{}': not a local interface or address, or its "
        "GVCP port (3956) is taken (another fake there?)",
        options.address));
  }
  g_object_set(camera, "gvsp-lost-ratio", options.lost_packet_ratio, nullptr);
  auto state = std::make_unique<State>();
  return std::unique_ptr<FakeGvCamera>(
      new FakeGvCamera(std::move(options), camera, std::move(state)));
}

FakeGvCamera::FakeGvCamera(FakeGvCameraOptions options, void* camera, std::unique_ptr<State> state)
    : options_(std::move(options)), state_(std::move(state)), camera_(camera) {}

FakeGvCamera::~FakeGvCamera() {
  // Joins the fake's thread, the only caller of Fill, before state_ goes.
  g_object_unref(AsGvFake(camera_));
}

std::string FakeGvCamera::Uri() const {
  in_addr address{};
  if (inet_pton(AF_INET, options_.address.c_str(), &address) == 1) {
    return "aravis:" + options_.address;
  }
  return "aravis:" + DeviceId();
}

void FakeGvCamera::SetLostPacketRatio(double ratio) {
  g_object_set(AsGvFake(camera_), "gvsp-lost-ratio", ratio, nullptr);
}

void FakeGvCamera::SetImageSource(FakeImageSource source) {
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(AsGvFake(camera_));
  const bool has_source = static_cast<bool>(source);
  if (!has_source) arv_fake_camera_set_fill_pattern(fake, nullptr, nullptr);  // the ramp again
  {
    std::lock_guard lock(state_->mutex);
    state_->source = std::move(source);
  }
  // Aravis serialises this against the frame being filled.
  if (has_source) arv_fake_camera_set_fill_pattern(fake, Fill, state_.get());
}

uint64_t FakeGvCamera::FramesFilled() const { return state_->filled.load(); }

}  // namespace iris::drivers::aravis
