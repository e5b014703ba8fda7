// iris.v1.IntrinsicsService: the stored calibrations, by camera or by
// serial and resolution, with history and exports for other tools.
#pragma once

#include "iris/server/server.h"
#include "iris/v1/calibration.grpc.pb.h"

namespace iris::service {

class IntrinsicsServiceImpl final : public v1::IntrinsicsService::Service {
 public:
  explicit IntrinsicsServiceImpl(ServiceContext context) : context_(context) {}

  grpc::Status GetCalibration(grpc::ServerContext* context,
                              const v1::GetCalibrationRequest* request,
                              v1::Calibration* response) override;
  grpc::Status ListHistory(grpc::ServerContext* context, const v1::ListHistoryRequest* request,
                           v1::ListHistoryResponse* response) override;
  grpc::Status ExportCalibration(grpc::ServerContext* context,
                                 const v1::ExportCalibrationRequest* request,
                                 v1::ExportCalibrationResponse* response) override;

 private:
  // The stored calibration a request names (version 0: the newest).
  absl::StatusOr<store::StoredCalibration> Lookup(const v1::GetCalibrationRequest& request) const;
  absl::StatusOr<store::CalibrationKey> KeyOf(const std::string& camera_id,
                                              const std::string& serial, int width,
                                              int height) const;

  const ServiceContext context_;
};

}  // namespace iris::service
