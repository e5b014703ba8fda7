// The synthetic camera as a FrameSource and a registry backend ("sim:").
#pragma once

#include <memory>

#include "iris/drivers/camera_registry.h"
#include "iris/drivers/frame_source.h"
#include "iris/sim/scene.h"

namespace iris::sim {

// Frames are paced at the frame_rate control; a consumer that grabs late
// finds the sequence advanced by the frames it missed, as on a real camera.
// Controls: exposure_us, gain_db, frame_rate, trigger_mode, trigger_software.
// In software-trigger mode Grab waits for a trigger.
absl::StatusOr<std::unique_ptr<drivers::FrameSource>> OpenSimCamera(const std::string& uri);

std::unique_ptr<drivers::CameraBackend> MakeSimBackend();

}  // namespace iris::sim
