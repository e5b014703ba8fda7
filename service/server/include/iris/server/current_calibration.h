// Which stored calibration belongs to a camera of this irisd.
#pragma once

#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "iris/geometry/camera_models.h"
#include "iris/server/camera_manager.h"
#include "iris/store/calibration_store.h"

namespace iris::service {

// The serial a camera's calibrations are filed under: the one it reports,
// or its URI when it reports none.
std::string SerialOf(const ManagedCamera& camera);

// The store key of `camera` at `width` x `height`; with 0 x 0, the size of
// its first format if anything is stored for it, else the one size stored
// for its serial. NotFound naming the sizes stored when neither applies.
absl::StatusOr<store::CalibrationKey> KeyForCamera(const store::CalibrationStore& store,
                                                   const ManagedCamera& camera, int width = 0,
                                                   int height = 0);

// The newest calibration of `camera` (as KeyForCamera at 0 x 0), or nullopt.
// Thread-safe; fits ServiceContext::current_calibration.
std::optional<geometry::Camera> CurrentCalibration(const store::CalibrationStore& store,
                                                   const ManagedCamera& camera);

}  // namespace iris::service
