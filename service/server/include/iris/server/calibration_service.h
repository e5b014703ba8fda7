// iris.v1.CalibrationService: live calibration sessions on the cameras of
// this irisd, or on images clients upload. Each camera session has its own
// thread pulling the camera's newest frames (session::CameraFeed).
//
// Leases: a session is held while a call naming it runs (an open
// WatchSession included) and for `session_lease` after the last one ended;
// then it closes itself, like CloseSession, and its camera is free. So a
// client that is killed, sleeps or loses its network gives the camera back
// one lease later, and abandoned image sessions do not hold the session limit.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "iris/drivers/clock.h"
#include "iris/server/server.h"
#include "iris/session/calibration_session.h"
#include "iris/session/camera_feed.h"
#include "iris/v1/calibration.grpc.pb.h"

namespace iris::service {

enum class SessionEvent;  // what metrics count (metrics.h)

struct CalibrationServiceOptions {
  int max_sessions = 8;                                   // RESOURCE_EXHAUSTED beyond
  int64_t max_image_bytes = 32 << 20;                     // AddImage: RESOURCE_EXHAUSTED beyond
  absl::Duration first_frame_timeout = absl::Seconds(5);  // CreateSession on a camera
  absl::Duration session_lease = absl::Seconds(30);       // see the top of this file
  // What leases are timed by; tests give a drivers::ManualClock.
  std::shared_ptr<drivers::Clock> clock = drivers::MonotonicClock();
  // AddImage, in sessions without an image size: a larger declared size is
  // RESOURCE_EXHAUSTED before decoding (session::UploadLimits).
  int64_t max_image_pixels = image::kDefaultMaxPixels;
  // What all AddImage calls at once may use to decode and detect
  // (session::CalibrationSession::kWorkingBytesPerPixel per pixel); a call
  // that would go beyond is RESOURCE_EXHAUSTED at once. The default holds
  // one image of the default maximum size, or several smaller ones.
  int64_t image_memory_bytes =
      int64_t(image::kDefaultMaxPixels) * session::CalibrationSession::kWorkingBytesPerPixel;
};

class CalibrationServiceImpl final : public v1::CalibrationService::Service {
 public:
  // Starts the thread that closes sessions whose lease ran out.
  explicit CalibrationServiceImpl(ServiceContext context, CalibrationServiceOptions options = {});
  // Closes every session and stops their threads.
  ~CalibrationServiceImpl() override;

  // The clock time of the lease thread's latest look at the sessions: once
  // it reaches a time, every lease that ended by then is closed. For tests.
  int64_t LeasesCheckedAtNs() const;

  grpc::Status CreateSession(grpc::ServerContext* context, const v1::CreateSessionRequest* request,
                             v1::Session* response) override;
  grpc::Status WatchSession(grpc::ServerContext* context, const v1::WatchSessionRequest* request,
                            grpc::ServerWriter<v1::SessionProgress>* writer) override;
  grpc::Status Capture(grpc::ServerContext* context, const v1::CaptureRequest* request,
                       v1::ViewEvent* response) override;
  grpc::Status AddImage(grpc::ServerContext* context, const v1::AddImageRequest* request,
                        v1::ViewEvent* response) override;
  grpc::Status Solve(grpc::ServerContext* context, const v1::SolveRequest* request,
                     v1::CalibrationResult* response) override;
  grpc::Status Commit(grpc::ServerContext* context, const v1::CommitRequest* request,
                      v1::Calibration* response) override;
  grpc::Status CloseSession(grpc::ServerContext* context, const v1::CloseSessionRequest* request,
                            v1::CloseSessionResponse* response) override;

 private:
  struct Entry {
    std::string id;
    int64_t created_ns = 0;                 // drivers::MonotonicNowNs()
    const ManagedCamera* camera = nullptr;  // null for an image session
    std::shared_ptr<session::CalibrationSession> session;
    std::unique_ptr<session::CameraFeed> feed;  // camera sessions
    // Guarded by the service's mutex_: calls holding the entry (Find), when
    // the last one ended (on options_.clock), and why the service closed it
    // ("" for CloseSession), for its watchers.
    int calls = 0;
    int64_t idle_since_ns = 0;
    std::string ended_by;
  };

  // A session slot and camera held while CreateSession makes the session.
  class Reservation;

  // NotFound naming the id. The entry returned holds the session's lease
  // until it is destroyed.
  absl::StatusOr<std::shared_ptr<Entry>> Find(const std::string& session_id);
  // Under mutex_: takes the session out of sessions_ and frees its camera;
  // the caller then calls Close on it, outside the lock.
  std::shared_ptr<Entry> RemoveLocked(std::map<std::string, std::shared_ptr<Entry>>::iterator it,
                                      std::string ended_by);
  static void Close(const Entry& entry);
  // Counts a session that ended (closed, expired, taken over) and its life.
  void CountEnded(const Entry& entry, SessionEvent why) const;
  // Under mutex_: "expires in 12 s" or "held by 2 call(s)", for messages.
  std::string LeaseStateLocked(const Entry& entry) const;
  // The lease thread: closes sessions idle for session_lease.
  void ExpireIdleSessions();
  // The camera a CreateSession request names (NotFound), or null for an
  // image session (InvalidArgument for a half-given image size).
  absl::StatusOr<const ManagedCamera*> CameraOf(const v1::CreateSessionRequest& request) const;

  const ServiceContext context_;
  const CalibrationServiceOptions options_;
  mutable std::mutex mutex_;
  // Handlers hold an Entry while they use it, so closing never pulls a
  // session from under a running call.
  std::map<std::string, std::shared_ptr<Entry>> sessions_;
  std::map<const ManagedCamera*, std::string> busy_cameras_;  // camera -> session id
  int pending_ = 0;                   // sessions being created (counted against max_sessions)
  image::MemoryBudget image_memory_;  // shared by every session's AddImage
  bool stopping_ = false;
  int64_t leases_checked_at_ns_ = -1;
  // Wakes the lease thread (on options_.clock) when a lease may end sooner.
  std::unique_ptr<drivers::Clock::Waiter> lease_waiter_;
  std::thread lease_thread_;
};

}  // namespace iris::service
