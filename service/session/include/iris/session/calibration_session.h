// A calibration session: views of a target collected from a camera's frames
// or from uploaded images, solved into a calibration with its quality
// report, and committed to the store. No gRPC here: the service wraps it, and
// tests drive it with frames directly.
//
// Camera frames (OfferFrame) are captured automatically when the detector
// finds the target (calib::DetectTarget) and the view is still, sharp and new
// by SessionOptions::criteria: the rules of calib::ViewSelector
// (view_selector.h), applied against the previous frame offered and the
// views accepted so far (its guessed camera is calibration.initial_camera
// when given). Otherwise the frame is rejected with a stable code ("not_found",
// "blurred", "moving", "duplicate", "wrong_size", "too_many_views") and a
// message saying what to do. Auto capture stops once target_views are in,
// and pauses from Solve on (a new view from CaptureFrame or AddImage makes
// the session collect again). CaptureFrame (on request) and AddImage take
// any view whose target is found and sharp, without the still/new tests.
//
// Solve runs calib::CalibrateViews (calibrate_views.h) on the accepted views.
//
// Thread-safe: one thread may offer frames while others read progress,
// solve or close. Detection runs outside the session's lock.
//
// Example:
//   SessionOptions options;
//   options.target = *geometry::LoadTargetYaml("target.yaml");
//   auto session = CalibrationSession::Create(options);
//   for (const drivers::Frame& frame : frames) (*session)->OfferFrame(frame);
//   absl::StatusOr<SolveOutput> solved = (*session)->Solve();
//   absl::StatusOr<store::StoredCalibration> stored = (*session)->Commit(store.get());
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/calib/calibrate.h"
#include "iris/calib/calibrate_views.h"
#include "iris/calib/detect.h"
#include "iris/calib/export.h"
#include "iris/calib/quality.h"
#include "iris/calib/view_selector.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/target.h"
#include "iris/image/decode.h"
#include "iris/store/calibration_store.h"

namespace iris::session {

struct SessionOptions {
  geometry::TargetSpec target;
  calib::CalibrationOptions calibration;
  // Image size; 0 x 0: taken from the first frame or image.
  int width = 0;
  int height = 0;
  bool auto_capture = true;           // OfferFrame captures; else only CaptureFrame and AddImage
  int target_views = 15;              // auto capture stops here; enough_views from here
  int min_views = 3;                  // Solve needs this many accepted views
  int max_views = 200;                // no view is accepted beyond this
  calib::SelectionCriteria criteria;  // what auto capture takes (view_selector.h)
  // Where Commit files the result: the camera's serial (required to commit)
  // and irisd's id for it (informational).
  std::string serial;
  std::string camera_id;
};

// What one AddEncodedImage call may spend.
struct UploadLimits {
  // Without a session size (an image session given none, before its first
  // image), a larger declared size is ResourceExhausted. A session with a
  // size refuses images of any other size as "wrong_size", undecoded.
  int64_t max_pixels = image::kDefaultMaxPixels;
  // Shared by every session (borrowed, may be null: unbounded): an image
  // takes kWorkingBytesPerPixel per pixel of it from decoding to the end of
  // detection, or is ResourceExhausted at once.
  image::MemoryBudget* budget = nullptr;
  // Polled while decoding and before detection; true ends the call with
  // Cancelled (e.g. the RPC's client went away).
  std::function<bool()> cancelled;
};

enum class SessionState { kCollecting, kSolving, kSolved, kCommitted, kClosed };
std::string_view SessionStateName(SessionState state);

struct ViewEvent {
  bool accepted = false;
  std::string name;     // "view 3" for frames; the image's name for uploads
  std::string code;     // "accepted", or why not (see the top of this file)
  std::string message;  // for a person: what it adds, or what to do
  int corners = 0;      // corners detected (0 when not found)
  double edge_blur_px = 0;
};

struct SessionProgress {
  SessionState state = SessionState::kCollecting;
  uint64_t revision = 0;  // grows with every change
  int width = 0;          // 0 until the first frame or image
  int height = 0;
  int views_accepted = 0;
  int views_rejected = 0;
  std::map<std::string, int> rejections;  // by code
  int target_views = 0;
  int min_views = 0;
  bool enough_views = false;  // views_accepted >= target_views
  uint64_t frames_offered = 0;
  // Accepted corners per cell of the criteria's grid, and the board tilt of
  // each accepted view (degrees, from the guessed camera).
  calib::CoverageGrid coverage;
  std::vector<double> tilt_deg;
  std::optional<ViewEvent> last_event;
  // Camera frames since the last accepted view (or the first frame): the
  // rejections among them by code, and the time they span on the frames'
  // host clock (Frame::host_timestamp_ns).
  std::map<std::string, int> rejections_since_view;
  double seconds_without_view = 0;
  // What to do, for a person, once kHintAfterSeconds pass without a view;
  // "" before (see HintFor).
  std::string hint;
};

// Seconds without an accepted view after which SessionProgress::hint says
// what keeps the views from coming.
inline constexpr double kHintAfterSeconds = 3;

// The advice for the commonest rejection in `rejections` (by code), e.g.
// "every frame moving: hold the board still for half a second". "" when
// there are none.
std::string HintFor(const std::map<std::string, int>& rejections);

struct SolveOutput {
  std::vector<calib::ViewObservations> views;  // what was solved
  calib::CalibrationResult result;
  calib::QualityReport quality;
  calib::CalibrationRecord record;  // for the store and the exports
};

class CalibrationSession {
 public:
  // InvalidArgument for options out of range or a malformed target;
  // Unimplemented when the detector cannot find this kind of target.
  static absl::StatusOr<std::unique_ptr<CalibrationSession>> Create(SessionOptions options);

  // A camera frame, any pixel format. nullopt when it was not considered
  // (auto capture off or done, or not collecting); otherwise what became of it.
  std::optional<ViewEvent> OfferFrame(const drivers::Frame& frame);
  // Takes `frame` as a view if its target is found and sharp (no still/new
  // checks).
  // InvalidArgument for an undecodable frame; FailedPrecondition when closed.
  absl::StatusOr<ViewEvent> CaptureFrame(const drivers::Frame& frame);
  // An uploaded PNG or JPEG (image::DecodeGrey), its header read before
  // anything else. InvalidArgument when it is not one or is corrupt or
  // truncated; ResourceExhausted when its declared size exceeds
  // limits.max_pixels or its memory does not fit limits.budget now;
  // Cancelled when limits.cancelled says so; FailedPrecondition when closed.
  // A found target is accepted; an image of another size than the session's
  // (refused before decoding) or without the target is a rejected event.
  absl::StatusOr<ViewEvent> AddEncodedImage(std::span<const uint8_t> bytes, std::string name,
                                            const UploadLimits& limits = {});
  absl::StatusOr<ViewEvent> AddImage(const calib::GreyImage& image, std::string name);

  SessionProgress Progress() const;
  // Blocks until the revision exceeds `seen_revision`, the session closes,
  // or `timeout` passes; returns the progress then.
  SessionProgress WaitForChange(uint64_t seen_revision, absl::Duration timeout) const;

  // Calibrates from the accepted views and assesses the result
  // (calib::CalibrateViews with the one model of options.calibration).
  // FailedPrecondition (with the counts) before min_views accepted views,
  // while another Solve runs, or when closed; calib::CalibrateViews's errors.
  absl::StatusOr<SolveOutput> Solve();
  // The last Solve's output, if no view was added since.
  std::optional<SolveOutput> Solved() const;
  // Stores the solved result under (serial, width, height).
  // FailedPrecondition before Solve (or after new views), when already
  // committed, without a serial, or without a store; the store's errors.
  absl::StatusOr<store::StoredCalibration> Commit(store::CalibrationStore* store);

  // Ends the session: later calls fail, waiters wake. Idempotent.
  void Close();

  const SessionOptions& options() const { return options_; }

  // Peak memory of an upload per pixel, decoding and detection together:
  // 2.72 GB for a blank 49 MP image, where the checkerboard detectors
  // search longest (the grey image itself is 1 byte per pixel).
  static constexpr int64_t kWorkingBytesPerPixel = 56;

 private:
  explicit CalibrationSession(SessionOptions options);
  // Detects (outside the lock). nullopt with *event filled when not found.
  std::optional<calib::TargetDetection> Detect(const calib::GreyImage& image, bool fallback,
                                               ViewEvent* event) const;
  // Under the lock.
  absl::Status CheckSize(int width, int height, ViewEvent* event);
  void StartSelector();  // once the image size is known
  // Auto capture's verdict on a found target, and the view taken if good.
  void JudgeOffered(calib::TargetDetection detection, ViewEvent* event);
  void Accept(std::string name, std::vector<calib::CornerObservation> corners, ViewEvent* event);
  void Record(const ViewEvent& event);  // counts, revision, notify
  SessionProgress ProgressLocked() const;

  const SessionOptions options_;
  calib::DetectOptions live_detect_;
  calib::DetectOptions still_detect_;

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  SessionState state_ = SessionState::kCollecting;
  uint64_t revision_ = 1;
  int width_ = 0;
  int height_ = 0;
  std::vector<calib::ViewObservations> accepted_;
  // Judges views against each other; from the first image size on.
  std::optional<calib::ViewSelector> selector_;
  int rejected_ = 0;
  std::map<std::string, int> rejections_;
  uint64_t frames_offered_ = 0;
  std::optional<ViewEvent> last_event_;
  // Camera frames since the last accepted view, for the hint.
  std::map<std::string, int> rejections_since_view_;
  std::optional<int64_t> since_view_start_ns_;  // host time of the first such frame
  int64_t latest_frame_ns_ = 0;
  std::optional<SolveOutput> solved_;
  int committed_version_ = 0;
};

}  // namespace iris::session
