// The one place where absl::Status becomes grpc::Status: the canonical codes
// are the same, so the code is kept and the message passed on, cut to a size
// that fits gRPC's metadata limit whatever input it echoes.
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <string_view>

#include "absl/status/status.h"

namespace iris::service {

// Camera and session ids are short names; a longer one is INVALID_ARGUMENT
// before it is looked up, compared or echoed.
inline constexpr size_t kMaxIdBytes = 256;
// A status message travels as a header (grpc-message), and the client's
// default limit on all headers is 8 KiB.
inline constexpr size_t kMaxStatusMessageBytes = 2048;

// `input` as an error message quotes it: whole when short, else its first 64
// bytes, "...", and its length.
std::string Echo(std::string_view input);

// InvalidArgument naming `what` ("camera id") when `id` is longer than
// kMaxIdBytes.
absl::Status CheckIdLength(std::string_view what, std::string_view id);

// `message` cut to kMaxStatusMessageBytes, saying how much was cut.
std::string CapStatusMessage(std::string_view message);

inline grpc::Status GrpcError(grpc::StatusCode code, std::string_view message) {
  return grpc::Status(code, CapStatusMessage(message));
}

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  // Debian's Abseil has a string_view of its own.
  const std::string_view message(status.message().data(), status.message().size());
  return GrpcError(static_cast<grpc::StatusCode>(status.code()), message);
}

}  // namespace iris::service
