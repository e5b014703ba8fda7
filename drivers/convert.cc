#include "iris/drivers/convert.h"

#include "absl/status/status.h"

namespace iris::drivers {
// Placeholder until the OpenCV conversions land.
absl::StatusOr<Frame> ToMono8(const Frame&, int) { return absl::UnimplementedError("ToMono8"); }
absl::StatusOr<Frame> ToBgr8(const Frame&, int) { return absl::UnimplementedError("ToBgr8"); }
absl::StatusOr<Frame> EncodeAs(const Frame&, PixelFormat, int) {
  return absl::UnimplementedError("EncodeAs");
}
}  // namespace iris::drivers
