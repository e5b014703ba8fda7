#include "iris/session/rig_session.h"

#include <fmt/format.h>

#include <set>
#include <utility>

#include "iris/drivers/convert.h"

namespace iris::session {

absl::StatusOr<std::unique_ptr<RigCalibrationSession>> RigCalibrationSession::Create(
    RigSessionOptions options) {
  if (absl::Status valid = geometry::CheckTargetSpec(options.target); !valid.ok()) return valid;
  if (options.cameras.size() < 2) {
    return absl::InvalidArgumentError(
        fmt::format("a rig session needs at least 2 cameras, got {}", options.cameras.size()));
  }
  std::set<std::string> names;
  for (const RigSessionCamera& camera : options.cameras) {
    if (camera.name.empty() || !names.insert(camera.name).second) {
      return absl::InvalidArgumentError(fmt::format(
          "camera name '{}': every camera of a rig needs a name of its own", camera.name));
    }
    if (camera.width <= 0 || camera.height <= 0) {
      return absl::InvalidArgumentError(fmt::format("camera {}: image size {}x{} must be positive",
                                                    camera.name, camera.width, camera.height));
    }
  }
  if (options.min_views < 1 || options.target_views < options.min_views ||
      options.max_views < options.target_views) {
    return absl::InvalidArgumentError(
        fmt::format("views: min {}, target {}, max {}: expected 1 <= min <= target <= max",
                    options.min_views, options.target_views, options.max_views));
  }
  std::vector<calib::ViewSelector> selectors;
  for (const RigSessionCamera& camera : options.cameras) {
    absl::StatusOr<calib::ViewSelector> selector =
        calib::ViewSelector::Create(options.target, camera.width, camera.height, options.criteria);
    if (!selector.ok()) {
      return absl::InvalidArgumentError(
          fmt::format("capture criteria: {}", std::string(selector.status().message())));
    }
    selectors.push_back(*std::move(selector));
  }
  return std::unique_ptr<RigCalibrationSession>(
      new RigCalibrationSession(std::move(options), std::move(selectors)));
}

RigCalibrationSession::RigCalibrationSession(RigSessionOptions options,
                                             std::vector<calib::ViewSelector> selectors)
    : options_(std::move(options)), selectors_(std::move(selectors)) {
  // Live frames: the fast detector only, blur judged by the selectors.
  detect_.sector_based_fallback = false;
  detect_.max_edge_blur_px = 0;
  const size_t n = options_.cameras.size();
  for (const RigSessionCamera& camera : options_.cameras) {
    views_.push_back({camera.name, camera.model, camera.width, camera.height, {}});
  }
  progress_.views_seen.assign(n, 0);
  progress_.shared_views.assign(n, std::vector<int>(n, 0));
  for (const calib::ViewSelector& selector : selectors_) {
    progress_.coverage.push_back(selector.Coverage());
  }
  progress_.target_views = options_.target_views;
  progress_.min_views = options_.min_views;
}

std::optional<RigViewEvent> RigCalibrationSession::OfferFrameSet(const drivers::FrameSet& frames) {
  {
    std::lock_guard lock(mutex_);
    if (solved_ || progress_.views_accepted >= options_.target_views) return std::nullopt;
  }
  const size_t n = options_.cameras.size();
  const uint64_t sequence = frames.frames.empty() ? 0 : frames.frames[0].sequence;
  std::vector<std::optional<calib::TargetDetection>> detections(n);
  std::string wrong_size;
  if (frames.frames.size() != n) {
    wrong_size =
        fmt::format("a frameset of {} frames for a rig of {} cameras", frames.frames.size(), n);
  }
  for (size_t c = 0; c < n && wrong_size.empty(); ++c) {
    const drivers::Frame& frame = frames.frames[c];
    const RigSessionCamera& camera = options_.cameras[c];
    if (frame.width != camera.width || frame.height != camera.height) {
      wrong_size = fmt::format("camera {}'s frame is {}x{}; the session calibrates it at {}x{}",
                               camera.name, frame.width, frame.height, camera.width, camera.height);
      break;
    }
    absl::StatusOr<drivers::Frame> mono = drivers::ToMono8(frame);
    if (!mono.ok()) continue;  // undecodable: not found in this camera
    absl::StatusOr<calib::TargetDetection> found = calib::DetectTarget(
        options_.target,
        calib::GreyImage{mono->width, mono->height, mono->stride, mono->data.get()}, detect_);
    if (found.ok()) detections[c] = *std::move(found);
  }
  std::lock_guard lock(mutex_);
  if (solved_ || progress_.views_accepted >= options_.target_views) return std::nullopt;
  ++progress_.framesets_offered;
  RigViewEvent event;
  if (!wrong_size.empty()) {
    event.name = fmt::format("frameset {}", sequence);
    event.code = "wrong_size";
    event.message = wrong_size;
    event.corners.assign(n, 0);
  } else {
    event = Judge(sequence, std::move(detections));
  }
  if (!event.accepted) {
    ++progress_.views_rejected;
    ++progress_.rejections[event.code];
  }
  progress_.last_event = event;
  progress_.enough_views = progress_.views_accepted >= options_.target_views;
  ++progress_.revision;
  return event;
}

RigViewEvent RigCalibrationSession::Judge(
    uint64_t sequence, std::vector<std::optional<calib::TargetDetection>> detections) {
  const size_t n = options_.cameras.size();
  RigViewEvent event;
  event.name = fmt::format("frameset {}", sequence);
  event.corners.assign(n, 0);
  bool any_found = false, any_new = false;
  std::vector<std::string> moving, blurred, seen;
  for (size_t c = 0; c < n; ++c) {
    if (!detections[c]) {
      selectors_[c].LoseSight();
      continue;
    }
    any_found = true;
    seen.push_back(options_.cameras[c].name);
    event.corners[c] = int(detections[c]->corners.size());
    const calib::ViewVerdict verdict =
        selectors_[c].JudgeFrame(detections[c]->corners, detections[c]->edge_blur_px);
    const std::string& name = options_.cameras[c].name;
    if (verdict.check == calib::ViewCheck::kMoving) moving.push_back(name + ": " + verdict.message);
    if (verdict.check == calib::ViewCheck::kBlurred) {
      blurred.push_back(name + ": " + verdict.message);
    }
    any_new |= verdict.check == calib::ViewCheck::kGood;
  }
  // A view that joins two cameras still short of shared views is new for the rig.
  for (size_t i = 0; i < n && !any_new; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      if (detections[i] && detections[j] &&
          progress_.shared_views[i][j] < options_.calibration.min_shared_views) {
        any_new = true;
      }
    }
  }
  if (!any_found) {
    event.code = "not_found";
    event.message = "no camera found the target";
  } else if (!moving.empty()) {
    event.code = "moving";
    event.message = fmt::format("{}", fmt::join(moving, "; "));
  } else if (!blurred.empty()) {
    event.code = "blurred";
    event.message = fmt::format("{}", fmt::join(blurred, "; "));
  } else if (progress_.views_accepted >= options_.max_views) {
    event.code = "too_many_views";
    event.message = fmt::format("the session holds {} views, its maximum", options_.max_views);
  } else if (!any_new) {
    event.code = "duplicate";
    event.message = fmt::format(
        "every camera that sees the target ({}) has a view like it: move the board to a new "
        "place, distance or tilt",
        fmt::join(seen, ", "));
  } else {
    event.accepted = true;
    event.code = "accepted";
    event.name = fmt::format("view {}", progress_.views_accepted + 1);
    event.message = fmt::format("seen by {}", fmt::join(seen, ", "));
    for (size_t c = 0; c < n; ++c) {
      calib::ViewObservations view{event.name, {}};
      if (detections[c]) {
        view.corners = std::move(detections[c]->corners);
        selectors_[c].Take(event.name, view.corners);
        ++progress_.views_seen[c];
        progress_.coverage[c] = selectors_[c].Coverage();
      }
      views_[c].views.push_back(std::move(view));
    }
    for (size_t i = 0; i < n; ++i) {
      for (size_t j = 0; j < n; ++j) {
        progress_.shared_views[i][j] += detections[i] && detections[j];
      }
    }
    ++progress_.views_accepted;
  }
  return event;
}

RigSessionProgress RigCalibrationSession::Progress() const {
  std::lock_guard lock(mutex_);
  return progress_;
}

absl::StatusOr<calib::RigCalibrationResult> RigCalibrationSession::Solve() {
  std::vector<calib::RigCameraViews> views;
  {
    std::lock_guard lock(mutex_);
    if (progress_.views_accepted < options_.min_views) {
      return absl::FailedPreconditionError(fmt::format("{} views accepted; Solve needs at least {}",
                                                       progress_.views_accepted,
                                                       options_.min_views));
    }
    solved_ = true;
    views = views_;
  }
  return calib::CalibrateRig(options_.target, views, options_.calibration);
}

}  // namespace iris::session
