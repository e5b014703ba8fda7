// Calibration JSON into calib::ParseJson (calib.json) and
// store::ParseStoredCalibration (the store's files).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "iris/calib/export.h"
#include "iris/store/calibration_store.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto record = iris::calib::ParseJson(text);
  // What was read must write back out.
  if (record.ok()) (void)iris::calib::ToJson(*record);
  (void)iris::store::ParseStoredCalibration(text);
  return 0;
}
