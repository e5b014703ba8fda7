// The registry of every camera backend this build has: the composition root
// of the "scheme:..." URIs, above drivers/ (the interfaces and the hardware
// backends) and sim/ (the simulated camera). Programs link it
// (iris::camera_backends); libraries take a CameraRegistry instead.
//
// Schemes: "sim" always; "v4l2", "aravis" and "libcamera" when the build has
// them (IRIS_WITH_V4L2, IRIS_WITH_ARAVIS, IRIS_WITH_LIBCAMERA).
#pragma once

#include "iris/drivers/camera_registry.h"

namespace iris::backends {

// Built once, on first use; thread-safe.
const drivers::CameraRegistry& AllBackends();

}  // namespace iris::backends
