// A GigE Vision camera run inside this process on a local address: a real
// GVCP/GVSP peer for tests and demos, no hardware needed. Its registers and
// images are Aravis's fake camera (ArvFakeCamera); the protocol is Iris's own
// (Aravis's ArvGvFakeCamera ignores PACKETRESEND), so that it resends lost
// packets as a real camera does.
//
// Its features are those of Aravis's fake camera (arv-fake-camera.xml):
// Mono8, Mono16, RGB8 and the four 8-bit Bayer formats; 512x512 by default,
// up to 2048x2048; ExposureTimeAbs (us), GainRaw (0..10),
// AcquisitionFrameRate, TriggerMode / TriggerSource / TriggerSoftware. Its
// device id is "Aravis-Fake-<serial>"; open it by address
// (aravis:127.0.0.1): discovery on a host with several interfaces may pick
// another route.
//
// Example:
//   auto fake = FakeGvCamera::Create({.address = "127.0.0.1"});
//   (*fake)->SetImageSource([](const FakeFrameRequest& r) { ...fill r.pixels... });
//   auto source = OpenAravisCamera((*fake)->Uri());
//
// WARNING: one fake per address (it binds the GVCP port, 3956, there), so
// tests that use the same address must not run at the same time (CTest
// RESOURCE_LOCK). With a lost-packet ratio above 0 every GVSP packet, resent
// ones included, is dropped at that ratio. The fake answers PACKETRESEND for
// the last 8 blocks it sent (older ones are counted as unavailable and not
// answered) and says so in its GVCP capability register; with
// resend_packets = false it does neither, and a frame that lost a packet
// arrives incomplete. When it is destroyed it stops answering at
// once; a client notices some 5-6 s later (Aravis's heartbeat).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"

namespace iris::drivers::aravis {

struct FakeGvCameraOptions {
  std::string address = "127.0.0.1";  // IPv4 address of a local interface, or its name ("lo")
  std::string serial = "GV01";
  double lost_packet_ratio = 0;  // GVSP packets dropped at random, 0..1
  bool resend_packets = true;    // answer the receiver's PACKETRESEND requests
};

// One image the fake is about to send.
struct FakeFrameRequest {
  uint64_t frame_id = 0;  // the GigE Vision block id it will carry (16 bits, never 0)
  int width = 0;
  int height = 0;
  PixelFormat format = PixelFormat::kMono8;
  double exposure_us = 0;     // the camera's ExposureTimeAbs
  double gain_raw = 0;        // its GainRaw
  std::span<uint8_t> pixels;  // width x height, packed (PackedStride), to fill
};

// Called on the fake's own thread, one frame at a time.
using FakeImageSource = std::function<void(const FakeFrameRequest& request)>;

class FakeGvCamera {
 public:
  // Unavailable when the address cannot be bound (not a local address, or
  // another fake already there); InvalidArgument for a bad ratio or serial.
  static absl::StatusOr<std::unique_ptr<FakeGvCamera>> Create(FakeGvCameraOptions options = {});
  ~FakeGvCamera();  // stops answering; waits for its thread

  FakeGvCamera(const FakeGvCamera&) = delete;
  FakeGvCamera& operator=(const FakeGvCamera&) = delete;

  // "aravis:<address>" when the address is numeric, else "aravis:Aravis-Fake-<serial>".
  std::string Uri() const;
  std::string DeviceId() const { return "Aravis-Fake-" + options_.serial; }

  void SetLostPacketRatio(double ratio);
  // Replaces Aravis's diagonal ramp by `source`; empty brings the ramp back.
  // Frames in a format Iris does not map are left unfilled.
  void SetImageSource(FakeImageSource source);

  // Frames filled by the image source so far.
  uint64_t FramesFilled() const;

  struct ResendStats {
    uint64_t requests = 0;             // PACKETRESEND commands received (each asks for a range)
    uint64_t packets_resent = 0;       // packets sent again (before the loss ratio)
    uint64_t packets_unavailable = 0;  // asked for, of blocks no longer held
  };
  ResendStats Resends() const;

  struct State;  // shared with the fill callback (private)

 private:
  FakeGvCamera(FakeGvCameraOptions options, std::unique_ptr<State> state);

  const FakeGvCameraOptions options_;
  std::unique_ptr<State> state_;  // the sockets, the ArvFakeCamera and the thread
};

}  // namespace iris::drivers::aravis
