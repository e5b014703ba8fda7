// The gRPC side of TokenAuth (server.h): gRPC core checks each call's token
// when its headers arrive, before its request message is read
// (TokenCheckingCredentials); every handler also calls CheckCall first.
#pragma once

#include <google/protobuf/message.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

#include <cstdint>
#include <memory>
#include <string>

#include "iris/server/server.h"

namespace iris::service {

// What a request message may weigh, but AddImage's (its image's limit plus
// this). A request of another method over it is RESOURCE_EXHAUSTED.
inline constexpr int64_t kMaxSmallRequestBytes = 64 << 10;

// OK when `auth` needs no token or the call carries the right one, else
// UNAUTHENTICATED saying what to send.
grpc::Status CheckToken(const TokenAuth& auth, const grpc::ServerContext& context);

// CheckToken, then RESOURCE_EXHAUSTED, naming the method, the size and the
// limit, for a request over `max_bytes`.
grpc::Status CheckCall(const TokenAuth& auth, const grpc::ServerContext& context,
                       const google::protobuf::Message& request,
                       int64_t max_bytes = kMaxSmallRequestBytes);

// Server credentials, TLS with `tls_key_pem` and `tls_cert_pem` (both given)
// or plaintext, under which gRPC core runs `auth` on each call's headers
// before it reads the request: a call without the right token ends with
// UNAUTHENTICATED having cost its headers only. Health checks and reflection
// need no token.
//
// WARNING: gRPC 1.51's C++ InsecureServerCredentials() aborts in
// SetAuthMetadataProcessor, so these wrap gRPC core's credentials (which
// take a processor for plaintext too) in a grpc::ServerCredentials of our
// own; ServerBuilder only calls AddPortToServer on it.
std::shared_ptr<grpc::ServerCredentials> TokenCheckingCredentials(
    std::shared_ptr<const TokenAuth> auth, const std::string& tls_key_pem,
    const std::string& tls_cert_pem);

}  // namespace iris::service
