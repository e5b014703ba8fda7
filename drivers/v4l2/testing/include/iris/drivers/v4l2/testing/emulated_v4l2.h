// A userspace emulation of V4L2 capture devices, behind the V4l2Syscalls
// seam, so that the V4L2 backend's own code runs unchanged in tests on a
// machine without V4L2 (or a camera).
//
// Its devices behave as the kernel documents (the V4L2 uAPI and the rules
// of videobuf2, the buffer queue every modern driver uses), modelled on the
// kernel's `vivid` test driver:
// - VIDIOC_QUERYCAP: `capabilities` is the whole device's (video and
//   metadata capture, as UVC reports), `device_caps` this node's.
// - ENUM_FMT, ENUM_FRAMESIZES (discrete or stepwise), ENUM_FRAMEINTERVALS
//   (discrete), G/S/TRY_FMT: S_FMT never fails for a format or size it lacks
//   but grants the nearest (an unknown fourcc becomes the first format, a
//   size the nearest listed, or clamped and aligned for a stepwise range);
//   fields are always V4L2_FIELD_NONE. S_FMT on a queue with buffers
//   allocated is EBUSY (vb2_is_busy), from any file handle.
// - G/S_PARM: the frame interval, snapped to the nearest one listed.
// - The queue (memory-mapped I/O only; USERPTR and DMABUF are EINVAL):
//   REQBUFS makes its file handle the owner, and the others' REQBUFS, QBUF,
//   DQBUF, STREAMON and STREAMOFF get EBUSY; REQBUFS while streaming is
//   EBUSY; REQBUFS(0) with buffers still mapped orphans them
//   (V4L2_BUF_CAP_SUPPORTS_ORPHANED_BUFS): their memory stays valid until
//   munmap. QBUF of a buffer not dequeued is EINVAL; DQBUF when not
//   streaming is EINVAL, and with nothing ready EAGAIN (O_NONBLOCK) or a
//   wait; STREAMON before REQBUFS is EINVAL; STREAMOFF returns every buffer
//   to the application. mmap needs MAP_SHARED and a QUERYBUF offset.
//   Closing a file handle that still has mappings keeps it alive (as the
//   kernel's mapping holds the file) until the last munmap; then its queue
//   is released.
// - poll: POLLIN | POLLRDNORM with a buffer done, POLLERR when not
//   streaming, POLLERR | POLLHUP | POLLPRI once unplugged.
// - Controls (QUERYCTRL, also with V4L2_CTRL_FLAG_NEXT_CTRL, QUERYMENU,
//   G/S_CTRL): integers are clamped to the range and rounded to the step, a
//   menu item out of range is ERANGE and a skipped one EINVAL, read-only is
//   EACCES; V4L2_CID_EXPOSURE_ABSOLUTE is INACTIVE unless
//   V4L2_CID_EXPOSURE_AUTO is MANUAL, and V4L2_CID_FOCUS_ABSOLUTE INACTIVE
//   and VOLATILE while V4L2_CID_FOCUS_AUTO is on (it then hunts, as an
//   autofocus does).
// - An unknown request is ENOTTY; a bad type, index or value EINVAL.
// - Unplug: open() is ENOENT, every ioctl and mmap on an open handle ENODEV;
//   close and munmap still work and mapped memory stays valid. Replug brings
//   a fresh instance of the device back at the same path.
//
// Frames: a streaming device captures one frame per frame interval, timed
// from STREAMON, into the oldest queued buffer; with none queued the frame
// is dropped, so v4l2_buffer.sequence (counting from 0 at STREAMON) shows a
// gap. Pixels come from the synthetic camera (sim::Renderer) at the sequence
// number, encoded with drivers::EncodeAs into the negotiated format (MJPEG
// at quality 90) and laid out with the driver's bytesperline. The sim scene
// fixes the lens at its own size; other sizes scale the intrinsics (a
// scaler, not a crop). Exposure is V4L2_CID_EXPOSURE_ABSOLUTE x 100 us
// (10 ms while auto), gain V4L2_CID_GAIN x 0.1 dB. Timestamps are
// CLOCK_MONOTONIC at the end of the frame's interval, STREAMON + (n + 1)
// intervals for the n-th frame due (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC |
// V4L2_BUF_FLAG_TSTAMP_SRC_EOF); rendering it takes a few milliseconds more.
//
// Stricter than the kernel where that finds bugs: munmap of an address that
// is not mapped is EINVAL (counted in BadMunmaps()).
//
// Thread-safe. File descriptors are numbers of its own (from 1000), never
// the kernel's.
//
// Example:
//   auto emulation = EmulatedV4l2::Create();
//   ASSERT_TRUE(emulation->AddDevice(WebcamSpec("/dev/video0")).ok());
//   auto backend = MakeV4l2Backend(emulation);
//   auto camera = backend->Open(*ParseCameraUri("v4l2:/dev/video0?format=yuyv"));
#pragma once

#include <poll.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "iris/drivers/v4l2/v4l2_syscalls.h"

namespace iris::drivers::v4l2 {

struct EmulatedFormat {
  uint32_t fourcc = 0;  // V4L2_PIX_FMT_*
  // Discrete sizes (width, height); or, when `stepwise` is set, a range.
  std::vector<std::pair<int, int>> sizes;
  struct Stepwise {
    int min_width, max_width, step_width;
    int min_height, max_height, step_height;
  };
  std::optional<Stepwise> stepwise;
  std::vector<int> fps = {30, 15};  // the frame intervals 1/fps of every size
};

struct EmulatedControl {
  uint32_t id = 0;    // V4L2_CID_*
  uint32_t type = 0;  // V4L2_CTRL_TYPE_INTEGER, _BOOLEAN or _MENU
  std::string name;
  int32_t minimum = 0;
  int32_t maximum = 0;
  int32_t step = 1;
  int32_t default_value = 0;
  uint32_t flags = 0;                   // V4L2_CTRL_FLAG_READ_ONLY...
  uint64_t menu_skip = 0;               // menu items absent (bit i: item i)
  std::vector<std::string> menu_names;  // by item; empty: "Item N"
};

struct EmulatedDeviceSpec {
  std::string path = "/dev/video0";
  std::string driver = "vivid";
  std::string card = "Iris emulated webcam";
  std::string bus_info = "platform:vivid-000";
  // A UVC-style metadata node (device_caps V4L2_CAP_META_CAPTURE): no video.
  bool metadata_node = false;
  // What the sensor sees (a sim: URI); its width and height are the lens's.
  std::string scene_uri = "sim:checkerboard?width=640&height=480&fx=450&fy=450";
  std::vector<EmulatedFormat> formats;  // the first is the default
  std::vector<EmulatedControl> controls;
  bool timeperframe = true;    // V4L2_CAP_TIMEPERFRAME: the frame rate can be set
  int bytesperline_align = 1;  // rows padded to a multiple of this many bytes
  int min_buffers = 2;
  int max_buffers = 32;
};

// A UVC-like webcam at `path`: YUYV 640x480 and 320x240 (30, 15 fps), MJPEG
// 640x480 and 1280x960, GREY and Y16 640x480, the four 8-bit Bayer orders
// 640x480, and the controls of a typical webcam: exposure auto (MANUAL and
// APERTURE_PRIORITY only, default aperture priority), exposure absolute
// 3..2047 (x 100 us, default 100), gain 0..255, focus auto (default on),
// focus absolute 0..250 step 5.
EmulatedDeviceSpec WebcamSpec(
    std::string path = "/dev/video0",
    std::string scene_uri = "sim:checkerboard?width=640&height=480&fx=450&fy=450");
// The metadata node a UVC camera has beside its video node.
EmulatedDeviceSpec MetadataNodeSpec(std::string path = "/dev/video1");

class EmulatedV4l2 : public V4l2Syscalls {
 public:
  static std::shared_ptr<EmulatedV4l2> Create();
  ~EmulatedV4l2() override;

  // Plugs in a device; InvalidArgument for a path in use, a bad scene URI
  // or a spec without formats (video nodes).
  absl::Status AddDevice(EmulatedDeviceSpec spec);
  // The device goes away (see the header comment). No-op for an unknown path.
  void Unplug(std::string_view path);
  // A fresh instance of an unplugged device at its old path.
  absl::Status Replug(std::string_view path);
  // open() of `path` fails with EACCES while `denied`.
  void SetAccessDenied(std::string_view path, bool denied);

  // For tests: the state the device is in.
  struct QueueState {
    int buffers = 0;   // allocated by REQBUFS
    int queued = 0;    // with the driver, waiting to be filled
    int done = 0;      // filled, waiting for DQBUF
    int dequeued = 0;  // with the application
    int mapped = 0;    // mappings of this device's buffers, orphans included
    bool streaming = false;
    uint64_t frames_captured = 0;  // since the device was plugged in
    uint64_t frames_dropped = 0;   // no buffer queued when a frame was due
  };
  QueueState Queue(std::string_view path) const;
  // The value of control `id`; nullopt for an unknown path or control.
  std::optional<int32_t> ControlValue(std::string_view path, uint32_t id) const;
  // True when [data, data + size) lies inside one mapped buffer.
  bool IsInsideMapping(const void* data, size_t size) const;
  int OpenFiles() const;   // descriptors not yet closed
  int Mappings() const;    // live mmaps
  int BadMunmaps() const;  // munmaps of what was not mapped

  // V4l2Syscalls.
  int Open(const char* path, int flags) override;
  int Close(int fd) override;
  int Ioctl(int fd, unsigned long request, void* arg) override;
  void* Mmap(void* addr, size_t length, int prot, int flags, int fd, off_t offset) override;
  int Munmap(void* addr, size_t length) override;
  int Poll(pollfd* fds, nfds_t nfds, int timeout_ms) override;
  std::vector<std::string> ListDeviceNodes() override;

 private:
  struct State;
  EmulatedV4l2();
  const std::unique_ptr<State> state_;
};

}  // namespace iris::drivers::v4l2
