// iris.v1.CameraService: cameras, controls and frames.
#pragma once

#include "iris/v1/camera.grpc.pb.h"
#include "server.h"

namespace iris::service {

class CameraServiceImpl final : public v1::CameraService::Service {
 public:
  explicit CameraServiceImpl(ServiceContext context) : context_(context) {}

  grpc::Status ListCameras(grpc::ServerContext* context, const v1::ListCamerasRequest* request,
                           v1::ListCamerasResponse* response) override;
  grpc::Status GetCamera(grpc::ServerContext* context, const v1::GetCameraRequest* request,
                         v1::CameraDescription* response) override;
  grpc::Status SetControl(grpc::ServerContext* context, const v1::SetControlRequest* request,
                          v1::Control* response) override;

 private:
  void Describe(const ManagedCamera& camera, v1::Camera* out) const;

  ServiceContext context_;
};

}  // namespace iris::service
