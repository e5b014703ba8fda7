#include "auth.h"

#include <fmt/format.h>
#include <grpc/grpc.h>
#include <grpc/grpc_security.h>
#include <openssl/crypto.h>

#include <string>
#include <string_view>

namespace iris::service {
namespace {

constexpr std::string_view kNoToken =
    "this irisd requires a token: send metadata 'authorization: Bearer <token>'";

std::string_view View(const grpc_slice& slice) {
  return {reinterpret_cast<const char*>(GRPC_SLICE_START_PTR(slice)), GRPC_SLICE_LENGTH(slice)};
}

// Probes and generic clients find the server without a token.
bool IsOpenMethod(std::string_view path) {
  return path.starts_with("/grpc.health.v1.Health/") ||
         path.starts_with("/grpc.reflection.v1alpha.ServerReflection/") ||
         path.starts_with("/grpc.reflection.v1.ServerReflection/");
}

// gRPC core's processor: runs on a call's headers, before its message is read.
void ProcessToken(void* state, grpc_auth_context* /*context*/, const grpc_metadata* md,
                  size_t num_md, grpc_process_auth_metadata_done_cb done, void* user_data) {
  const auto& auth = *static_cast<const TokenAuth*>(state);
  std::string_view path;
  const grpc_metadata* authorization = nullptr;
  for (size_t i = 0; i < num_md; ++i) {
    const std::string_view key = View(md[i].key);
    if (key == ":path") path = View(md[i].value);
    if (key == "authorization") authorization = &md[i];
  }
  if (!auth.enabled() || IsOpenMethod(path) ||
      (authorization != nullptr && auth.Accepts(View(authorization->value)))) {
    done(user_data, nullptr, 0, nullptr, 0, GRPC_STATUS_OK, nullptr);
    return;
  }
  const std::string message = authorization == nullptr ? std::string(kNoToken) : "wrong token";
  done(user_data, nullptr, 0, nullptr, 0, GRPC_STATUS_UNAUTHENTICATED, message.c_str());
}

class CoreServerCredentials final : public grpc::ServerCredentials {
 public:
  CoreServerCredentials(grpc_server_credentials* credentials, std::shared_ptr<const TokenAuth> auth)
      : credentials_(credentials), auth_(std::move(auth)) {
    // The processor's state is borrowed from auth_, which outlives every
    // server using these credentials: gRPC keeps them until the server goes,
    // and IrisServer keeps them (and so auth_) longer.
    grpc_server_credentials_set_auth_metadata_processor(
        credentials_, {&ProcessToken, [](void*) {}, const_cast<TokenAuth*>(auth_.get())});
  }
  ~CoreServerCredentials() override { grpc_server_credentials_release(credentials_); }

  void SetAuthMetadataProcessor(
      const std::shared_ptr<grpc::AuthMetadataProcessor>& /*processor*/) override {
    // Only TokenCheckingCredentials makes these, with their processor.
  }

 private:
  int AddPortToServer(const std::string& address, grpc_server* server) override {
    return grpc_server_add_http2_port(server, address.c_str(), credentials_);
  }

  grpc_server_credentials* const credentials_;
  const std::shared_ptr<const TokenAuth> auth_;
};

}  // namespace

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
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, std::string(kNoToken));
  }
  if (!auth.Accepts(std::string_view(it->second.data(), it->second.size()))) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "wrong token");
  }
  return grpc::Status::OK;
}

grpc::Status CheckCall(const TokenAuth& auth, const grpc::ServerContext& context,
                       const google::protobuf::Message& request, int64_t max_bytes) {
  if (grpc::Status s = CheckToken(auth, context); !s.ok()) return s;
  const int64_t bytes = int64_t(request.ByteSizeLong());
  if (bytes > max_bytes) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        fmt::format("{} request is {} bytes; this method takes at most {} ({} KiB)",
                    request.GetDescriptor()->name(), bytes, max_bytes, max_bytes >> 10));
  }
  return grpc::Status::OK;
}

std::shared_ptr<grpc::ServerCredentials> TokenCheckingCredentials(
    std::shared_ptr<const TokenAuth> auth, const std::string& tls_key_pem,
    const std::string& tls_cert_pem) {
  grpc_server_credentials* credentials = nullptr;
  if (!tls_key_pem.empty() && !tls_cert_pem.empty()) {
    grpc_ssl_pem_key_cert_pair pair{tls_key_pem.c_str(), tls_cert_pem.c_str()};
    credentials = grpc_ssl_server_credentials_create_ex(
        nullptr, &pair, 1, GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE, nullptr);
  } else {
    credentials = grpc_insecure_server_credentials_create();
  }
  return std::make_shared<CoreServerCredentials>(credentials, std::move(auth));
}

}  // namespace iris::service
