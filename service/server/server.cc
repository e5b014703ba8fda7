#include "iris/server/server.h"

#include <fmt/format.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
// grpc::Service, which the services' generated headers bring to every other
// file; gRPC names this header for it (its impl/codegen twin is private).
#include <grpcpp/impl/service_type.h>

#include <fstream>
#include <sstream>

#include "auth.h"
#include "metrics.h"

namespace iris::service {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(fmt::format("cannot read {}", path));
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

absl::StatusOr<std::unique_ptr<IrisServer>> IrisServer::Start(
    const ServerOptions& options, std::vector<std::unique_ptr<grpc::Service>> services) {
  std::string cert, key;
  if (!options.tls_cert_file.empty() || !options.tls_key_file.empty()) {
    if (options.tls_cert_file.empty() || options.tls_key_file.empty()) {
      return absl::InvalidArgumentError("TLS needs both a certificate and a key file");
    }
    absl::StatusOr<std::string> cert_text = ReadFile(options.tls_cert_file);
    if (!cert_text.ok()) return cert_text.status();
    absl::StatusOr<std::string> key_text = ReadFile(options.tls_key_file);
    if (!key_text.ok()) return key_text.status();
    cert = *std::move(cert_text);
    key = *std::move(key_text);
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  auto server = std::unique_ptr<IrisServer>(new IrisServer);
  server->services_ = std::move(services);
  server->shutdown_ = options.shutdown;
  // The token is checked by gRPC core on each call's headers, before the
  // request is read (auth.h): without it a client could make irisd take in
  // a whole message of the receive limit per call before being refused.
  server->auth_ = std::make_shared<const TokenAuth>(options.token);
  server->credentials_ = TokenCheckingCredentials(server->auth_, key, cert);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, server->credentials_, &server->port_);
  // gRPC 1.51 has one receive limit for every method of a server (its
  // per-method limits are a client's service config), so the limit is
  // AddImage's and each handler refuses larger requests than its method
  // takes (auth.h, CheckCall).
  builder.SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  // A client that vanished without closing its connection (a laptop asleep,
  // a network gone) is found by keepalive pings, and its calls end: then its
  // session's lease runs and its streams are freed.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 20'000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10'000);
  for (auto& service : server->services_) builder.RegisterService(service.get());
  if (options.metrics != nullptr) {
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> factories;
    factories.push_back(options.metrics->MakeInterceptorFactory());
    builder.experimental().SetInterceptorCreators(std::move(factories));
  }
  server->server_ = builder.BuildAndStart();
  if (!server->server_ || server->port_ == 0) {
    return absl::UnavailableError(fmt::format(
        "cannot listen on {} (address in use, or not an address of this host)", options.listen));
  }
  server->server_->GetHealthCheckService()->SetServingStatus(true);
  return server;
}

IrisServer::~IrisServer() { Shutdown(absl::ZeroDuration()); }

void IrisServer::Wait() {
  if (server_) server_->Wait();
}

void IrisServer::Shutdown(absl::Duration grace) {
  if (!server_ || shut_down_) return;
  shut_down_ = true;
  if (shutdown_ != nullptr) shutdown_->Raise();
  server_->GetHealthCheckService()->SetServingStatus(false);
  server_->Shutdown(std::chrono::system_clock::now() + absl::ToChronoNanoseconds(grace));
}

}  // namespace iris::service
