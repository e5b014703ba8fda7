// Feeds a calibration session from a live camera: a thread takes the newest
// frame from the camera's Grabber (its own kLatestFrame queue, so a slow
// detector skips frames rather than queueing them) and offers it to the
// session.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/grabber.h"
#include "iris/session/calibration_session.h"

namespace iris::session {

class CameraFeed {
 public:
  // Subscribes to `grabber` (borrowed: it must outlive the feed) and starts
  // the thread.
  static std::unique_ptr<CameraFeed> Start(std::shared_ptr<CalibrationSession> session,
                                           drivers::Grabber* grabber);
  ~CameraFeed();  // Stop()

  // Ends the thread; idempotent. Returns once the frame being offered (if
  // any) is done.
  void Stop();

  // The camera's next frame, taken as a view whatever the auto-capture
  // criteria (CalibrationSession::CaptureFrame). DeadlineExceeded when no
  // frame came within `timeout`; the camera's error when it is lost.
  absl::StatusOr<ViewEvent> CaptureNext(absl::Duration timeout);

  // OK while frames flow; the queue's error once the camera's stream ended.
  absl::Status status() const;

 private:
  CameraFeed(std::shared_ptr<CalibrationSession> session, drivers::Grabber* grabber);
  void Run();

  const std::shared_ptr<CalibrationSession> session_;
  drivers::Grabber* const grabber_;
  std::shared_ptr<drivers::FrameQueue> queue_;
  std::atomic<bool> stopping_{false};
  mutable std::mutex status_mutex_;
  absl::Status status_;
  std::thread thread_;
};

}  // namespace iris::session
