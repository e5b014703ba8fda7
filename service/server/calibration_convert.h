// Conversions between the calibration types (calib, session, store) and the
// iris.v1 calibration messages.
#pragma once

#include "absl/status/statusor.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/export.h"
#include "iris/geometry/target.h"
#include "iris/session/calibration_session.h"
#include "iris/store/calibration_store.h"
#include "iris/v1/calibration.pb.h"

namespace iris::service {

// InvalidArgument saying what is wrong: no board, sizes or spacings out of
// range, a target_yaml that does not parse.
absl::StatusOr<geometry::TargetSpec> TargetFromProto(const v1::TargetSpec& target);
// InvalidArgument for an unknown model or a fixed_distortion index it lacks.
absl::StatusOr<calib::CalibrationOptions> OptionsFromProto(const v1::CalibrationOptions& options);

v1::ViewEvent ToProto(const session::ViewEvent& event);
v1::SessionProgress ToProto(const session::SessionProgress& progress);

// A calibration message from a record: K, D, R, P, std, region. `serial`
// and the store fields (version, created_unix_ns, camera_id) are left to the
// caller.
v1::Calibration CalibrationToProto(const calib::CalibrationRecord& record,
                                   const std::vector<Eigen::Vector2d>& supported_region,
                                   double supported_fraction);
v1::Calibration ToProto(const store::StoredCalibration& stored);
v1::CalibrationResult ToProto(const session::SolveOutput& solved, const std::string& serial,
                              const std::string& camera_id);

}  // namespace iris::service
