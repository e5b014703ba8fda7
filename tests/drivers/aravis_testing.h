// Helpers shared by the aravis_* tests.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "iris/drivers/aravis/aravis_backend.h"

namespace iris::drivers::aravis::testing {

// Opens `uri`, retrying for a while when the camera is in use: any process
// on the host that lists cameras (`iris list`, another test) opens every
// GigE Vision camera it discovers for a moment, the fake included.
inline absl::StatusOr<std::unique_ptr<FrameSource>> OpenWithRetry(
    const std::string& uri, absl::Duration patience = absl::Seconds(8)) {
  const absl::Time deadline = absl::Now() + patience;
  while (true) {
    absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenAravisCamera(uri);
    if (source.ok() || source.status().code() != absl::StatusCode::kUnavailable ||
        absl::Now() >= deadline) {
      return source;
    }
    absl::SleepFor(absl::Milliseconds(200));
  }
}

}  // namespace iris::drivers::aravis::testing
