// Bearer-token authentication: when irisd has a token, every call must carry
// the metadata "authorization: Bearer <token>" or gets UNAUTHENTICATED.
// Health checks and reflection stay open so that probes and generic clients
// can find the server.
#pragma once

#include <grpcpp/server_context.h>

#include <string>

namespace iris::service {

class TokenAuth {
 public:
  explicit TokenAuth(std::string token) : token_(std::move(token)) {}

  bool enabled() const { return !token_.empty(); }
  grpc::Status Check(const grpc::ServerContext& context) const;

 private:
  std::string token_;
};

}  // namespace iris::service
