// The gRPC side of TokenAuth (server.h): every handler calls CheckToken first.
#pragma once

#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

#include "iris/server/server.h"

namespace iris::service {

// OK when `auth` needs no token or the call carries the right one, else
// UNAUTHENTICATED saying what to send.
grpc::Status CheckToken(const TokenAuth& auth, const grpc::ServerContext& context);

}  // namespace iris::service
