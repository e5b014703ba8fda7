// Kalibr target.yaml text into geometry::ParseTargetYaml. Every outcome is
// a status; an exception or a sanitizer report is a bug.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "iris/geometry/target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto spec = iris::geometry::ParseTargetYaml(text);
  if (spec.ok()) {
    // What a parsed spec promises (CheckTargetSpec): its corners exist.
    const int corners = spec->NumCorners();
    if (corners > 0) (void)spec->CornerInBoard(corners - 1);
    (void)spec->PatternExtent();
  }
  return 0;
}
