// A live calibration session of a rig: framesets of several cameras taken
// at one instant (drivers::FrameSet, frame_set.h) become views of the rig,
// solved by calib::CalibrateRig (rig.h). No gRPC here.
//
// Each frameset is searched for the target in every camera (the fast
// detector, as CalibrationSession's live frames), and judged:
//   - "not_found": no camera found the target;
//   - "moving" / "blurred": a camera that found it saw it move since its
//     previous frame, or blurred (calib::ViewSelector per camera); the
//     message names the camera;
//   - "duplicate": new for no camera (each camera's ViewSelector) and it
//     joins no two cameras that share fewer than min_shared_views views;
//   - "too_many_views", "wrong_size" as for one camera;
//   - otherwise accepted: every camera that found the target takes it, the
//     others keep an empty view at that instant (it still counts for the
//     cameras that saw it).
// Auto capture stops at target_views. Solve needs min_views accepted views,
// and each camera must have found the target in at least 2 of them and be
// joined to camera 0 through shared views (CalibrateRig's errors otherwise).
//
// Thread-safe: one thread offers framesets while others read progress or
// solve. Detection runs outside the lock.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/calib/detect.h"
#include "iris/calib/rig.h"
#include "iris/calib/view_selector.h"
#include "iris/drivers/frame_set.h"
#include "iris/geometry/camera_models.h"
#include "iris/geometry/target.h"

namespace iris::session {

struct RigSessionCamera {
  std::string name;  // e.g. irisd's camera id; unique in the rig
  geometry::ModelId model = geometry::ModelId::kRadTan5;
  int width = 0;  // its frames' size (positive)
  int height = 0;
};

struct RigSessionOptions {
  geometry::TargetSpec target;
  std::vector<RigSessionCamera> cameras;  // 2 or more; the first is the rig frame
  int target_views = 20;
  int min_views = 3;
  int max_views = 200;
  calib::SelectionCriteria criteria;
  calib::RigCalibrationOptions calibration;  // its min_shared_views also judges "new"
};

struct RigViewEvent {
  bool accepted = false;
  std::string name;          // "view 3", or "frameset 120" when rejected
  std::string code;          // as the top of this file
  std::string message;       // for a person
  std::vector<int> corners;  // per camera, 0 where the target was not found
};

struct RigSessionProgress {
  uint64_t revision = 0;
  int views_accepted = 0;
  int views_rejected = 0;
  std::map<std::string, int> rejections;  // by code
  uint64_t framesets_offered = 0;
  std::vector<int> views_seen;  // per camera: accepted views in which it found the target
  // shared_views[i][j]: accepted views in which cameras i and j both found it.
  std::vector<std::vector<int>> shared_views;
  std::vector<calib::CoverageGrid> coverage;  // per camera, of its accepted views
  std::optional<RigViewEvent> last_event;
  bool enough_views = false;
  int target_views = 0;
  int min_views = 0;
};

class RigCalibrationSession {
 public:
  // InvalidArgument for fewer than 2 cameras, a repeated or empty name, a
  // non-positive size, views or criteria out of range, a malformed target.
  static absl::StatusOr<std::unique_ptr<RigCalibrationSession>> Create(RigSessionOptions options);

  // nullopt when not collecting (target_views reached, or solved); else
  // what became of the frameset. InvalidArgument-free: a frameset of the
  // wrong shape is a rejected event ("wrong_size").
  std::optional<RigViewEvent> OfferFrameSet(const drivers::FrameSet& frames);
  RigSessionProgress Progress() const;
  // CalibrateRig on the accepted views. FailedPrecondition with the counts
  // before min_views; CalibrateRig's errors (naming the camera) otherwise.
  // Auto capture stops from here on.
  absl::StatusOr<calib::RigCalibrationResult> Solve();

 private:
  explicit RigCalibrationSession(RigSessionOptions options,
                                 std::vector<calib::ViewSelector> selectors);
  // The verdict on one frameset's detections (under the lock).
  RigViewEvent Judge(uint64_t sequence,
                     std::vector<std::optional<calib::TargetDetection>> detections);

  const RigSessionOptions options_;
  calib::DetectOptions detect_;
  mutable std::mutex mutex_;
  std::vector<calib::ViewSelector> selectors_;  // per camera
  std::vector<calib::RigCameraViews> views_;    // per camera: the accepted views
  RigSessionProgress progress_;
  bool solved_ = false;
};

}  // namespace iris::session
