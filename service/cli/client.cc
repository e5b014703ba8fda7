#include "iris/cli/client.h"

#include <fmt/format.h>
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>
#include <grpcpp/support/client_interceptor.h>

#include <CLI/CLI.hpp>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <vector>

namespace iris::cli {
namespace {

// Adds the bearer token to every call. An interceptor rather than call
// credentials: gRPC sends call credentials over TLS only, and irisd also
// accepts tokens in plaintext on a trusted network.
class TokenInterceptor : public grpc::experimental::Interceptor {
 public:
  TokenInterceptor(grpc::experimental::ClientRpcInfo* /*info*/, const std::string* header)
      : header_(header) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->insert({"authorization", *header_});
    }
    methods->Proceed();
  }

 private:
  const std::string* header_;
};

class TokenInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(std::string token) : header_("Bearer " + std::move(token)) {}

  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo* info) override {
    return new TokenInterceptor(info, &header_);
  }

 private:
  const std::string header_;  // the channel owns the factory, which outlives its calls
};

bool ReadFile(const std::string& path, std::string* text) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream content;
  content << in.rdbuf();
  *text = content.str();
  return bool(in) || in.eof();
}

}  // namespace

void AddClientOptions(CLI::App* command, ClientOptions* options) {
  if (const char* server = std::getenv(kServerEnvironmentVariable);
      server != nullptr && *server != '\0') {
    options->server = server;
  }
  const std::string server_help = fmt::format("irisd address, host:port (default: ${}, else {})",
                                              kServerEnvironmentVariable, options->server);
  struct Flag {
    const char* name;
    std::string help;
    std::string* value;
  };
  const std::vector<Flag> flags = {
      {"--server", server_help, &options->server},
      {"--token-file", "File holding the bearer token irisd requires", &options->token_file},
      {"--tls-ca", "PEM CA certificate of irisd's TLS certificate (enables TLS)",
       &options->tls_ca_file},
  };
  // The same flags before the subcommand (`iris --server H:P cameras`, as
  // git and kubectl take them): registered once on the parent, they count
  // where the subcommand's own are not given.
  CLI::App* parent = command->get_parent();
  for (const Flag& flag : flags) {
    command->add_option(flag.name, *flag.value, flag.help);
    if (parent != nullptr && parent->get_option_no_throw(flag.name) == nullptr) {
      parent->add_option(flag.name)
          ->description(flag.help + " (also accepted after the subcommand)")
          ->type_name("TEXT");
    }
  }
  command->parse_complete_callback([command, parent, flags] {
    for (const Flag& flag : flags) {
      if (command->get_option(flag.name)->count() > 0) {
        *flag.value = command->get_option(flag.name)->as<std::string>();
      } else if (parent != nullptr && parent->get_option(flag.name)->count() > 0) {
        *flag.value = parent->get_option(flag.name)->as<std::string>();
      }
    }
  });
}

std::shared_ptr<grpc::Channel> MakeChannel(const ClientOptions& options, std::string* error) {
  auto fail = [error](std::string message) -> std::shared_ptr<grpc::Channel> {
    if (error != nullptr) {
      *error = std::move(message);
    } else {
      std::cerr << "iris: " << message << "\n";
    }
    return nullptr;
  };

  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls_ca_file.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    if (!ReadFile(options.tls_ca_file, &ssl.pem_root_certs) || ssl.pem_root_certs.empty()) {
      return fail(fmt::format("cannot read the CA certificate {} (--tls-ca)", options.tls_ca_file));
    }
    credentials = grpc::SslCredentials(ssl);
  }

  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  if (!options.token_file.empty()) {
    std::string text;
    if (!ReadFile(options.token_file, &text)) {
      return fail(fmt::format("cannot read the token file {} (--token-file)", options.token_file));
    }
    std::string token = text.substr(0, text.find('\n'));
    while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) {
      token.pop_back();
    }
    if (token.empty()) {
      return fail(fmt::format("the token file {} is empty (--token-file)", options.token_file));
    }
    interceptors.push_back(std::make_unique<TokenInterceptorFactory>(std::move(token)));
  }

  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(kMaxMessageBytes);
  arguments.SetMaxSendMessageSize(kMaxMessageBytes);
  // A fixed receive window that holds a whole frame (a 1280x960 BGR frame
  // is 3.7 MB): with gRPC's default, grown from each connection's estimate,
  // a stream whose window stays small waits a round trip per 64 KB and gets
  // a fraction of the rate of the others (streaming_bench, BM_ServeUnderLoad).
  arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, kStreamWindowBytes);
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      options.server, credentials, arguments, std::move(interceptors));
}

std::string DescribeStatus(const grpc::Status& status) {
  static constexpr const char* kNames[] = {"OK",
                                           "CANCELLED",
                                           "UNKNOWN",
                                           "INVALID_ARGUMENT",
                                           "DEADLINE_EXCEEDED",
                                           "NOT_FOUND",
                                           "ALREADY_EXISTS",
                                           "PERMISSION_DENIED",
                                           "RESOURCE_EXHAUSTED",
                                           "FAILED_PRECONDITION",
                                           "ABORTED",
                                           "OUT_OF_RANGE",
                                           "UNIMPLEMENTED",
                                           "INTERNAL",
                                           "UNAVAILABLE",
                                           "DATA_LOSS",
                                           "UNAUTHENTICATED"};
  const int code = int(status.error_code());
  const std::string name =
      code >= 0 && code < int(std::size(kNames)) ? kNames[code] : fmt::format("code {}", code);
  return fmt::format("{}: {}", name, status.error_message());
}

}  // namespace iris::cli
