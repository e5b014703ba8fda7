// GError (Aravis, GenICam) to absl::Status. Private to drivers/aravis/.
#pragma once

#include <string_view>

#include "absl/status/status.h"
#include "glib_handles.h"

namespace iris::drivers::aravis {

// `what` says what was being done ("setting ExposureTime = 5 on camera X");
// the code follows the error: NotFound for a device or feature that is not
// there, Unavailable for a camera held by another application or one that
// stopped answering, PermissionDenied for a USB device without access,
// OutOfRange for a value outside a feature's range, InvalidArgument for a
// bad value, Internal otherwise.
absl::Status StatusFromGError(const GError* error, std::string_view what);

}  // namespace iris::drivers::aravis
