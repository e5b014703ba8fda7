// iris.v1.CameraService: cameras, controls and frames.
#pragma once

#include <memory>
#include <optional>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"
#include "iris/server/server.h"
#include "iris/v1/camera.grpc.pb.h"

namespace iris::service {

// Private to CameraServiceImpl: frame options (frame_encoding.h) and the
// streams of each camera (frame_streams.h).
struct FrameSpec;
class FrameSubscription;
class FrameStreams;
class StreamWatchdog;

struct CameraServiceOptions {
  // GrabFrame and StreamFrames calls open at once on one camera; more are
  // RESOURCE_EXHAUSTED. Each costs a thread and at most a few frames.
  int max_streams_per_camera = 32;
  // GrabFrame and StreamFrames calls one client (one connection,
  // grpc::ServerContext::peer()) has open at once on one camera; more are
  // RESOURCE_EXHAUSTED. GrabFrame counts here only, not against
  // max_streams_per_camera, so it keeps working while streams fill a camera.
  int max_streams_per_client = 4;
  // A stream whose client takes no frame for this long (its Write blocked on
  // a full receive window) is ended; zero or less: never.
  absl::Duration stream_idle_timeout = absl::Seconds(30);
  // Frames each stream may hold while its client is busy: 1 keeps only the
  // newest (least latency); more ride out short stalls (at most 64).
  int stream_queue_frames = 1;
  // Times GrabFrame's timeout and the idle timeout; null is MonotonicClock().
  std::shared_ptr<drivers::Clock> clock;
};

class CameraServiceImpl final : public v1::CameraService::Service {
 public:
  explicit CameraServiceImpl(ServiceContext context, CameraServiceOptions options = {});
  ~CameraServiceImpl() override;

  grpc::Status ListCameras(grpc::ServerContext* context, const v1::ListCamerasRequest* request,
                           v1::ListCamerasResponse* response) override;
  grpc::Status GetCamera(grpc::ServerContext* context, const v1::GetCameraRequest* request,
                         v1::CameraDescription* response) override;
  grpc::Status SetControl(grpc::ServerContext* context, const v1::SetControlRequest* request,
                          v1::Control* response) override;
  grpc::Status GrabFrame(grpc::ServerContext* context, const v1::GrabFrameRequest* request,
                         v1::Frame* response) override;
  grpc::Status StreamFrames(grpc::ServerContext* context, const v1::StreamFramesRequest* request,
                            grpc::ServerWriter<v1::Frame>* writer) override;

 private:
  void Describe(const ManagedCamera& camera, v1::Camera* out) const;
  std::optional<geometry::Camera> CalibrationOf(const ManagedCamera& camera) const;
  // The camera's frames as `spec` asks: NotFound, FailedPrecondition (no
  // calibration), ResourceExhausted (too many streams).
  absl::StatusOr<FrameSubscription> Subscribe(const ManagedCamera& camera, const FrameSpec& spec,
                                              std::string_view client, bool stream);
  // The message for one frame of `subscription`: a copy of the one its
  // EncodedFrames made for every stream asking the same.
  absl::Status ToMessage(const drivers::Frame& frame, const FrameSubscription& subscription,
                         v1::Frame* out) const;

  ServiceContext context_;
  const std::shared_ptr<drivers::Clock> clock_;
  std::unique_ptr<FrameStreams> streams_;
  std::unique_ptr<StreamWatchdog> watchdog_;
};

}  // namespace iris::service
