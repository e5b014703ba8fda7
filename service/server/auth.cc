#include "auth.h"

#include <openssl/crypto.h>

#include <string>

namespace iris::service {

bool TokenAuth::Accepts(std::string_view authorization) const {
  const std::string expected = "Bearer " + token_;
  return authorization.size() == expected.size() &&
         CRYPTO_memcmp(authorization.data(), expected.data(), expected.size()) == 0;
}

grpc::Status CheckToken(const TokenAuth& auth, const grpc::ServerContext& context) {
  if (!auth.enabled()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return grpc::Status(
        grpc::StatusCode::UNAUTHENTICATED,
        "this irisd requires a token: send metadata 'authorization: Bearer <token>'");
  }
  if (!auth.Accepts(std::string_view(it->second.data(), it->second.size()))) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "wrong token");
  }
  return grpc::Status::OK;
}

}  // namespace iris::service
