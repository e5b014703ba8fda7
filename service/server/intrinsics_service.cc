#include "iris/server/intrinsics_service.h"

#include <fmt/format.h>

#include "auth.h"
#include "calibration_convert.h"
#include "iris/calib/export.h"
#include "iris/server/current_calibration.h"
#include "status.h"

namespace iris::service {

absl::StatusOr<store::CalibrationKey> IntrinsicsServiceImpl::KeyOf(const std::string& camera_id,
                                                                   const std::string& serial,
                                                                   int width, int height) const {
  if (context_.store == nullptr) return absl::NotFoundError("this irisd has no store");
  if (width < 0 || height < 0) {
    return absl::InvalidArgumentError(
        fmt::format("image size {}x{}: expected positive sizes", width, height));
  }
  if (!camera_id.empty()) {
    absl::StatusOr<ManagedCamera*> camera = context_.cameras->Find(camera_id);
    if (!camera.ok()) return camera.status();
    return KeyForCamera(*context_.store, **camera, width, height);
  }
  if (serial.empty() || width == 0 || height == 0) {
    return absl::InvalidArgumentError(
        fmt::format("name a camera_id, or a serial with width and height (got serial '{}', {}x{})",
                    Echo(serial), width, height));
  }
  if (serial.size() > store::kMaxSerialBytes) {
    return absl::InvalidArgumentError(
        fmt::format("serial '{}' is {} bytes long; serials are at most {}", Echo(serial),
                    serial.size(), store::kMaxSerialBytes));
  }
  return store::CalibrationKey{serial, width, height};
}

absl::StatusOr<store::StoredCalibration> IntrinsicsServiceImpl::Lookup(
    const v1::GetCalibrationRequest& request) const {
  absl::StatusOr<store::CalibrationKey> key =
      KeyOf(request.camera_id(), request.serial(), request.width(), request.height());
  if (!key.ok()) return key.status();
  if (request.version() < 0) {
    return absl::InvalidArgumentError(
        fmt::format("version {}: expected 1, 2, ... or 0 for the newest", request.version()));
  }
  const std::vector<store::StoredCalibration> history = context_.store->History(*key);
  if (history.empty()) {
    return absl::NotFoundError(
        fmt::format("no calibration is stored for {}", store::KeyName(*key)));
  }
  if (request.version() == 0) return history.back();
  for (const store::StoredCalibration& stored : history) {
    if (stored.version == request.version()) return stored;
  }
  return absl::NotFoundError(fmt::format("{} has versions {}..{}, not {}", store::KeyName(*key),
                                         history.front().version, history.back().version,
                                         request.version()));
}

grpc::Status IntrinsicsServiceImpl::GetCalibration(grpc::ServerContext* context,
                                                   const v1::GetCalibrationRequest* request,
                                                   v1::Calibration* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<store::StoredCalibration> stored = Lookup(*request);
  if (!stored.ok()) return ToGrpcStatus(stored.status());
  *response = ToProto(*stored);
  return grpc::Status::OK;
}

grpc::Status IntrinsicsServiceImpl::ListHistory(grpc::ServerContext* context,
                                                const v1::ListHistoryRequest* request,
                                                v1::ListHistoryResponse* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<store::CalibrationKey> key =
      KeyOf(request->camera_id(), request->serial(), request->width(), request->height());
  if (!key.ok()) return ToGrpcStatus(key.status());
  const std::vector<store::StoredCalibration> history = context_.store->History(*key);
  if (history.empty()) {
    return GrpcError(grpc::StatusCode::NOT_FOUND,
                     fmt::format("no calibration is stored for {}", store::KeyName(*key)));
  }
  for (const store::StoredCalibration& stored : history) {
    *response->add_calibrations() = ToProto(stored);
  }
  return grpc::Status::OK;
}

grpc::Status IntrinsicsServiceImpl::ExportCalibration(grpc::ServerContext* context,
                                                      const v1::ExportCalibrationRequest* request,
                                                      v1::ExportCalibrationResponse* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<store::StoredCalibration> stored = Lookup(request->which());
  if (!stored.ok()) return ToGrpcStatus(stored.status());
  switch (request->format()) {
    case v1::EXPORT_FORMAT_OPENCV_YAML:
      response->set_text(calib::ToOpenCvYaml(stored->record));
      response->set_file_name("calib.yaml");
      break;
    case v1::EXPORT_FORMAT_ROS_YAML:
      response->set_text(calib::ToRosYaml(stored->record));
      response->set_file_name("camera_info.yaml");
      break;
    case v1::EXPORT_FORMAT_UNSPECIFIED:
    case v1::EXPORT_FORMAT_JSON:
      response->set_text(stored->json_text);
      response->set_file_name("calibration.json");
      break;
    default:
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          fmt::format("unknown export format {}", int(request->format())));
  }
  return grpc::Status::OK;
}

}  // namespace iris::service
