// Calibration JSON into calib::ParseJson (calib.json),
// store::ParseStoredCalibration (the store's files) and calib::ParseRigJson
// (rig.json, which `iris rectify` reads), with the rectification of a
// rig's first two cameras as `iris rectify` computes it.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "iris/calib/export.h"
#include "iris/calib/rig_export.h"
#include "iris/calib/stereo.h"
#include "iris/store/calibration_store.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto record = iris::calib::ParseJson(text);
  // What was read must write back out.
  if (record.ok()) (void)iris::calib::ToJson(*record);
  (void)iris::store::ParseStoredCalibration(text);
  auto rig = iris::calib::ParseRigJson(text);
  if (rig.ok()) {
    const auto& cameras = rig->cameras;
    (void)iris::calib::RectifyStereo(cameras[0].camera, cameras[1].camera,
                                     cameras[1].cam_from_rig * cameras[0].cam_from_rig.Inverse());
  }
  return 0;
}
