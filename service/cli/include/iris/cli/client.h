// The client side of irisd (iris::client), shared by the `iris` subcommands
// that talk to it over gRPC and by the tests of the binaries: the connection
// flags, and a channel that sends the bearer token, speaks TLS when asked,
// and accepts frames larger than gRPC's 4 MiB default. AddClientOptions
// takes a CLI11 command: its caller links CLI11.
//
//   ClientOptions client;
//   AddClientOptions(cmd, &client);          // --server, --token-file, --tls-ca
//   ...
//   auto channel = MakeChannel(client);      // after parsing
//   if (!channel) return 2;                  // the reason is on stderr
//   auto stub = iris::v1::CameraService::NewStub(channel);
#pragma once

#include <grpcpp/channel.h>
#include <grpcpp/support/status.h>

#include <memory>
#include <string>

namespace CLI {
class App;
}

namespace iris::cli {

struct ClientOptions {
  std::string server = "127.0.0.1:50051";  // host:port of irisd
  // A file whose first line is the token irisd was started with; every call
  // then carries "authorization: Bearer <token>". Empty: no token.
  std::string token_file;
  // PEM CA certificate that signed irisd's certificate: the channel uses TLS
  // and checks the server against it. Empty: plaintext.
  std::string tls_ca_file;
};

// The receive limit of MakeChannel's channels: as irisd's send limit, so that
// whole frames up to 64 MiB (a 4K BGR frame is 25 MB) get through.
inline constexpr int kMaxMessageBytes = 64 << 20;
// The HTTP/2 receive window of each stream of MakeChannel's channels, fixed
// (no BDP probing): it holds a 1280x960 BGR frame whole.
inline constexpr int kStreamWindowBytes = 4 << 20;

// The environment variable that names the default irisd address.
inline constexpr char kServerEnvironmentVariable[] = "IRIS_SERVER";

// Adds --server, --token-file and --tls-ca to the subcommand `command`,
// filling `*options` once it is parsed. The same flags are accepted before
// the subcommand (`iris --server H:P cameras`); given in both places, the
// subcommand's win. $IRIS_SERVER, when set, replaces the default server.
void AddClientOptions(CLI::App* command, ClientOptions* options);

// A channel to `options.server`; connecting is lazy (the first call fails
// with UNAVAILABLE when nothing listens). nullptr when the token or CA file
// cannot be read, with the reason in `*error` when given, else on stderr.
std::shared_ptr<grpc::Channel> MakeChannel(const ClientOptions& options,
                                           std::string* error = nullptr);

// "UNAVAILABLE: failed to connect to all addresses ..." for messages to a person.
std::string DescribeStatus(const grpc::Status& status);

}  // namespace iris::cli
