#include "iris/session/calibration_session.h"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>

#include "iris/drivers/convert.h"

namespace iris::session {
namespace {

calib::GreyImage GreyOf(const drivers::Frame& mono) {
  return {mono.width, mono.height, mono.stride, mono.data.get()};
}

ViewEvent Rejected(std::string name, std::string code, std::string message, int corners = 0) {
  ViewEvent event;
  event.name = std::move(name);
  event.code = std::move(code);
  event.message = std::move(message);
  event.corners = corners;
  return event;
}

}  // namespace

std::string HintFor(const std::map<std::string, int>& rejections) {
  int total = 0;
  const std::pair<const std::string, int>* commonest = nullptr;
  for (const auto& entry : rejections) {
    total += entry.second;
    if (commonest == nullptr || entry.second > commonest->second) commonest = &entry;
  }
  if (commonest == nullptr) return "";
  const std::string& code = commonest->first;
  // Words rather than counts: the hint stays put while the counts (shown
  // beside it) grow frame by frame.
  const std::string share = commonest->second == total      ? "every frame"
                            : 2 * commonest->second > total ? "most frames"
                                                            : "many frames";
  if (code == "moving") return share + " moving: hold the board still for half a second";
  if (code == "not_found") {
    return "board not found in " + share +
           ": is it in view and in focus? (a checkerboard needs every inner corner inside the "
           "image)";
  }
  if (code == "blurred") return share + " blurred: more light or a shorter exposure, or focus";
  if (code == "duplicate") {
    return share +
           " repeat views already taken: move the board to a new place, distance or tilt (the "
           "image corners and steeper tilts help most)";
  }
  if (code == "wrong_size") return share + " of another size than the session's first view";
  if (code == "too_many_views") return "the session holds its maximum of views: solve now";
  return share + " rejected (" + code + ")";
}

std::string_view SessionStateName(SessionState state) {
  switch (state) {
    case SessionState::kCollecting:
      return "collecting";
    case SessionState::kSolving:
      return "solving";
    case SessionState::kSolved:
      return "solved";
    case SessionState::kCommitted:
      return "committed";
    case SessionState::kClosed:
      return "closed";
  }
  return "unknown";
}

absl::StatusOr<std::unique_ptr<CalibrationSession>> CalibrationSession::Create(
    SessionOptions options) {
  if (absl::Status valid = geometry::CheckTargetSpec(options.target); !valid.ok()) return valid;
  const int corners = options.target.NumCorners();
  if (corners < 4) {
    return absl::InvalidArgumentError(
        fmt::format("the target has {} corners; calibration needs at least 4", corners));
  }
  if ((options.width != 0 || options.height != 0) && (options.width <= 0 || options.height <= 0)) {
    return absl::InvalidArgumentError(
        fmt::format("image size {}x{}: expected positive sizes, or 0x0 to take the first image's",
                    options.width, options.height));
  }
  if (options.min_views < 1 || options.target_views < options.min_views ||
      options.max_views < options.target_views) {
    return absl::InvalidArgumentError(
        fmt::format("views: min {}, target {}, max {}: expected 1 <= min <= target <= max",
                    options.min_views, options.target_views, options.max_views));
  }
  if (absl::Status valid = calib::CheckSelectionCriteria(options.criteria); !valid.ok()) {
    return absl::InvalidArgumentError(
        fmt::format("capture criteria: {}", std::string(valid.message())));
  }
  // The detector tells whether it knows this kind of target: ask it on a
  // blank image, where the only acceptable answer is "not found".
  std::vector<uint8_t> blank(64 * 64, 128);
  absl::StatusOr<calib::TargetDetection> probe =
      calib::DetectTarget(options.target, calib::GreyImage{64, 64, 64, blank.data()});
  if (!probe.ok() && (probe.status().code() == absl::StatusCode::kUnimplemented ||
                      probe.status().code() == absl::StatusCode::kInvalidArgument)) {
    return probe.status();
  }
  return std::unique_ptr<CalibrationSession>(new CalibrationSession(std::move(options)));
}

CalibrationSession::CalibrationSession(SessionOptions options) : options_(std::move(options)) {
  width_ = options_.width;
  height_ = options_.height;
  if (width_ > 0) StartSelector();
  // Live frames: the fast detector only (a moving board fails it quickly),
  // and blur judged here so the reason can say so.
  live_detect_.sector_based_fallback = false;
  live_detect_.max_edge_blur_px = 0;
  still_detect_.max_edge_blur_px = 0;
  // (CaptureFrame and AddImage apply the same blur bound.)
}

void CalibrationSession::StartSelector() {
  absl::StatusOr<calib::ViewSelector> selector = calib::ViewSelector::Create(
      options_.target, width_, height_, options_.criteria, options_.calibration.initial_camera);
  // Create checked the criteria and the size is positive.
  assert(selector.ok());
  selector_.emplace(*std::move(selector));
}

std::optional<calib::TargetDetection> CalibrationSession::Detect(const calib::GreyImage& image,
                                                                 bool fallback,
                                                                 ViewEvent* event) const {
  absl::StatusOr<calib::TargetDetection> found =
      calib::DetectTarget(options_.target, image, fallback ? still_detect_ : live_detect_);
  if (!found.ok()) {
    *event = Rejected(event->name, "not_found",
                      fmt::format("target not found: {}", std::string(found.status().message())));
    return std::nullopt;
  }
  event->corners = int(found->corners.size());
  event->edge_blur_px = found->edge_blur_px;
  return *std::move(found);
}

absl::Status CalibrationSession::CheckSize(int width, int height, ViewEvent* event) {
  if (width_ == 0 && height_ == 0) {
    width_ = width;
    height_ = height;
    StartSelector();
    return absl::OkStatus();
  }
  if (width == width_ && height == height_) return absl::OkStatus();
  *event = Rejected(event->name, "wrong_size",
                    fmt::format("the image is {}x{}; this session calibrates {}x{} images", width,
                                height, width_, height_));
  return absl::InvalidArgumentError(event->message);
}

void CalibrationSession::Accept(std::string name, std::vector<calib::CornerObservation> corners,
                                ViewEvent* event) {
  if (name.empty()) name = fmt::format("view {}", accepted_.size() + 1);
  const calib::TakenView& taken = selector_->Take(name, corners);
  event->accepted = true;
  event->code = "accepted";
  event->name = name;
  event->message = fmt::format("{} corners, tilt {:.0f} deg, {} new coverage cell(s)",
                               corners.size(), taken.shape.tilt_deg, taken.new_cells);
  accepted_.push_back({std::move(name), std::move(corners)});
  // New data: the last solution no longer describes the session.
  solved_.reset();
  if (state_ == SessionState::kSolved || state_ == SessionState::kCommitted) {
    state_ = SessionState::kCollecting;
  }
}

void CalibrationSession::Record(const ViewEvent& event) {
  if (!event.accepted) {
    ++rejected_;
    ++rejections_[event.code];
  } else {
    rejections_since_view_.clear();
    since_view_start_ns_.reset();
  }
  last_event_ = event;
  ++revision_;
  changed_.notify_all();
}

std::optional<ViewEvent> CalibrationSession::OfferFrame(const drivers::Frame& frame) {
  {
    std::lock_guard lock(mutex_);
    if (!options_.auto_capture || state_ != SessionState::kCollecting ||
        int(accepted_.size()) >= options_.target_views) {
      return std::nullopt;
    }
  }
  ViewEvent event;
  event.name = fmt::format("frame {}", frame.sequence);
  absl::StatusOr<drivers::Frame> mono = drivers::ToMono8(frame);
  std::optional<calib::TargetDetection> detected;
  if (mono.ok()) detected = Detect(GreyOf(*mono), /*fallback=*/false, &event);

  std::lock_guard lock(mutex_);
  // A Capture or upload may have filled the session meanwhile.
  if (state_ != SessionState::kCollecting || int(accepted_.size()) >= options_.target_views) {
    return std::nullopt;
  }
  ++frames_offered_;
  latest_frame_ns_ = frame.host_timestamp_ns;
  if (!since_view_start_ns_) since_view_start_ns_ = frame.host_timestamp_ns;
  if (!mono.ok()) {
    event = Rejected(event.name, "not_found",
                     fmt::format("undecodable frame: {}", std::string(mono.status().message())));
  } else if (!CheckSize(mono->width, mono->height, &event).ok()) {
    detected.reset();
  }
  if (detected) {
    JudgeOffered(*std::move(detected), &event);
  } else if (selector_) {
    selector_->LoseSight();
  }
  if (!event.accepted) ++rejections_since_view_[event.code];
  Record(event);
  return event;
}

void CalibrationSession::JudgeOffered(calib::TargetDetection detection, ViewEvent* event) {
  const calib::ViewVerdict verdict =
      selector_->JudgeFrame(detection.corners, detection.edge_blur_px);
  // The session's own limit goes between the selector's sharpness and
  // novelty tests, as a full session is no reason to move the board.
  if (verdict.check == calib::ViewCheck::kMoving) {
    *event = Rejected(event->name, "moving", verdict.message, event->corners);
  } else if (verdict.check == calib::ViewCheck::kBlurred) {
    *event = Rejected(event->name, "blurred", verdict.message, event->corners);
  } else if (int(accepted_.size()) >= options_.max_views) {
    *event = Rejected(event->name, "too_many_views",
                      fmt::format("the session holds {} views, its maximum", accepted_.size()),
                      event->corners);
  } else if (verdict.check == calib::ViewCheck::kRepeat) {
    *event = Rejected(event->name, "duplicate", verdict.message, event->corners);
  } else {
    Accept("", std::move(detection.corners), event);
  }
}

absl::StatusOr<ViewEvent> CalibrationSession::CaptureFrame(const drivers::Frame& frame) {
  absl::StatusOr<drivers::Frame> mono = drivers::ToMono8(frame);
  if (!mono.ok()) return mono.status();
  return AddImage(GreyOf(*mono), "");
}

absl::StatusOr<ViewEvent> CalibrationSession::AddEncodedImage(std::span<const uint8_t> bytes,
                                                              std::string name,
                                                              const UploadLimits& limits) {
  auto named = [&](const absl::Status& status) {
    return absl::Status(status.code(),
                        fmt::format("image '{}': {}", name, std::string(status.message())));
  };
  absl::StatusOr<image::ImageHeader> header = image::ReadImageHeader(bytes);
  if (!header.ok()) return named(header.status());
  {
    std::lock_guard lock(mutex_);
    if (state_ == SessionState::kClosed) {
      return absl::FailedPreconditionError("the session is closed");
    }
    // The session's size is the only one it can use: anything else is
    // refused before a pixel is decoded.
    if (width_ > 0 && (header->width != width_ || header->height != height_)) {
      ViewEvent event = Rejected(name, "wrong_size",
                                 fmt::format("the image is {}x{}; this session calibrates {}x{} "
                                             "images",
                                             header->width, header->height, width_, height_));
      Record(event);
      return event;
    }
  }
  if (header->Pixels() > limits.max_pixels) {
    return named(absl::ResourceExhaustedError(
        fmt::format("{} declares {}x{} pixels ({:.1f} MP); this irisd accepts at most {:.1f} MP",
                    image::FormatName(header->format), header->width, header->height,
                    double(header->Pixels()) * 1e-6, double(limits.max_pixels) * 1e-6)));
  }
  image::MemoryBudget::Lease lease;
  if (limits.budget != nullptr) {
    absl::StatusOr<image::MemoryBudget::Lease> reserved =
        limits.budget->Reserve(header->Pixels() * kWorkingBytesPerPixel);
    if (!reserved.ok()) return named(reserved.status());
    lease = *std::move(reserved);
  }
  absl::StatusOr<image::GreyImageBuffer> grey =
      image::DecodeGrey(bytes, {.max_pixels = limits.max_pixels, .cancelled = limits.cancelled});
  if (!grey.ok()) return named(grey.status());
  if (limits.cancelled && limits.cancelled()) {
    return named(absl::CancelledError("cancelled before detection"));
  }
  return AddImage(calib::GreyImage{grey->width, grey->height, grey->width, grey->pixels.data()},
                  std::move(name));
}

absl::StatusOr<ViewEvent> CalibrationSession::AddImage(const calib::GreyImage& image,
                                                       std::string name) {
  {
    std::lock_guard lock(mutex_);
    if (state_ == SessionState::kClosed) {
      return absl::FailedPreconditionError("the session is closed");
    }
  }
  ViewEvent event;
  event.name = name.empty() ? "capture" : name;  // an accepted capture becomes "view N"
  std::optional<calib::TargetDetection> detected = Detect(image, /*fallback=*/true, &event);
  std::lock_guard lock(mutex_);
  if (state_ == SessionState::kClosed)
    return absl::FailedPreconditionError("the session is closed");
  if (!CheckSize(image.width, image.height, &event).ok()) {
    detected.reset();
  } else if (detected) {
    if (calib::ViewVerdict sharp = selector_->JudgeSharpness(detected->edge_blur_px);
        sharp.check != calib::ViewCheck::kGood) {
      event = Rejected(event.name, "blurred", sharp.message, event.corners);
      detected.reset();
    } else if (int(accepted_.size()) >= options_.max_views) {
      event = Rejected(event.name, "too_many_views",
                       fmt::format("the session holds {} views, its maximum", accepted_.size()),
                       event.corners);
      detected.reset();
    }
  }
  if (detected) Accept(std::move(name), std::move(detected->corners), &event);
  Record(event);
  return event;
}

SessionProgress CalibrationSession::ProgressLocked() const {
  SessionProgress progress;
  progress.state = state_;
  progress.revision = revision_;
  progress.width = width_;
  progress.height = height_;
  progress.views_accepted = int(accepted_.size());
  progress.views_rejected = rejected_;
  progress.rejections = rejections_;
  progress.target_views = options_.target_views;
  progress.min_views = options_.min_views;
  progress.enough_views = progress.views_accepted >= options_.target_views;
  progress.frames_offered = frames_offered_;
  if (selector_) {
    progress.coverage = selector_->Coverage();
    for (const calib::TakenView& view : selector_->taken()) {
      progress.tilt_deg.push_back(view.shape.tilt_deg);
    }
  } else {  // no image yet: an empty grid
    progress.coverage.cols = options_.criteria.grid_cols;
    progress.coverage.rows = options_.criteria.grid_rows;
    progress.coverage.counts.assign(size_t(progress.coverage.cols * progress.coverage.rows), 0);
  }
  progress.last_event = last_event_;
  progress.rejections_since_view = rejections_since_view_;
  if (since_view_start_ns_) {
    progress.seconds_without_view = double(latest_frame_ns_ - *since_view_start_ns_) * 1e-9;
  }
  if (progress.seconds_without_view >= kHintAfterSeconds) {
    progress.hint = HintFor(rejections_since_view_);
  }
  return progress;
}

SessionProgress CalibrationSession::Progress() const {
  std::lock_guard lock(mutex_);
  return ProgressLocked();
}

SessionProgress CalibrationSession::WaitForChange(uint64_t seen_revision,
                                                  absl::Duration timeout) const {
  std::unique_lock lock(mutex_);
  changed_.wait_for(lock, absl::ToChronoNanoseconds(timeout),
                    [&] { return revision_ > seen_revision || state_ == SessionState::kClosed; });
  return ProgressLocked();
}

absl::StatusOr<SolveOutput> CalibrationSession::Solve() {
  SolveOutput output;
  int width = 0, height = 0;
  SessionState previous_state;
  {
    std::lock_guard lock(mutex_);
    if (state_ == SessionState::kClosed)
      return absl::FailedPreconditionError("the session is closed");
    if (state_ == SessionState::kSolving) {
      return absl::FailedPreconditionError("the session is already solving");
    }
    if (int(accepted_.size()) < options_.min_views) {
      return absl::FailedPreconditionError(fmt::format(
          "solving needs at least {} accepted views; this session has {} accepted and {} "
          "rejected (target {})",
          options_.min_views, accepted_.size(), rejected_, options_.target_views));
    }
    output.views = accepted_;
    width = width_;
    height = height_;
    previous_state = state_;
    state_ = SessionState::kSolving;
    ++revision_;
    changed_.notify_all();
  }
  std::vector<calib::CalibrationView> views;
  for (const calib::ViewObservations& view : output.views) {
    views.push_back(calib::CalibrationView::Found(view));
  }
  const geometry::ModelId model = options_.calibration.model;
  absl::StatusOr<calib::ViewsCalibration> calibration = calib::CalibrateViews(
      options_.target, views, width, height, {&model, 1}, options_.calibration);

  std::lock_guard lock(mutex_);
  ++revision_;
  changed_.notify_all();
  if (state_ == SessionState::kClosed)
    return absl::FailedPreconditionError("the session is closed");
  if (!calibration.ok()) {
    state_ = solved_ ? previous_state : SessionState::kCollecting;
    return calibration.status();
  }
  output.result = std::move(calibration->result);
  output.quality = std::move(calibration->quality);
  output.record = std::move(calibration->record);
  output.record.camera_name = options_.serial.empty() ? "camera" : options_.serial;
  if (output.views.size() == accepted_.size()) {
    solved_ = output;
    committed_version_ = 0;
    state_ = SessionState::kSolved;
  } else {
    state_ = SessionState::kCollecting;  // views came in meanwhile
  }
  return output;
}

std::optional<SolveOutput> CalibrationSession::Solved() const {
  std::lock_guard lock(mutex_);
  return solved_;
}

absl::StatusOr<store::StoredCalibration> CalibrationSession::Commit(
    store::CalibrationStore* store) {
  std::lock_guard lock(mutex_);
  if (state_ == SessionState::kClosed)
    return absl::FailedPreconditionError("the session is closed");
  if (committed_version_ > 0 && solved_) {
    return absl::FailedPreconditionError(
        fmt::format("this result is already committed as version {}", committed_version_));
  }
  if (!solved_ || state_ != SessionState::kSolved) {
    return absl::FailedPreconditionError(fmt::format(
        "nothing to commit: call Solve first (the session is {} with {} accepted views)",
        SessionStateName(state_), accepted_.size()));
  }
  if (options_.serial.empty()) {
    return absl::FailedPreconditionError(
        "this session has no camera serial to file the calibration under: give one when "
        "creating an image session");
  }
  if (store == nullptr) return absl::FailedPreconditionError("this server has no store");
  absl::StatusOr<store::StoredCalibration> stored =
      store->Add({options_.serial, width_, height_}, solved_->record, options_.camera_id);
  if (!stored.ok()) return stored.status();
  committed_version_ = stored->version;
  state_ = SessionState::kCommitted;
  ++revision_;
  changed_.notify_all();
  return stored;
}

void CalibrationSession::Close() {
  std::lock_guard lock(mutex_);
  if (state_ == SessionState::kClosed) return;
  state_ = SessionState::kClosed;
  ++revision_;
  changed_.notify_all();
}

}  // namespace iris::session
