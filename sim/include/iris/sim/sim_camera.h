// The synthetic camera as a FrameSource and a registry backend ("sim:").
#pragma once

#include <memory>
#include <string>

#include "iris/drivers/camera_registry.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame_source.h"
#include "iris/sim/scene.h"

namespace iris::sim {

struct SimCameraOptions {
  // Paces the frames, stamps their host_timestamp_ns and counts Grab's
  // timeout; null is MonotonicClock(). A test gives a ManualClock and moves
  // it itself.
  // WARNING: on a clock that stands still a Grab waits until a trigger or
  // Stop(); a Grabber over such a camera can stop only once the clock passes
  // its grab_timeout.
  std::shared_ptr<drivers::Clock> clock = drivers::MonotonicClock();
};

// Frames are paced at the frame_rate control on the options' clock: frame n
// is due n / fps after Start (device_timestamp_ns = that offset). A consumer
// that grabs late gets the newest due frame, the sequence advanced by the
// frames it missed, as on a real camera. A frame is rendered when it is
// grabbed (for the time a render takes see bench/sim_render_bench.cc), so a
// frame rate above the render rate drops frames; but without noise (noise=0,
// shot_noise=0) a held view with unchanged exposure and gain reuses the last
// frame's pixels (scene.h), up to the 240 fps maximum. Stop() wakes a
// waiting Grab at once, whatever the clock.
// Controls: exposure_us [10, 1e6], gain_db [0, 24], frame_rate [0.1, 240],
// trigger_mode {0 free-running, 1 software}, trigger_software (write 1 in
// trigger mode to release one frame; FailedPrecondition when free-running).
// In trigger mode Grab waits up to its timeout for a trigger.
// Start accepts only the scene's size and format (or leaves them unset);
// query key disconnect_after=N makes Grab fail with Unavailable after N
// frames (see scene.h). Info().uri is the URI with its keys sorted, and the
// serial "SIM-" + a hash of it.
absl::StatusOr<std::unique_ptr<drivers::FrameSource>> OpenSimCamera(const std::string& uri,
                                                                    SimCameraOptions options = {});

// Scheme "sim"; Enumerate lists sim:checkerboard, sim:aprilgrid and sim:charuco.
// Every camera it opens gets `options`.
std::unique_ptr<drivers::CameraBackend> MakeSimBackend(SimCameraOptions options = {});

}  // namespace iris::sim
