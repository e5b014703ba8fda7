// The registry of every camera backend this build has.
#pragma once

#include "iris/drivers/camera_registry.h"

namespace iris::drivers {

// Built once, on first use; thread-safe.
const CameraRegistry& AllBackends();

}  // namespace iris::drivers
