// GigE Vision and USB3 Vision cameras through Aravis 0.8: the "aravis:"
// backend.
//
// URIs (the path names one camera; Info().uri opens it again):
//   aravis:Basler-21234567     a device id, as `iris list` shows it
//   aravis:21234567            a serial number
//   aravis:192.168.1.20        a GigE Vision camera by IPv4 address: no
//                              discovery, so it also works across routers and
//                              on hosts whose other interfaces would answer
//   aravis:Fake_1              Aravis's in-process fake camera (opening it
//                              enables Aravis's "Fake" interface)
// Query keys, all optional:
//   buffers [8]          stream buffers, 2..64. A Frame holds its buffer (no
//                        copy), so consumers holding more than buffers - 2
//                        frames starve the stream (counted as underruns).
//   packet_size [0]      GigE Vision packet size in bytes; 0 keeps the camera's
//   packet_resend [1]    0 | 1: ask a GigE Vision camera to resend lost packets
//
// Controls, mapped onto GenICam (SFNC) features where the camera has them:
//   exposure_us     ExposureTime, or ExposureTimeAbs (microseconds)
//   auto_exposure   ExposureAuto: 0 Off, 1 Continuous
//   gain_db         Gain (dB)
//   gain_raw        GainRaw, only on cameras without Gain (Aravis's fake);
//                   the camera's own units
//   frame_rate      AcquisitionFrameRate or AcquisitionFrameRateAbs (setting
//                   it also sets AcquisitionFrameRateEnable where present)
//   trigger_mode    0: TriggerMode Off; 1: TriggerSelector FrameStart,
//                   TriggerMode On, TriggerSource Software
//   trigger_software  write 1: TriggerSoftware (FailedPrecondition unless
//                   trigger_mode is 1)
// Ranges are the camera's, read at open and again after every SetControl
// (one feature's bounds often depend on another's value).
//
// Streaming (see pixel_formats.h for the formats):
// - Frames are Aravis buffers handed on without a copy (except Mono10/12/14,
//   rescaled to 16 bits). Ownership: a delivered Frame owns its ArvBuffer;
//   when its last copy is destroyed the buffer goes back to the stream it
//   came from if that stream is still running, and is freed otherwise (after
//   Stop, after a restart, after the FrameSource is gone: frames may outlive
//   their camera).
// - Every buffer has a status: one that is not complete (missing packets,
//   timeout, size mismatch...) is never handed on; it is counted and
//   requeued, and its frame shows as a sequence gap.
// - Frame::sequence unwraps the camera's frame ids (frame_ids.h);
//   device_timestamp_ns is the camera's timestamp (ns; Aravis's fake uses
//   wall-clock time); host_timestamp_ns is CLOCK_MONOTONIC when the frame's
//   first packet arrived (Aravis stamps it in wall-clock time; converted).
// - Statistics(): "completed_buffers", "failures", "underruns" (Aravis's
//   stream statistics), "resent_packets", "missing_packets" and Aravis's
//   other GigE Vision counters under their own names (n_resend_requests,
//   n_missing_frames, n_timeouts...), and Iris's "frames_delivered",
//   "buffers_rejected", "control_lost" (0 or 1). They survive Stop.
// - A camera that stops answering is noticed by Aravis's heartbeat (GigE
//   Vision: some 5-6 s after the last answer). Grab then returns Unavailable,
//   so a Grabber with `reopen` reconnects (see grabber.h).
//
// Errors: NotFound for a camera that is not there (the message lists the ids
// and serials that are); Unavailable for a camera another application
// controls ("in use") or that stopped answering; PermissionDenied for a USB
// camera without access rights (udev rules); InvalidArgument for a format or
// size the camera cannot stream (naming what it offers) and malformed URIs.
//
// Threading: as FrameSource says. Aravis's process-wide device list is
// guarded inside; Enumerate and Open may be called from any thread.
//
// WARNING: opening a GigE Vision camera takes its control channel: while one
// process (or FrameSource) has it, another's open fails with Unavailable
// after some 2.5 s of retries. Enumerate lists the cameras this process has
// open from what they reported when opened, without touching them.
#pragma once

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_registry.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers::aravis {

struct AravisBackendOptions {
  // List Aravis's in-process fake camera ("Fake_1") too. Opening
  // "aravis:Fake_1" enables it either way.
  bool fake_interface = false;
};

// Scheme "aravis". Enumerate discovers GigE Vision cameras on every
// interface (about 1 s) and USB3 Vision ones; each camera is opened briefly
// to read its formats (a camera that cannot be opened is listed without).
std::unique_ptr<CameraBackend> MakeAravisBackend(AravisBackendOptions options = {});

// Opens "aravis:<id | serial | address>[?query]" without a registry.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenAravisCamera(std::string_view uri);

}  // namespace iris::drivers::aravis
