// The V4L2 backend: USB (UVC) webcams and other Video4Linux2 capture devices.
//
// URIs
//   v4l2:/dev/video0
//   v4l2:/dev/v4l/by-id/usb-046d_HD_Pro_Webcam_C920_1234-video-index0   (stable name)
//   v4l2:/dev/video0?format=yuyv&width=640&height=480&fps=30&buffers=6
// Query keys, all optional: `format` (a PixelFormat name), `width`, `height`,
// `fps`: the stream Start negotiates when its StreamConfig leaves a field
// unset (a set StreamConfig field wins; unset everywhere keeps the device's
// current setting); `buffers` [6]: driver buffers to request, 2..32.
// Unknown keys are InvalidArgument.
//
// Discovery (Enumerate) lists the nodes that can capture video: device_caps
// has V4L2_CAP_VIDEO_CAPTURE and V4L2_CAP_STREAMING. Metadata nodes (the
// second /dev/videoN a UVC camera has) and output devices are skipped.
// CameraInfo::model is the card name; CameraInfo::serial is the bus_info
// ("usb-0000:00:14.0-1"), the closest V4L2 has to a serial number; formats
// are every (format, size) the device offers in a PixelFormat Iris reads,
// with the fastest frame rate of each. No device nodes is an empty list. A
// node that exists but cannot be opened (permission) is left out, unless no
// camera could be listed at all: then the error says how to fix it.
//
// Pixel formats: YUYV, MJPEG (also JPEG), GREY, Y16, RGB24, BGR24 and 8-bit
// Bayer SRGGB8, SBGGR8, SGRBG8, SGBRG8. Single-planar capture only.
//
// Negotiation. VIDIOC_S_FMT returns what the driver granted, which may
// differ from the request (the nearest size it has, another format). Start
// succeeds with the granted stream, ActiveConfig() reports it, and a message
// naming both goes to V4l2Options::log. A format the device does not list at
// all is InvalidArgument naming the ones it has. The frame rate is set with
// VIDIOC_S_PARM; the driver rounds it to an interval it offers.
//
// Controls (units as docs/CONVENTIONS.md, except where a driver gives none):
//   exposure_us    V4L2_CID_EXPOSURE_ABSOLUTE, which counts 100 us: the range
//                  and values are the driver's times 100, and a value is
//                  rounded to the nearest 100 us. FailedPrecondition while
//                  auto_exposure is 1.
//   auto_exposure  0 manual, 1 auto: V4L2_CID_EXPOSURE_AUTO's MANUAL, or its
//                  AUTO item (APERTURE_PRIORITY when the device has no AUTO,
//                  as most UVC webcams).
//   gain           V4L2_CID_GAIN in the driver's own units. There is no
//                  gain_db: V4L2 does not say what a step of gain is.
//   frame_rate     frames per second, via VIDIOC_S_PARM (when the driver
//                  has V4L2_CAP_TIMEPERFRAME); the range is that of the
//                  intervals the active format and size offer (0.1..1000
//                  when the driver lists none).
//   auto_focus     V4L2_CID_FOCUS_AUTO, 0 fixed focus, 1 continuous autofocus.
//   focus          V4L2_CID_FOCUS_ABSOLUTE in the driver's units (a lens
//                  position; larger is usually nearer). FailedPrecondition
//                  while auto_focus is 1.
// A control the device lacks is absent from Controls() and NotFound when
// asked for; a value outside the range is OutOfRange.
//
// WARNING: calibration needs a fixed focus. Intrinsics hold for one lens
// position only, and a webcam's autofocus moves the lens while the target
// moves. Call FixFocusForCalibration before capturing calibration views, and
// keep the focus value with the calibration.
//
// Buffers and ownership. Start maps `buffers` driver buffers (mmap). A
// grabbed Frame points into a mapped buffer, without a copy, and holds it:
// when the last copy of the Frame is destroyed the buffer goes back to the
// driver (VIDIOC_QBUF), from whichever thread lets go. The mapping belongs
// to the buffers, not to the FrameSource: Stop() or destroying the source
// while frames are alive is safe. The frames keep their (still valid)
// pixels, their requeue becomes a no-op, and the memory is unmapped and the
// device closed when the last of them goes.
// So that consumers that hold frames can never stall the stream, two
// buffers (one if the driver grants only two) always stay with the driver: a
// frame that would take one of those is copied (into a pool) and its buffer
// requeued at once. Holding frames therefore costs copies, never a deadlock;
// with the default 6 buffers, 4 frames can be held without a copy.
// Statistics(): "frames_delivered", "frames_copied" (out of the reserve) and
// "buffers_rejected" (V4L2_BUF_FLAG_ERROR or truncated, requeued unseen),
// counted since Open.
//
// Timestamps. device_timestamp_ns is the driver's buffer timestamp; with
// V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC (UVC, most drivers) it is on
// CLOCK_MONOTONIC, the clock of host_timestamp_ns, taken when the frame was
// captured (start or end of exposure, driver-dependent), while
// host_timestamp_ns is when Grab dequeued it. `sequence` is the driver's
// v4l2_buffer.sequence (widened past 2^32): it counts the frames the device
// captured, so gaps are frames dropped for want of a free buffer.
//
// Errors.
//   NotFound          no such device node (the message lists the ones there are)
//   PermissionDenied  EACCES on the node; the message names the udev rule in
//                     deploy/udev/99-iris-cameras.rules and the `video` group
//   FailedPrecondition  EBUSY: another program (or another Iris source) streams
//                     from the device
//   InvalidArgument   not a video capture device, a format it does not offer,
//                     a bad URI query
//   ResourceExhausted ENOSPC at STREAMON: not enough USB bandwidth
//   Unavailable       the device went away while open (ENODEV, POLLERR); a
//                     Grabber with a reopen function reconnects when it returns
//   DeadlineExceeded  no frame within the Grab timeout
//   Unimplemented     a driver that delivers interlaced fields
//
// Example:
//   auto camera = backends::AllBackends().Open("v4l2:/dev/video0?format=yuyv");
//   if (!camera.ok()) return camera.status();  // PermissionDenied says what to do
//   if (auto s = v4l2::FixFocusForCalibration(**camera); !s.ok()) return s;
//   auto grabber = drivers::Grabber::Start(*std::move(camera), {});
//
// Testing: iris/drivers/v4l2/testing/emulated_v4l2.h emulates V4L2 devices
// behind V4l2Syscalls (library iris_v4l2_emulation); pass it to
// MakeV4l2Backend.
//
// Known limits: no multi-planar (V4L2_CAP_VIDEO_CAPTURE_MPLANE) devices, no
// interlaced fields, no read() I/O, no USERPTR/DMABUF; only the controls
// above. Kernels before 5.0 (no V4L2_BUF_CAP_SUPPORTS_ORPHANED_BUFS) keep
// the device claimed until the frames of a stopped stream are released.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string_view>

#include "absl/status/status.h"
#include "iris/drivers/camera_registry.h"
#include "iris/drivers/frame_source.h"
#include "iris/drivers/grabber.h"
#include "iris/drivers/v4l2/v4l2_syscalls.h"

namespace iris::drivers::v4l2 {

inline constexpr std::string_view kScheme = "v4l2";
inline constexpr std::string_view kGain = "gain";  // V4L2_CID_GAIN, driver units

struct V4l2Options {
  // Notes worth a person's attention that are not errors, such as a driver
  // granting another size than the one asked for. Empty: stderr. Called from
  // the thread that calls Start; must be thread-safe if shared.
  std::function<void(std::string_view)> log;
};

// The backend over `syscalls` (shared with every source it opens, and with
// their frames). Tests pass an emulation; the registry's backend uses
// KernelV4l2Syscalls().
std::unique_ptr<drivers::CameraBackend> MakeV4l2Backend(std::shared_ptr<V4l2Syscalls> syscalls,
                                                        V4l2Options options = {});
// The backend over the kernel.
std::unique_ptr<drivers::CameraBackend> MakeV4l2Backend();

// Turns autofocus off (when the camera has auto_focus) and holds the lens at
// `focus`, or where it is now when unset (when it has focus). A camera
// without focus controls has a fixed lens: OK, nothing to do. Errors are the
// camera's (OutOfRange for a focus outside the range).
// Example:
//   if (auto s = v4l2::FixFocusForCalibration(*camera, 120); !s.ok()) return s;
absl::Status FixFocusForCalibration(drivers::FrameSource& camera,
                                    std::optional<double> focus = std::nullopt);
absl::Status FixFocusForCalibration(drivers::Grabber& grabber,
                                    std::optional<double> focus = std::nullopt);

}  // namespace iris::drivers::v4l2
