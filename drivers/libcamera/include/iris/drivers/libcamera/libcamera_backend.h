// Cameras through libcamera (CSI sensors behind an ISP, UVC webcams): the
// "libcamera:" backend. Built against libcamera 0.0.3 (Debian 12); what
// differs between libcamera releases is kept in drivers/libcamera/compat.h.
//
// URIs:
//   libcamera:/base/soc/i2c0mux/i2c@1/imx219@10     a camera id, as `iris list`
//                                                  shows it
// Query keys, all optional:
//   role [video]    the StreamRole the configuration starts from:
//                   video | viewfinder | still | raw
//   buffers [0]     frame buffers to allocate; 0 keeps libcamera's count for
//                   the role. A Frame holds its buffer (no copy), so
//                   consumers holding all of them stall the stream.
//   exact [0]       0 | 1: with 1, Start fails when libcamera adjusts the
//                   requested size or format instead of streaming the
//                   adjusted one
//
// Start: the role's configuration, with the requested pixel format (mapped
// as libcamera_formats.h says; unset keeps the role's default when Iris
// takes it, else the best one offered), size and buffer count, then
// validate(). An Adjusted configuration streams as adjusted (ActiveConfig()
// tells; Statistics()["config_adjusted"] counts them) unless exact=1; one
// whose format Iris cannot take is InvalidArgument naming the formats the
// camera offers. The image keeps the sensor's orientation (no transform).
//
// Controls, where the camera has the libcamera control:
//   exposure_us     ExposureTime (us); setting it turns AeEnable off
//   auto_exposure   AeEnable
//   gain_db         AnalogueGain, a linear factor: gain_db = 20 log10(gain);
//                   setting it turns AeEnable off
//   frame_rate      FrameDurationLimits, both ends set to 1e6 / fps us
//   auto_focus      AfMode: 0 Manual, 1 Continuous
//   focus           LensPosition (dioptres); setting it sets AfMode Manual
// There is no trigger in libcamera. Controls take effect with the next
// request queued; GetControl returns the value of the latest completed
// frame's metadata, or the value last set.
//
// Frames: the buffers are mmapped once and handed on without a copy (except
// formats that need a conversion, see libcamera_formats.h). Ownership: a
// delivered Frame holds its Request; when its last copy is destroyed the
// Request is queued again if the camera still streams, and simply released
// otherwise. The mapping stays valid while any Frame holds it, also after
// Stop or the FrameSource is gone. A request that completes with an error
// or is cancelled is never handed on (counted in
// Statistics()["failed_frames"]). Frame::sequence is the frame's
// FrameMetadata sequence (gaps are frames the pipeline dropped);
// device_timestamp_ns is the SensorTimestamp metadata (start of exposure,
// the kernel's CLOCK_MONOTONIC on V4L2 pipelines), else the buffer's
// timestamp; host_timestamp_ns is CLOCK_MONOTONIC when libcamera completed
// the request.
//
// Threading: libcamera calls back (requestCompleted, disconnected,
// cameraAdded/cameraRemoved) on its own threads; the handlers only record
// the event, and Grab does the work. libcamera allows one CameraManager per
// process: this backend owns it (started on first use, kept until exit), so
// nothing else in the process may create one.
//
// Errors: NotFound for an unknown camera id, naming the ids libcamera has
// (no cameras is not an error for Enumerate); Unavailable for a camera in
// use elsewhere (acquire() says EBUSY) and from Grab once the camera is
// unplugged (disconnected); InvalidArgument for formats and sizes it cannot
// stream and malformed URIs. WARNING: a camera whose device nodes this user
// may not open is not listed at all (libcamera skips it silently); check
// the groups "video" and "render" when a camera is missing.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_registry.h"
#include "iris/drivers/frame_source.h"

// (`libcam`, not `libcamera`: inside iris::drivers that name would hide
// libcamera's own namespace.)
namespace iris::drivers::libcam {

// Scheme "libcamera".
std::unique_ptr<CameraBackend> MakeLibcameraBackend();

// Opens "libcamera:<id>[?query]" without a registry.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenLibcameraCamera(std::string_view uri);

// The libcamera version this build runs against ("v0.0.3"); starts the
// process's CameraManager if it is not running yet.
std::string LibcameraVersion();

}  // namespace iris::drivers::libcam
