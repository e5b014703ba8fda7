#include "iris/server/current_calibration.h"

#include <fmt/format.h>

namespace iris::service {

std::string SerialOf(const ManagedCamera& camera) {
  return camera.info.serial.empty() ? camera.uri : camera.info.serial;
}

absl::StatusOr<store::CalibrationKey> KeyForCamera(const store::CalibrationStore& store,
                                                   const ManagedCamera& camera, int width,
                                                   int height) {
  const std::string serial = SerialOf(camera);
  if (width > 0 && height > 0) return store::CalibrationKey{serial, width, height};
  std::vector<store::CalibrationKey> stored;
  for (const store::CalibrationKey& key : store.Keys()) {
    if (key.serial == serial) stored.push_back(key);
  }
  if (!camera.info.formats.empty()) {
    const store::CalibrationKey first{serial, camera.info.formats.front().width,
                                      camera.info.formats.front().height};
    for (const store::CalibrationKey& key : stored) {
      if (key == first) return key;
    }
  }
  if (stored.size() == 1) return stored.front();
  std::string sizes;
  for (const store::CalibrationKey& key : stored) {
    sizes += fmt::format("{}{}x{}", sizes.empty() ? "" : ", ", key.width, key.height);
  }
  return absl::NotFoundError(
      stored.empty()
          ? fmt::format("camera {} (serial {}) has no stored calibration", camera.id, serial)
          : fmt::format("camera {} (serial {}) has calibrations at {}: give width and height",
                        camera.id, serial, sizes));
}

std::optional<geometry::Camera> CurrentCalibration(const store::CalibrationStore& store,
                                                   const ManagedCamera& camera) {
  absl::StatusOr<store::CalibrationKey> key = KeyForCamera(store, camera);
  if (!key.ok()) return std::nullopt;
  std::optional<store::StoredCalibration> stored = store.Latest(*key);
  if (!stored) return std::nullopt;
  return stored->record.camera;
}

}  // namespace iris::service
