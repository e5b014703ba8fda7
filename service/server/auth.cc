#include "auth.h"

#include <openssl/crypto.h>

namespace iris::service {

grpc::Status TokenAuth::Check(const grpc::ServerContext& context) const {
  if (!enabled()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return grpc::Status(
        grpc::StatusCode::UNAUTHENTICATED,
        "this irisd requires a token: send metadata 'authorization: Bearer <token>'");
  }
  const std::string expected = "Bearer " + token_;
  const std::string_view given(it->second.data(), it->second.size());
  // Constant-time comparison, so the token cannot be guessed byte by byte.
  if (given.size() != expected.size() ||
      CRYPTO_memcmp(given.data(), expected.data(), expected.size()) != 0) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "wrong token");
  }
  return grpc::Status::OK;
}

}  // namespace iris::service
