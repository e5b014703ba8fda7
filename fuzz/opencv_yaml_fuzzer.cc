// OpenCV calibration YAML (ours, or OpenCV's sample's) into
// calib::ParseOpenCvYaml.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "iris/calib/export.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto record = iris::calib::ParseOpenCvYaml(text);
  if (record.ok()) (void)iris::calib::ToOpenCvYaml(*record);
  return 0;
}
