#include "errors.h"

#include <fmt/format.h>

#include <string>

namespace iris::drivers::aravis {
namespace {

bool Contains(std::string_view text, std::string_view part) {
  return text.find(part) != std::string_view::npos;
}

absl::StatusCode DeviceErrorCode(int code) {
  switch (code) {
    case ARV_DEVICE_ERROR_NOT_FOUND:
    case ARV_DEVICE_ERROR_FEATURE_NOT_FOUND:
    case ARV_DEVICE_ERROR_GENICAM_NOT_FOUND:
    case ARV_DEVICE_ERROR_NO_STREAM_CHANNEL:
      return absl::StatusCode::kNotFound;
    case ARV_DEVICE_ERROR_NOT_CONTROLLER:
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_BUSY:
    case ARV_DEVICE_ERROR_NOT_CONNECTED:
    case ARV_DEVICE_ERROR_TIMEOUT:
    case ARV_DEVICE_ERROR_TRANSFER_ERROR:
      return absl::StatusCode::kUnavailable;
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_ACCESS_DENIED:
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_WRITE_PROTECT:
      return absl::StatusCode::kPermissionDenied;
    case ARV_DEVICE_ERROR_WRONG_FEATURE:
    case ARV_DEVICE_ERROR_INVALID_PARAMETER:
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_INVALID_PARAMETER:
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_INVALID_ADDRESS:
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_BAD_ALIGNMENT:
      return absl::StatusCode::kInvalidArgument;
    case ARV_DEVICE_ERROR_PROTOCOL_ERROR_NOT_IMPLEMENTED:
      return absl::StatusCode::kUnimplemented;
    default:
      return absl::StatusCode::kInternal;
  }
}

absl::StatusCode GcErrorCode(int code) {
  switch (code) {
    case ARV_GC_ERROR_OUT_OF_RANGE:
      return absl::StatusCode::kOutOfRange;
    case ARV_GC_ERROR_NODE_NOT_FOUND:
    case ARV_GC_ERROR_PROPERTY_NOT_DEFINED:
      return absl::StatusCode::kNotFound;
    case ARV_GC_ERROR_ENUM_ENTRY_NOT_FOUND:
    case ARV_GC_ERROR_INVALID_LENGTH:
    case ARV_GC_ERROR_INVALID_SYNTAX:
    case ARV_GC_ERROR_SET_FROM_STRING_UNDEFINED:
      return absl::StatusCode::kInvalidArgument;
    case ARV_GC_ERROR_READ_ONLY:
      return absl::StatusCode::kFailedPrecondition;
    default:
      return absl::StatusCode::kInternal;
  }
}

}  // namespace

absl::Status StatusFromGError(const GError* error, std::string_view what) {
  if (error == nullptr) return absl::OkStatus();
  const std::string message = error->message != nullptr ? error->message : "unknown error";
  absl::StatusCode code = absl::StatusCode::kInternal;
  if (error->domain == ARV_DEVICE_ERROR) {
    code = DeviceErrorCode(error->code);
  } else if (error->domain == ARV_GC_ERROR) {
    code = GcErrorCode(error->code);
  }
  // libusb reports a device node without access rights this way; Aravis
  // passes the text on with a generic code.
  if (Contains(message, "LIBUSB_ERROR_ACCESS") || Contains(message, "ermission denied")) {
    return absl::PermissionDeniedError(fmt::format(
        "{}: {} (no access to the USB device: install Aravis's udev rules, aravis.rules, "
        "or run as a user in the group that owns it)",
        what, message));
  }
  if (Contains(message, "LIBUSB_ERROR_BUSY")) code = absl::StatusCode::kUnavailable;
  return absl::Status(code, fmt::format("{}: {}", what, message));
}

}  // namespace iris::drivers::aravis
