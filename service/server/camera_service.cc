#include "camera_service.h"

#include "proto_convert.h"
#include "status.h"

namespace iris::service {

void CameraServiceImpl::Describe(const ManagedCamera& camera, v1::Camera* out) const {
  out->set_id(camera.id);
  out->set_uri(camera.uri);
  out->set_backend(camera.info.backend);
  out->set_model(camera.info.model);
  out->set_serial(camera.info.serial);
  for (const auto& format : camera.info.formats) *out->add_formats() = ToProto(format);
  const drivers::GrabberStats stats = camera.grabber->Stats();
  out->set_connected(stats.connected);
}

grpc::Status CameraServiceImpl::ListCameras(grpc::ServerContext* context,
                                            const v1::ListCamerasRequest* /*request*/,
                                            v1::ListCamerasResponse* response) {
  if (auto s = context_.auth->Check(*context); !s.ok()) return s;
  for (const auto& camera : context_.cameras->cameras()) Describe(*camera, response->add_cameras());
  return grpc::Status::OK;
}

grpc::Status CameraServiceImpl::GetCamera(grpc::ServerContext* context,
                                          const v1::GetCameraRequest* request,
                                          v1::CameraDescription* response) {
  if (auto s = context_.auth->Check(*context); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  Describe(**camera, response->mutable_camera());
  const drivers::Grabber& grabber = *(*camera)->grabber;
  for (const auto& control : grabber.Controls()) {
    auto value = grabber.GetControl(control.name);
    *response->add_controls() = ToProto(control, value.ok() ? *value : control.default_value);
  }
  const drivers::GrabberStats stats = grabber.Stats();
  auto* out = response->mutable_statistics();
  out->set_frames_grabbed(stats.frames_grabbed);
  out->set_frames_missed(stats.frames_missed);
  out->set_reconnects(stats.reconnects);
  out->set_fps(stats.fps);
  out->set_subscribers(int(grabber.SubscriberCount()));
  return grpc::Status::OK;
}

grpc::Status CameraServiceImpl::SetControl(grpc::ServerContext* context,
                                           const v1::SetControlRequest* request,
                                           v1::Control* response) {
  if (auto s = context_.auth->Check(*context); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  drivers::Grabber& grabber = *(*camera)->grabber;
  if (auto s = grabber.SetControl(request->name(), request->value()); !s.ok()) {
    return ToGrpcStatus(s);
  }
  for (const auto& control : grabber.Controls()) {
    if (control.name != request->name()) continue;
    auto value = grabber.GetControl(control.name);
    *response = ToProto(control, value.ok() ? *value : request->value());
  }
  return grpc::Status::OK;
}

}  // namespace iris::service
