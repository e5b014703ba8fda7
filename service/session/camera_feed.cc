#include "iris/session/camera_feed.h"

#include <fmt/format.h>

namespace iris::session {

std::unique_ptr<CameraFeed> CameraFeed::Start(std::shared_ptr<CalibrationSession> session,
                                              drivers::Grabber* grabber) {
  auto feed = std::unique_ptr<CameraFeed>(new CameraFeed(std::move(session), grabber));
  feed->thread_ = std::thread([raw = feed.get()] { raw->Run(); });
  return feed;
}

CameraFeed::CameraFeed(std::shared_ptr<CalibrationSession> session, drivers::Grabber* grabber)
    : session_(std::move(session)),
      grabber_(grabber),
      queue_(grabber->Subscribe({drivers::QueuePolicy::kLatestFrame, 1})) {}

CameraFeed::~CameraFeed() { Stop(); }

void CameraFeed::Stop() {
  stopping_ = true;
  // Wakes the thread from its frame wait at once.
  queue_->Close(absl::CancelledError("the calibration feed stopped"));
  if (thread_.joinable()) thread_.join();
}

void CameraFeed::Run() {
  while (!stopping_) {
    absl::StatusOr<drivers::Frame> frame = queue_->Next(absl::Milliseconds(200));
    if (frame.ok()) {
      session_->OfferFrame(*frame);
      continue;
    }
    if (absl::IsDeadlineExceeded(frame.status()) || stopping_) continue;
    // The stream ended (the camera was lost for good, or the grabber stopped).
    std::lock_guard lock(status_mutex_);
    status_ = frame.status();
    return;
  }
}

absl::StatusOr<ViewEvent> CameraFeed::CaptureNext(absl::Duration timeout) {
  // A queue of its own: the next frame grabbed from now on, whatever the
  // feed thread is busy with.
  std::shared_ptr<drivers::FrameQueue> queue =
      grabber_->Subscribe({drivers::QueuePolicy::kLatestFrame, 1});
  absl::StatusOr<drivers::Frame> frame = queue->Next(timeout);
  if (!frame.ok()) {
    if (absl::IsDeadlineExceeded(frame.status())) {
      return absl::DeadlineExceededError(
          fmt::format("the camera delivered no frame within {}", absl::FormatDuration(timeout)));
    }
    return frame.status();
  }
  return session_->CaptureFrame(*frame);
}

absl::Status CameraFeed::status() const {
  std::lock_guard lock(status_mutex_);
  return status_;
}

}  // namespace iris::session
