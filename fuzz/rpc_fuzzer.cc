// Every RPC of irisd's three services, in process: the first byte picks the
// method, the rest are the request's bytes as a client would send them
// (parsed by gRPC and protobuf on the server side, as over the network),
// handled by the real service implementations on a simulated camera.
//
// Session methods need a live session id, which random bytes never spell:
// with bit 0 of the second byte set, the fuzzer first creates a session (on
// the camera or for images, by bit 1) and appends its session_id (field 1
// of every session request; protobuf keeps the last) to the request bytes.
// Every session made is closed before the next input, so inputs do not
// depend on one another.
#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/codegen/client_unary_call.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "iris/backends/backends.h"
#include "iris/server/calibration_service.h"
#include "iris/server/camera_manager.h"
#include "iris/server/camera_service.h"
#include "iris/server/current_calibration.h"
#include "iris/server/intrinsics_service.h"
#include "iris/server/server.h"
#include "iris/v1/calibration.pb.h"

namespace {

using grpc::internal::RpcMethod;

struct Method {
  const char* name;
  RpcMethod::RpcType type;
  bool takes_session;
};

constexpr Method kMethods[] = {
    {"/iris.v1.CameraService/ListCameras", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.CameraService/GetCamera", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.CameraService/SetControl", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.CameraService/GrabFrame", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.CameraService/StreamFrames", RpcMethod::SERVER_STREAMING, false},
    {"/iris.v1.CalibrationService/CreateSession", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.CalibrationService/WatchSession", RpcMethod::SERVER_STREAMING, true},
    {"/iris.v1.CalibrationService/Capture", RpcMethod::NORMAL_RPC, true},
    {"/iris.v1.CalibrationService/AddImage", RpcMethod::NORMAL_RPC, true},
    {"/iris.v1.CalibrationService/Solve", RpcMethod::NORMAL_RPC, true},
    {"/iris.v1.CalibrationService/Commit", RpcMethod::NORMAL_RPC, true},
    {"/iris.v1.CalibrationService/CloseSession", RpcMethod::NORMAL_RPC, true},
    {"/iris.v1.IntrinsicsService/GetCalibration", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.IntrinsicsService/ListHistory", RpcMethod::NORMAL_RPC, false},
    {"/iris.v1.IntrinsicsService/ExportCalibration", RpcMethod::NORMAL_RPC, false},
};
constexpr size_t kNumMethods = sizeof(kMethods) / sizeof(kMethods[0]);
constexpr size_t kCreateSession = 5;
constexpr size_t kCloseSession = 11;

// irisd as irisd_main.cc puts it together, with one small, still simulated
// camera and a store in a temporary folder, served on an in-process channel.
struct InProcessIrisd {
  std::unique_ptr<iris::service::CameraManager> cameras;
  std::unique_ptr<iris::store::CalibrationStore> store;
  iris::service::TokenAuth auth{""};
  std::vector<std::unique_ptr<grpc::Service>> services;
  std::unique_ptr<grpc::Server> server;
  std::shared_ptr<grpc::Channel> channel;

  InProcessIrisd() {
    auto opened = iris::service::CameraManager::Create(
        iris::backends::AllBackends(),
        {.uris = {"sim:checkerboard?width=160&height=120&fx=110&fy=110&fps=60&noise=0&"
                  "shot_noise=0&hold=1000000"}});
    if (!opened.ok()) std::abort();
    cameras = *std::move(opened);
    const std::string folder =
        (std::filesystem::temp_directory_path() / "iris_rpc_fuzzer_store").string();
    auto calibrations = iris::store::CalibrationStore::Open(folder);
    if (!calibrations.ok()) std::abort();
    store = *std::move(calibrations);
    iris::service::ServiceContext context{cameras.get(), &auth};
    context.store = store.get();
    context.current_calibration = [s = store.get()](const iris::service::ManagedCamera& camera) {
      return iris::service::CurrentCalibration(*s, camera);
    };
    services.push_back(std::make_unique<iris::service::CameraServiceImpl>(context));
    services.push_back(std::make_unique<iris::service::CalibrationServiceImpl>(
        context,
        iris::service::CalibrationServiceOptions{.first_frame_timeout = absl::Seconds(2)}));
    services.push_back(std::make_unique<iris::service::IntrinsicsServiceImpl>(context));
    grpc::ServerBuilder builder;
    builder.SetMaxReceiveMessageSize(64 << 20);
    for (auto& service : services) builder.RegisterService(service.get());
    server = builder.BuildAndStart();
    if (server == nullptr) std::abort();
    grpc::ChannelArguments arguments;
    arguments.SetMaxReceiveMessageSize(64 << 20);
    channel = server->InProcessChannel(arguments);
  }
};

InProcessIrisd& Irisd() {
  static InProcessIrisd* irisd = new InProcessIrisd();  // lives until exit
  return *irisd;
}

grpc::ByteBuffer Bytes(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

std::string ToString(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  if (!buffer.Dump(&slices).ok()) return "";
  std::string out;
  for (const grpc::Slice& slice : slices) {
    out.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  return out;
}

void SetDeadline(grpc::ClientContext* context) {
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
}

// One call; the first response's bytes (empty when none came).
std::string Call(const Method& method, const std::string& request) {
  grpc::ClientContext context;
  SetDeadline(&context);
  const RpcMethod rpc(method.name, method.type);
  if (method.type == RpcMethod::NORMAL_RPC) {
    grpc::ByteBuffer response;
    const grpc::Status status =
        grpc::internal::BlockingUnaryCall<grpc::ByteBuffer, grpc::ByteBuffer>(
            Irisd().channel.get(), rpc, &context, Bytes(request), &response);
    return status.ok() ? ToString(response) : "";
  }
  std::unique_ptr<grpc::ClientReader<grpc::ByteBuffer>> reader(
      grpc::internal::ClientReaderFactory<grpc::ByteBuffer>::Create(Irisd().channel.get(), rpc,
                                                                    &context, Bytes(request)));
  grpc::ByteBuffer response;
  std::string first;
  if (reader->Read(&response)) {
    first = ToString(response);
    context.TryCancel();  // one message is enough; streams go on
  }
  (void)reader->Finish();
  return first;
}

// The id of a session made by CreateSession's response `bytes`; "" if none.
std::string SessionIdOf(const std::string& bytes) {
  iris::v1::Session session;
  if (bytes.empty() || !session.ParseFromString(bytes)) return "";
  return session.session_id();
}

void CloseSession(const std::string& id) {
  iris::v1::CloseSessionRequest request;
  request.set_session_id(id);
  (void)Call(kMethods[kCloseSession], request.SerializeAsString());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  const size_t index = data[0] % kNumMethods;
  const Method& method = kMethods[index];
  const uint8_t flags = data[1];
  std::string request(reinterpret_cast<const char*>(data + 2), size - 2);
  std::vector<std::string> sessions;
  if (method.takes_session && (flags & 1)) {
    iris::v1::CreateSessionRequest create;
    if (flags & 2) create.set_camera_id("cam0");
    iris::v1::Checkerboard* board = create.mutable_target()->mutable_checkerboard();
    board->set_cols(9);
    board->set_rows(6);
    board->set_row_spacing_m(0.01);
    board->set_col_spacing_m(0.01);
    create.set_auto_capture(false);
    const std::string id = SessionIdOf(Call(kMethods[kCreateSession], create.SerializeAsString()));
    if (id.empty()) std::abort();  // a valid request on an idle server
    sessions.push_back(id);
    iris::v1::CloseSessionRequest with_id;  // field 1, as in every session request
    with_id.set_session_id(id);
    request += with_id.SerializeAsString();
  }
  const std::string response = Call(method, request);
  if (index == kCreateSession) {
    if (std::string id = SessionIdOf(response); !id.empty()) sessions.push_back(id);
  }
  for (const std::string& id : sessions) CloseSession(id);
  return 0;
}
