#include "calibration_convert.h"

#include <fmt/format.h>

#include <cmath>

namespace iris::service {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

v1::Coverage CoverageToProto(const calib::CoverageGrid& grid, const std::vector<double>& tilts) {
  v1::Coverage out;
  out.set_grid_cols(grid.cols);
  out.set_grid_rows(grid.rows);
  for (int count : grid.counts) out.add_cell_counts(count);
  out.set_image_fraction(grid.covered_fraction);
  for (double tilt : tilts) out.add_tilt_deg(tilt);
  return out;
}

}  // namespace

absl::StatusOr<geometry::TargetSpec> TargetFromProto(const v1::TargetSpec& target) {
  switch (target.board_case()) {
    case v1::TargetSpec::kCheckerboard: {
      const v1::Checkerboard& board = target.checkerboard();
      geometry::TargetSpec spec{geometry::CheckerboardSpec{
          board.cols(), board.rows(), board.row_spacing_m(), board.col_spacing_m()}};
      if (absl::Status valid = geometry::CheckTargetSpec(spec); !valid.ok()) return valid;
      return spec;
    }
    case v1::TargetSpec::kAprilgrid: {
      const v1::AprilGrid& grid = target.aprilgrid();
      const int border = grid.border_bits() == 0 ? 2 : grid.border_bits();
      geometry::TargetSpec spec{geometry::AprilGridSpec{
          grid.tag_cols(), grid.tag_rows(), grid.tag_size_m(), grid.tag_spacing(), border}};
      if (absl::Status valid = geometry::CheckTargetSpec(spec); !valid.ok()) return valid;
      return spec;
    }
    case v1::TargetSpec::kCharuco: {
      const v1::Charuco& board = target.charuco();
      geometry::CharucoSpec spec{.squares_x = board.squares_x(),
                                 .squares_y = board.squares_y(),
                                 .square_size_m = board.square_size_m(),
                                 .marker_size_m = board.marker_size_m(),
                                 .legacy_pattern = board.legacy_pattern()};
      if (!board.dictionary().empty()) spec.dictionary = board.dictionary();
      if (absl::Status valid = geometry::CheckCharucoSpec(spec); !valid.ok()) {
        return absl::InvalidArgumentError(std::string(valid.message()));
      }
      return geometry::TargetSpec{spec};
    }
    case v1::TargetSpec::kTargetYaml: {
      absl::StatusOr<geometry::TargetSpec> spec = geometry::ParseTargetYaml(target.target_yaml());
      if (!spec.ok()) {
        return absl::InvalidArgumentError(std::string(spec.status().message()));
      }
      return spec;
    }
    case v1::TargetSpec::BOARD_NOT_SET:
      break;
  }
  return absl::InvalidArgumentError(
      "the request has no target: set checkerboard, aprilgrid, charuco or target_yaml");
}

absl::StatusOr<calib::CalibrationOptions> OptionsFromProto(const v1::CalibrationOptions& options) {
  calib::CalibrationOptions out;
  if (!options.model().empty()) {
    absl::StatusOr<geometry::ModelId> model = geometry::ParseModelName(options.model());
    if (!model.ok()) return absl::InvalidArgumentError(std::string(model.status().message()));
    out.model = *model;
  }
  out.fix_aspect_ratio = options.fix_aspect_ratio();
  out.fix_principal_point = options.fix_principal_point();
  const int terms = geometry::NumParams(out.model) - 4;
  for (int index : options.fixed_distortion()) {
    if (index < 0 || index >= terms) {
      return absl::InvalidArgumentError(
          fmt::format("fixed_distortion index {}: {} has distortion terms 0..{}", index,
                      geometry::ModelName(out.model), terms - 1));
    }
    out.fixed_distortion.push_back(index);
  }
  return out;
}

v1::ViewEvent ToProto(const session::ViewEvent& event) {
  v1::ViewEvent out;
  out.set_accepted(event.accepted);
  out.set_name(event.name);
  out.set_reason(event.message);
  out.set_corners(event.corners);
  out.set_code(event.code);
  out.set_edge_blur_px(event.edge_blur_px);
  return out;
}

v1::SessionProgress ToProto(const session::SessionProgress& progress) {
  v1::SessionProgress out;
  switch (progress.state) {
    case session::SessionState::kCollecting:
      out.set_state(v1::SessionProgress::STATE_COLLECTING);
      break;
    case session::SessionState::kSolving:
      out.set_state(v1::SessionProgress::STATE_SOLVING);
      break;
    case session::SessionState::kSolved:
      out.set_state(v1::SessionProgress::STATE_SOLVED);
      break;
    case session::SessionState::kCommitted:
      out.set_state(v1::SessionProgress::STATE_COMMITTED);
      break;
    case session::SessionState::kClosed:
      out.set_state(v1::SessionProgress::STATE_CLOSED);
      break;
  }
  out.set_views_accepted(progress.views_accepted);
  out.set_views_rejected(progress.views_rejected);
  out.set_target_views(progress.target_views);
  out.set_enough_views(progress.enough_views);
  *out.mutable_coverage() = CoverageToProto(progress.coverage, progress.tilt_deg);
  if (progress.last_event) *out.mutable_last_event() = ToProto(*progress.last_event);
  for (const auto& [code, count] : progress.rejections) (*out.mutable_rejections())[code] = count;
  out.set_min_views(progress.min_views);
  out.set_frames_offered(int64_t(progress.frames_offered));
  out.set_revision(progress.revision);
  for (const auto& [code, count] : progress.rejections_since_view) {
    (*out.mutable_rejections_since_view())[code] = count;
  }
  out.set_seconds_without_view(progress.seconds_without_view);
  out.set_hint(progress.hint);
  return out;
}

v1::Calibration CalibrationToProto(const calib::CalibrationRecord& record,
                                   const std::vector<Eigen::Vector2d>& supported_region,
                                   double supported_fraction) {
  const geometry::Camera& camera = record.camera;
  const auto params = camera.Params();
  v1::Calibration out;
  out.set_width(camera.width);
  out.set_height(camera.height);
  out.set_distortion_model(std::string(calib::RosDistortionModel(camera.model)));
  out.set_model(std::string(geometry::ModelName(camera.model)));
  std::vector<double> d(params.begin() + 4, params.end());
  std::vector<double> std_dev = record.param_std;
  if (camera.model == geometry::ModelId::kPinhole) {
    d.assign(5, 0.0);  // plumb_bob with no distortion, as ROS writes it
    if (std_dev.size() == 4) std_dev.resize(9, 0.0);
  }
  for (double term : d) out.add_d(term);
  const double fx = params[0], fy = params[1], cx = params[2], cy = params[3];
  for (double value : {fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0}) out.add_k(value);
  for (double value : {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}) out.add_r(value);
  for (double value : {fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0}) out.add_p(value);
  for (double value : std_dev) out.add_std(value);
  out.set_rms_px(record.rms_px);
  for (const Eigen::Vector2d& point : supported_region) {
    out.add_supported_region(point.x());
    out.add_supported_region(point.y());
  }
  out.set_supported_fraction(supported_fraction);
  for (const calib::Warning& warning : record.warnings) {
    v1::Warning* w = out.add_warnings();
    w->set_code(warning.code);
    w->set_message(warning.message);
  }
  return out;
}

v1::Calibration ToProto(const store::StoredCalibration& stored) {
  v1::Calibration out =
      CalibrationToProto(stored.record, stored.supported_region, stored.supported_fraction);
  out.set_serial(stored.key.serial);
  out.set_created_unix_ns(stored.created_unix_ns);
  out.set_version(stored.version);
  out.set_camera_id(stored.camera_id);
  return out;
}

v1::CalibrationResult ToProto(const session::SolveOutput& solved, const std::string& serial,
                              const std::string& camera_id) {
  v1::CalibrationResult out;
  const calib::QualityReport& quality = solved.quality;
  *out.mutable_calibration() =
      CalibrationToProto(solved.record, quality.region.hull, quality.region.area_fraction);
  out.mutable_calibration()->set_serial(serial);
  out.mutable_calibration()->set_camera_id(camera_id);
  const calib::CalibrationResult& result = solved.result;
  const std::vector<std::string> names = calib::ParameterNames(result.camera.model);
  const auto params = result.camera.Params();
  for (size_t i = 0; i < params.size(); ++i) {
    v1::ParameterEstimate* p = out.add_parameters();
    p->set_name(i < names.size() ? names[i] : fmt::format("p{}", i));
    p->set_value(params[i]);
    p->set_std(i < result.param_std.size() ? result.param_std[i] : 0.0);
  }
  std::vector<double> tilts;
  for (const calib::ViewResult& view : result.views) {
    v1::ViewResult* v = out.add_views();
    v->set_name(view.name);
    v->set_rms_px(view.rms_px);
    v->set_corners(view.corners_used);
    v->set_outliers(view.outliers);
    if (view.corners_used > 0) {
      // The board's z axis in the camera frame is the rotation's last column.
      const double nz = view.cam_from_board.rotation[8];
      tilts.push_back(std::acos(std::min(1.0, std::abs(nz))) * kRadToDeg);
    }
  }
  *out.mutable_coverage() = CoverageToProto(quality.coverage, tilts);
  out.set_solve_seconds(result.solve_seconds);
  out.set_hfov_deg(quality.hfov_deg);
  out.set_tilt_spread_deg(quality.poses.tilt_spread_deg);
  out.set_corners_used(result.corners_used);
  out.set_outliers(result.outliers);
  return out;
}

}  // namespace iris::service
