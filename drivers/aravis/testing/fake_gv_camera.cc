#include "iris/drivers/aravis/testing/fake_gv_camera.h"

#include <arpa/inet.h>
#include <arv.h>
#include <fmt/format.h>
#include <ifaddrs.h>
#include <net/if.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <mutex>
#include <optional>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include "iris/drivers/aravis/pixel_formats.h"

namespace iris::drivers::aravis {
namespace {

// GigE Vision 1.2 (GVCP on UDP 3956, GVSP to the address the client writes in
// the stream channel registers). Only what Aravis's client sends is handled.
constexpr uint16_t kGvcpPort = 3956;
constexpr uint8_t kGvcpCommandType = 0x42;
constexpr uint8_t kGvcpFlagExtendedIds = 0x10;
constexpr uint16_t kDiscoveryCmd = 0x0002;
constexpr uint16_t kPacketResendCmd = 0x0040;
constexpr uint16_t kReadRegisterCmd = 0x0080;
constexpr uint16_t kWriteRegisterCmd = 0x0082;
constexpr uint16_t kReadMemoryCmd = 0x0084;
constexpr uint16_t kWriteMemoryCmd = 0x0086;
constexpr uint32_t kDiscoveryDataSize = 0xf8;
constexpr uint32_t kControlChannelPrivilegeRegister = 0x0a00;
constexpr uint32_t kGvcpCapabilityRegister = 0x0934;
constexpr uint32_t kCapabilityPacketResend = 1u << 2;
constexpr size_t kGvcpHeaderSize = 8;
constexpr size_t kMaxGvcpData = 512;

constexpr uint8_t kLeader = 1, kTrailer = 2, kPayload = 3;  // GVSP content types
constexpr uint16_t kImagePayloadType = 1;
constexpr size_t kGvspHeaderSize = 8;  // status, block id, content type and packet id
constexpr size_t kIpUdpOverhead = 28;

// Blocks kept for resends: at 100 fps, 80 ms of history, more than Aravis
// waits before giving a frame up (its frame retention is 100 ms, but its
// requests come within a few ms of the gap).
constexpr size_t kRingBlocks = 8;

void Put16(std::vector<uint8_t>* out, uint16_t value) {
  out->push_back(uint8_t(value >> 8));
  out->push_back(uint8_t(value));
}
void Put32(std::vector<uint8_t>* out, uint32_t value) {
  Put16(out, uint16_t(value >> 16));
  Put16(out, uint16_t(value));
}
uint16_t Get16(const uint8_t* p) { return uint16_t(p[0] << 8 | p[1]); }
uint32_t Get32(const uint8_t* p) { return uint32_t(Get16(p)) << 16 | Get16(p + 2); }

// One block as sent: every packet, by packet id (leader 0, trailer last).
struct SentBlock {
  uint16_t block_id = 0;  // 0: the slot is empty
  std::vector<uint8_t> bytes;
  std::vector<size_t> starts;  // packet i is bytes[starts[i], starts[i + 1])
};

// Owns a socket.
class Fd {
 public:
  Fd() = default;
  explicit Fd(int fd) : fd_(fd) {}
  Fd(Fd&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
  Fd& operator=(Fd&& other) noexcept {
    std::swap(fd_, other.fd_);
    return *this;
  }
  ~Fd() {
    if (fd_ >= 0) close(fd_);
  }
  int get() const { return fd_; }

 private:
  int fd_ = -1;
};

std::optional<Fd> BoundUdpSocket(in_addr address, uint16_t port, bool reuse) {
  Fd fd(socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0));
  if (fd.get() < 0) return std::nullopt;
  const int one = 1;
  if (reuse) setsockopt(fd.get(), SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in local{};
  local.sin_family = AF_INET;
  local.sin_addr = address;
  local.sin_port = htons(port);
  if (bind(fd.get(), reinterpret_cast<const sockaddr*>(&local), sizeof(local)) != 0) {
    return std::nullopt;
  }
  return fd;
}

// The IPv4 address of a local interface given by name or by address.
std::optional<in_addr> LocalAddress(const std::string& name_or_address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return std::nullopt;
  std::optional<in_addr> found;
  in_addr wanted{};
  const bool numeric = inet_pton(AF_INET, name_or_address.c_str(), &wanted) == 1;
  for (ifaddrs* i = list; i != nullptr && !found; i = i->ifa_next) {
    if (i->ifa_addr == nullptr || i->ifa_addr->sa_family != AF_INET) continue;
    if ((i->ifa_flags & IFF_UP) == 0) continue;
    const in_addr address = reinterpret_cast<const sockaddr_in*>(i->ifa_addr)->sin_addr;
    if (numeric ? address.s_addr == wanted.s_addr : name_or_address == i->ifa_name) {
      found = address;
    }
  }
  freeifaddrs(list);
  return found;
}

int64_t RealTimeUs() { return g_get_real_time(); }

}  // namespace

struct FakeGvCamera::State {
  std::mutex mutex;  // guards source
  FakeImageSource source;
  std::atomic<uint64_t> filled{0};
  std::atomic<double> lost_packet_ratio{0};
  std::atomic<bool> cancel{false};
  std::atomic<uint64_t> resend_requests{0};
  std::atomic<uint64_t> packets_resent{0};
  std::atomic<uint64_t> packets_unavailable{0};

  bool honour_resend = true;
  ArvFakeCamera* camera = nullptr;  // owned
  Fd gvcp_socket;
  Fd discovery_socket;  // 255.255.255.255:3956, shared with other listeners
  Fd gvsp_socket;
  std::thread thread;

  // Only the thread below touches these.
  std::optional<sockaddr_in> controller;
  int64_t controller_time_us = 0;
  std::optional<sockaddr_in> stream_address;
  ArvBuffer* image = nullptr;
  size_t payload = 0;  // of `image`, fixed when the stream starts
  std::array<SentBlock, kRingBlocks> ring;
  size_t next_slot = 0;
  std::mt19937_64 random{std::random_device{}()};

  ~State() {
    if (image != nullptr) g_object_unref(image);
    if (camera != nullptr) g_object_unref(camera);
  }

  bool Lose() {
    return std::uniform_real_distribution<double>(0, 1)(random) < lost_packet_ratio.load();
  }

  void SendPacket(const uint8_t* data, size_t size) {
    if (!stream_address) return;
    sendto(gvsp_socket.get(), data, size, 0, reinterpret_cast<const sockaddr*>(&*stream_address),
           sizeof(*stream_address));
  }

  void Run();
  bool HandleControl(int fd);  // false when nothing was waiting
  void HandleResend(uint8_t flags, const uint8_t* data, size_t size);
  void SendFrame();
  void StopStream();
};

namespace {

// Runs on the fake's thread, inside arv_fake_camera_fill_buffer. The buffer's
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

bool FakeGvCamera::State::HandleControl(int fd) {
  std::array<uint8_t, 2048> in;
  sockaddr_in remote{};
  socklen_t remote_size = sizeof(remote);
  const ssize_t n =
      recvfrom(fd, in.data(), in.size(), 0, reinterpret_cast<sockaddr*>(&remote), &remote_size);
  if (n < 0) return false;
  if (n < ssize_t(kGvcpHeaderSize) || in[0] != kGvcpCommandType) return true;
  const uint8_t flags = in[1];
  const uint16_t command = Get16(&in[2]);
  const size_t data_size = std::min<size_t>(Get16(&in[4]), size_t(n) - kGvcpHeaderSize);
  const uint16_t packet_id = Get16(&in[6]);
  const uint8_t* data = in.data() + kGvcpHeaderSize;

  // The stream's resend requests come from its own socket, not the
  // controller's: they are no register access.
  if (command == kPacketResendCmd) {
    HandleResend(flags, data, data_size);
    return true;
  }

  // The first client to take the control channel privilege owns writes until
  // it releases it or stops its heartbeat, as in Aravis's own GigE Vision fake.
  bool write_access = true;
  if (controller) {
    if (RealTimeUs() - controller_time_us >
        int64_t(arv_fake_camera_get_heartbeat_timeout(camera)) * 1000) {
      controller.reset();
      arv_fake_camera_set_control_channel_privilege(camera, 0);
    } else {
      write_access = controller->sin_addr.s_addr == remote.sin_addr.s_addr &&
                     controller->sin_port == remote.sin_port;
    }
  }

  std::vector<uint8_t> ack;
  auto begin_ack = [&](uint16_t ack_command, size_t size) {
    ack.clear();
    Put16(&ack, 0);  // status: success
    Put16(&ack, ack_command);
    Put16(&ack, uint16_t(size));
    Put16(&ack, packet_id);
  };
  switch (command) {
    case kDiscoveryCmd: {
      begin_ack(kDiscoveryCmd + 1, kDiscoveryDataSize);
      ack.resize(kGvcpHeaderSize + kDiscoveryDataSize);
      arv_fake_camera_read_memory(camera, 0, kDiscoveryDataSize, ack.data() + kGvcpHeaderSize);
      break;
    }
    case kReadMemoryCmd: {
      if (data_size < 8) return true;
      const uint32_t address = Get32(data);
      const uint32_t size = std::min<uint32_t>(Get32(data + 4) & 0xffff, kMaxGvcpData);
      begin_ack(kReadMemoryCmd + 1, 4 + size);
      Put32(&ack, address);
      ack.resize(kGvcpHeaderSize + 4 + size);
      arv_fake_camera_read_memory(camera, address, size, ack.data() + kGvcpHeaderSize + 4);
      break;
    }
    case kWriteMemoryCmd: {
      if (data_size < 4 || !write_access) return true;
      const uint32_t address = Get32(data);
      arv_fake_camera_write_memory(camera, address, guint32(data_size - 4), data + 4);
      begin_ack(kWriteMemoryCmd + 1, 4);
      Put32(&ack, address);
      break;
    }
    case kReadRegisterCmd: {
      const size_t count = data_size / 4;
      if (count == 0) return true;
      begin_ack(kReadRegisterCmd + 1, 4 * count);
      for (size_t i = 0; i < count; ++i) {
        const uint32_t address = Get32(data + 4 * i);
        guint32 value = 0;
        arv_fake_camera_read_register(camera, address, &value);
        Put32(&ack, value);
        // Aravis's heartbeat is a read of this register.
        if (address == kControlChannelPrivilegeRegister) controller_time_us = RealTimeUs();
      }
      break;
    }
    case kWriteRegisterCmd: {
      const size_t count = data_size / 8;
      if (count == 0 || !write_access) return true;
      for (size_t i = 0; i < count; ++i) {
        arv_fake_camera_write_register(camera, Get32(data + 8 * i), Get32(data + 8 * i + 4));
      }
      begin_ack(kWriteRegisterCmd + 1, 4);
      Put32(&ack, uint32_t(count));
      break;
    }
    default:
      return true;  // unknown: no answer, as a camera that does not implement it
  }
  sendto(fd, ack.data(), ack.size(), 0, reinterpret_cast<const sockaddr*>(&remote), remote_size);

  const bool privileged = arv_fake_camera_get_control_channel_privilege(camera) != 0;
  if (!controller && privileged) {
    controller = remote;
    controller_time_us = RealTimeUs();
  } else if (controller && !privileged) {
    controller.reset();
  }
  return true;
}

void FakeGvCamera::State::HandleResend(uint8_t flags, const uint8_t* data, size_t size) {
  ++resend_requests;
  if (!honour_resend) return;
  uint32_t block_id = 0, first = 0, last = 0;
  if ((flags & kGvcpFlagExtendedIds) != 0) {
    // channel, 64-bit block id, 32-bit packet ids
    if (size < 20) return;
    block_id = Get32(data + 8);
    first = Get32(data + 12);
    last = Get32(data + 16);
  } else {
    if (size < 12) return;
    block_id = Get32(data) & 0xffff;
    first = Get32(data + 4) & 0xffffff;
    last = Get32(data + 8) & 0xffffff;
  }
  const auto block = std::find_if(ring.begin(), ring.end(), [&](const SentBlock& b) {
    return b.block_id != 0 && b.block_id == block_id;
  });
  if (block == ring.end()) {
    packets_unavailable += last >= first ? last - first + 1 : 0;
    return;
  }
  const uint32_t n_packets = uint32_t(block->starts.size() - 1);
  for (uint32_t id = first; id <= last && id < n_packets; ++id) {
    ++packets_resent;
    if (Lose()) continue;  // a resent packet crosses the same lossy network
    SendPacket(block->bytes.data() + block->starts[id], block->starts[id + 1] - block->starts[id]);
  }
}

void FakeGvCamera::State::StopStream() {
  stream_address.reset();
  if (image != nullptr) g_object_unref(image);
  image = nullptr;
}

void FakeGvCamera::State::SendFrame() {
  if (!stream_address) {
    GSocketAddress* address = arv_fake_camera_get_stream_address(camera);
    sockaddr_in native{};
    const bool ok =
        address != nullptr && g_socket_address_to_native(address, &native, sizeof(native), nullptr);
    if (address != nullptr) g_object_unref(address);
    if (!ok) return;
    stream_address = native;
    payload = arv_fake_camera_get_payload(camera);
    image = arv_buffer_new(payload, nullptr);
  }
  guint32 packet_size = 0;
  arv_fake_camera_fill_buffer(camera, image, &packet_size);
  // The buffer's own size reads 0: Aravis's fake leaves it to the receiver.
  const auto* pixels = static_cast<const uint8_t*>(arv_buffer_get_data(image, nullptr));
  const uint16_t block_id = uint16_t(arv_buffer_get_frame_id(image));
  const size_t chunk = packet_size > kIpUdpOverhead + kGvspHeaderSize
                           ? packet_size - kIpUdpOverhead - kGvspHeaderSize
                           : 1024;

  SentBlock& block = ring[next_slot];
  next_slot = (next_slot + 1) % ring.size();
  block.block_id = block_id;
  block.bytes.clear();
  block.starts.clear();
  uint32_t packet_id = 0;
  auto begin_packet = [&](uint8_t content) {
    block.starts.push_back(block.bytes.size());
    Put16(&block.bytes, 0);  // status: success
    Put16(&block.bytes, block_id);
    Put32(&block.bytes, uint32_t(content) << 24 | packet_id++);
  };
  begin_packet(kLeader);
  Put16(&block.bytes, 0);  // flags
  Put16(&block.bytes, kImagePayloadType);
  const uint64_t timestamp = arv_buffer_get_timestamp(image);
  Put32(&block.bytes, uint32_t(timestamp >> 32));
  Put32(&block.bytes, uint32_t(timestamp));
  Put32(&block.bytes, uint32_t(arv_buffer_get_image_pixel_format(image)));
  gint x = 0, y = 0, width = 0, height = 0;
  arv_buffer_get_image_region(image, &x, &y, &width, &height);
  Put32(&block.bytes, uint32_t(width));
  Put32(&block.bytes, uint32_t(height));
  Put32(&block.bytes, uint32_t(x));
  Put32(&block.bytes, uint32_t(y));
  Put16(&block.bytes, 0);  // x padding
  Put16(&block.bytes, 0);  // y padding
  for (size_t offset = 0; offset < payload; offset += chunk) {
    begin_packet(kPayload);
    const size_t n = std::min(chunk, payload - offset);
    block.bytes.insert(block.bytes.end(), pixels + offset, pixels + offset + n);
  }
  begin_packet(kTrailer);
  Put32(&block.bytes, kImagePayloadType);
  Put32(&block.bytes, 0);
  block.starts.push_back(block.bytes.size());

  for (size_t i = 0; i + 1 < block.starts.size(); ++i) {
    // Answer resend requests while sending, as a camera does, rather than
    // one frame late.
    if (i % 32 == 31) {
      while (HandleControl(gvcp_socket.get())) {
      }
    }
    if (Lose()) continue;
    SendPacket(block.bytes.data() + block.starts[i], block.starts[i + 1] - block.starts[i]);
  }
}

void FakeGvCamera::State::Run() {
  bool streaming = false;
  std::array<pollfd, 2> fds{};
  fds[0] = {.fd = gvcp_socket.get(), .events = POLLIN, .revents = 0};
  fds[1] = {.fd = discovery_socket.get(), .events = POLLIN, .revents = 0};
  const nfds_t n_fds = discovery_socket.get() >= 0 ? 2 : 1;
  while (!cancel.load()) {
    guint64 next_us = 0;
    if (streaming) {
      arv_fake_camera_get_sleep_time_for_next_frame(camera, &next_us);
    } else {
      next_us = guint64(RealTimeUs()) + 100000;
    }
    // Answer control traffic (and resend requests) until the next frame is due.
    do {
      const int64_t wait_ms = std::clamp<int64_t>((int64_t(next_us) - RealTimeUs()) / 1000, 0, 100);
      if (poll(fds.data(), n_fds, int(wait_ms)) > 0) {
        for (nfds_t i = 0; i < n_fds; ++i) {
          // All that waits: at full rate this is the only look between
          // frames, and resend requests come several a frame.
          if ((fds[i].revents & POLLIN) != 0) {
            while (HandleControl(fds[i].fd)) {
            }
          }
        }
        if (arv_fake_camera_get_control_channel_privilege(camera) == 0 ||
            arv_fake_camera_get_acquisition_status(camera) == 0) {
          StopStream();
          streaming = false;
        }
      }
    } while (!cancel.load() && RealTimeUs() < int64_t(next_us));
    if (arv_fake_camera_get_control_channel_privilege(camera) != 0 &&
        arv_fake_camera_get_acquisition_status(camera) != 0) {
      // Free running, or a trigger: software ones are consumed here, others
      // come at the fake's trigger frequency.
      if (arv_fake_camera_is_in_free_running_mode(camera) ||
          !arv_fake_camera_is_in_software_trigger_mode(camera) ||
          arv_fake_camera_check_and_acknowledge_software_trigger(camera)) {
        SendFrame();
      }
      streaming = true;
    }
  }
}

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
  const std::optional<in_addr> address = LocalAddress(options.address);
  if (!address) {
    return absl::UnavailableError(fmt::format(
        "cannot run a fake GigE Vision camera on '{}': not the name or IPv4 address of a local "
        "interface that is up",
        options.address));
  }
  auto state = std::make_unique<State>();
  std::optional<Fd> gvcp = BoundUdpSocket(*address, kGvcpPort, false);
  std::optional<Fd> gvsp = BoundUdpSocket(*address, 0, false);
  if (!gvcp || !gvsp) {
    return absl::UnavailableError(fmt::format(
        "cannot run a fake GigE Vision camera on '{}': its GVCP port ({}) is taken (another fake "
        "there?)",
        options.address, kGvcpPort));
  }
  state->gvcp_socket = *std::move(gvcp);
  state->gvsp_socket = *std::move(gvsp);
  // Broadcast discovery (`iris list`); optional, as for Aravis's fake.
  in_addr broadcast{};
  broadcast.s_addr = INADDR_BROADCAST;
  if (std::optional<Fd> discovery = BoundUdpSocket(broadcast, kGvcpPort, true)) {
    state->discovery_socket = *std::move(discovery);
  }
  state->camera = arv_fake_camera_new_full(options.serial.c_str(), nullptr);
  GInetAddress* inet = g_inet_address_new_from_bytes(
      reinterpret_cast<const guint8*>(&address->s_addr), G_SOCKET_FAMILY_IPV4);
  arv_fake_camera_set_inet_address(state->camera, inet);
  g_object_unref(inet);
  // Aravis asks for resends only from a camera that says it honours them.
  guint32 capability = 0;
  arv_fake_camera_read_register(state->camera, kGvcpCapabilityRegister, &capability);
  if (options.resend_packets) capability |= kCapabilityPacketResend;
  arv_fake_camera_write_register(state->camera, kGvcpCapabilityRegister, capability);
  state->lost_packet_ratio = options.lost_packet_ratio;
  state->honour_resend = options.resend_packets;
  State* raw = state.get();
  state->thread = std::thread([raw] { raw->Run(); });
  return std::unique_ptr<FakeGvCamera>(new FakeGvCamera(std::move(options), std::move(state)));
}

FakeGvCamera::FakeGvCamera(FakeGvCameraOptions options, std::unique_ptr<State> state)
    : options_(std::move(options)), state_(std::move(state)) {}

FakeGvCamera::~FakeGvCamera() {
  // Joins the fake's thread, the only caller of Fill, before state_ goes.
  state_->cancel = true;
  state_->thread.join();
}

std::string FakeGvCamera::Uri() const {
  in_addr address{};
  if (inet_pton(AF_INET, options_.address.c_str(), &address) == 1) {
    return "aravis:" + options_.address;
  }
  return "aravis:" + DeviceId();
}

void FakeGvCamera::SetLostPacketRatio(double ratio) { state_->lost_packet_ratio = ratio; }

void FakeGvCamera::SetImageSource(FakeImageSource source) {
  ArvFakeCamera* fake = state_->camera;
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

FakeGvCamera::ResendStats FakeGvCamera::Resends() const {
  return {.requests = state_->resend_requests.load(),
          .packets_resent = state_->packets_resent.load(),
          .packets_unavailable = state_->packets_unavailable.load()};
}

}  // namespace iris::drivers::aravis
