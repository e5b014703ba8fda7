// What store_commit_loop commits, shared with store_kill_test so that the
// test can rebuild every version's exact content: version v of key k is a
// function of (k, v) alone.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "iris/store/calibration_store.h"

namespace iris::store::commit_loop {

// Three keys: two sizes of one serial, and a serial too long for a folder
// name (stored under a hashed one).
inline const std::vector<CalibrationKey>& Keys() {
  static const std::vector<CalibrationKey> keys = {
      {"SN-KILL", 640, 480}, {"SN-KILL", 1280, 960}, {std::string(300, 'L') + "/..", 640, 480}};
  return keys;
}

inline constexpr const char* kCameraId = "loop";

inline int64_t CreatedUnixNs(size_t key, int version) {
  return 1700000000000000000 + int64_t(key) * 1000000000 + version;
}

inline calib::CalibrationRecord Record(size_t key, int version) {
  const CalibrationKey& k = Keys()[key];
  calib::CalibrationRecord record;
  const double fx = 400.0 + version + 1000.0 * double(key);
  const std::vector<double> distortion = {-0.1, 0.02, 0.001, -0.0005, 0.0};
  record.camera = *geometry::Camera::Create(geometry::ModelId::kRadTan5, k.width, k.height, fx,
                                            fx * 1.001, k.width / 2.0, k.height / 2.0, distortion);
  record.param_std = {0.5, 0.5, 0.3, 0.3, 0.001, 0.002, 0.0001, 0.0001, 0.0};
  record.rms_px = 0.1 + 0.001 * version;
  record.camera_name = "loop";
  record.calibration_time = "2023-11-14T22:13:20Z";
  // Some bulk: a file of about 2.4 KB, as a small real calibration.
  for (int view = 0; view < 12; ++view) {
    record.views.push_back({"view " + std::to_string(view), 0.1, 54, 0, false, ""});
  }
  return record;
}

// The exact text a committed version must have on disk.
inline std::string ExpectedJson(size_t key, int version) {
  return StoredCalibrationToJson(Keys()[key], version, CreatedUnixNs(key, version), kCameraId,
                                 Record(key, version));
}

}  // namespace iris::store::commit_loop
