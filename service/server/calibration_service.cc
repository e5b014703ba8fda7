#include "iris/server/calibration_service.h"

#include <fmt/format.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

#include "auth.h"
#include "calibration_convert.h"
#include "iris/drivers/clock.h"
#include "iris/server/current_calibration.h"
#include "log.h"
#include "metrics.h"
#include "status.h"

namespace iris::service {
namespace {

constexpr int kDefaultTargetViews = 15;
constexpr int kMinViews = 3;
constexpr int kMaxTargetViews = 200;

std::string NewSessionId() {
  static std::mutex mutex;
  static std::mt19937_64 random{std::random_device{}()};
  std::lock_guard lock(mutex);
  return fmt::format("{:016x}", random());
}

int64_t LeaseEndNs(int64_t idle_since_ns, absl::Duration lease) {
  const int64_t lease_ns = absl::ToInt64Nanoseconds(lease);
  return idle_since_ns > std::numeric_limits<int64_t>::max() - lease_ns
             ? std::numeric_limits<int64_t>::max()
             : idle_since_ns + lease_ns;
}

}  // namespace

CalibrationServiceImpl::CalibrationServiceImpl(ServiceContext context,
                                               CalibrationServiceOptions options)
    : context_(context),
      options_(std::move(options)),
      image_memory_(options_.image_memory_bytes),
      lease_waiter_(options_.clock->NewWaiter()) {
  lease_thread_ = std::thread([this] { ExpireIdleSessions(); });
}

CalibrationServiceImpl::~CalibrationServiceImpl() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  lease_waiter_->WakeAll();
  lease_thread_.join();
  std::map<std::string, std::shared_ptr<Entry>> sessions;
  {
    std::lock_guard lock(mutex_);
    sessions.swap(sessions_);
    busy_cameras_.clear();
  }
  for (auto& [id, entry] : sessions) Close(*entry);
}

void CalibrationServiceImpl::Close(const Entry& entry) {
  entry.session->Close();
  if (entry.feed) entry.feed->Stop();
}

void CalibrationServiceImpl::CountEnded(const Entry& entry, SessionEvent why) const {
  if (context_.metrics == nullptr) return;
  context_.metrics->Session(why);
  context_.metrics->SessionEnded(absl::Nanoseconds(drivers::MonotonicNowNs() - entry.created_ns));
}

std::shared_ptr<CalibrationServiceImpl::Entry> CalibrationServiceImpl::RemoveLocked(
    std::map<std::string, std::shared_ptr<Entry>>::iterator it, std::string ended_by) {
  std::shared_ptr<Entry> entry = std::move(it->second);
  sessions_.erase(it);
  if (entry->camera != nullptr) busy_cameras_.erase(entry->camera);
  entry->ended_by = std::move(ended_by);
  return entry;
}

std::string CalibrationServiceImpl::LeaseStateLocked(const Entry& entry) const {
  if (entry.calls > 0) {
    return fmt::format("in use by {} call(s); it expires {:.0f} s after the last one ends",
                       entry.calls, absl::ToDoubleSeconds(options_.session_lease));
  }
  const int64_t left_ns =
      LeaseEndNs(entry.idle_since_ns, options_.session_lease) - options_.clock->NowNs();
  return fmt::format("idle; it expires in {:.1f} s unless used",
                     std::max<int64_t>(left_ns, 0) / 1e9);
}

absl::StatusOr<std::shared_ptr<CalibrationServiceImpl::Entry>> CalibrationServiceImpl::Find(
    const std::string& session_id) {
  if (absl::Status s = CheckIdLength("session id", session_id); !s.ok()) return s;
  std::lock_guard lock(mutex_);
  const auto it = sessions_.find(session_id);
  if (it == sessions_.end()) {
    return absl::NotFoundError(fmt::format(
        "no calibration session '{}' (closed, expired after {:.0f} s unused, or never created); {} "
        "session(s) open",
        Echo(session_id), absl::ToDoubleSeconds(options_.session_lease), sessions_.size()));
  }
  std::shared_ptr<Entry> entry = it->second;
  ++entry->calls;
  // The handler's reference holds the lease; the lease runs again from when
  // the last call lets go.
  return std::shared_ptr<Entry>(entry.get(), [this, entry](Entry*) {
    {
      std::lock_guard release_lock(mutex_);
      if (--entry->calls == 0) entry->idle_since_ns = options_.clock->NowNs();
    }
    lease_waiter_->WakeAll();
  });
}

int64_t CalibrationServiceImpl::LeasesCheckedAtNs() const {
  std::lock_guard lock(mutex_);
  return leases_checked_at_ns_;
}

void CalibrationServiceImpl::ExpireIdleSessions() {
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    const int64_t now_ns = options_.clock->NowNs();
    leases_checked_at_ns_ = now_ns;
    int64_t next_end_ns = std::numeric_limits<int64_t>::max();
    std::vector<std::shared_ptr<Entry>> expired;
    for (auto it = sessions_.begin(); it != sessions_.end();) {
      const Entry& entry = *it->second;
      const int64_t end_ns = LeaseEndNs(entry.idle_since_ns, options_.session_lease);
      if (entry.calls > 0) {
        ++it;
      } else if (now_ns >= end_ns) {
        expired.push_back(
            RemoveLocked(it++, fmt::format("closed: unused for {:.0f} s (its lease ran out)",
                                           absl::ToDoubleSeconds(options_.session_lease))));
      } else {
        next_end_ns = std::min(next_end_ns, end_ns);
        ++it;
      }
    }
    if (expired.empty()) {
      lease_waiter_->WaitUntil(lock, next_end_ns);
      continue;
    }
    lock.unlock();
    for (const std::shared_ptr<Entry>& entry : expired) {
      Close(*entry);
      CountEnded(*entry, SessionEvent::kExpired);
      LogLine(fmt::format("calibration session {} expired ({:.0f} s unused)", entry->id,
                          absl::ToDoubleSeconds(options_.session_lease)),
              entry->camera);
    }
    lock.lock();
  }
}

// A session slot (counted against max_sessions) and, for a camera session,
// the camera, held while the session is being made. Destroyed before Commit,
// it gives both back; Commit turns the slot into the session `id`, and the
// camera stays busy until the session is closed.
class CalibrationServiceImpl::Reservation {
 public:
  // FailedPrecondition when `camera` already has a session (unless
  // `take_over`: that session is removed into *taken_over, for the caller to
  // close), ResourceExhausted when max_sessions are open or being made.
  static absl::StatusOr<std::unique_ptr<Reservation>> Take(CalibrationServiceImpl* service,
                                                           const ManagedCamera* camera,
                                                           const std::string& id, bool take_over,
                                                           std::shared_ptr<Entry>* taken_over) {
    std::lock_guard lock(service->mutex_);
    if (camera != nullptr) {
      if (const auto it = service->busy_cameras_.find(camera); it != service->busy_cameras_.end()) {
        const auto old = service->sessions_.find(it->second);
        if (old == service->sessions_.end()) {  // still being created
          return absl::FailedPreconditionError(
              fmt::format("camera {} already has calibration session {}, being created", camera->id,
                          it->second));
        }
        if (!take_over) {
          return absl::FailedPreconditionError(fmt::format(
              "camera {} already has calibration session {} ({}): close it, or take it over "
              "(CreateSession with take_over; iris calibrate --take-over)",
              camera->id, it->second, service->LeaseStateLocked(*old->second)));
        }
        *taken_over = service->RemoveLocked(old, fmt::format("taken over by session {}", id));
      }
    }
    if (int(service->sessions_.size()) + service->pending_ >= service->options_.max_sessions) {
      return absl::ResourceExhaustedError(
          fmt::format("{} calibration sessions are open, the most this irisd holds: "
                      "close one first",
                      service->sessions_.size()));
    }
    if (camera != nullptr) service->busy_cameras_[camera] = id;
    ++service->pending_;
    return std::unique_ptr<Reservation>(new Reservation(service, camera));
  }

  ~Reservation() {
    if (committed_) return;
    std::lock_guard lock(service_->mutex_);
    if (camera_ != nullptr) service_->busy_cameras_.erase(camera_);
    --service_->pending_;
  }
  Reservation(const Reservation&) = delete;
  Reservation& operator=(const Reservation&) = delete;

  void Commit(std::shared_ptr<Entry> entry) {
    {
      std::lock_guard lock(service_->mutex_);
      entry->idle_since_ns = service_->options_.clock->NowNs();
      service_->sessions_[entry->id] = std::move(entry);
      --service_->pending_;
      committed_ = true;
    }
    service_->lease_waiter_->WakeAll();
  }

 private:
  Reservation(CalibrationServiceImpl* service, const ManagedCamera* camera)
      : service_(service), camera_(camera) {}

  CalibrationServiceImpl* const service_;
  const ManagedCamera* const camera_;
  bool committed_ = false;
};

namespace {

// The options a CreateSession request asks for, except the image size,
// serial and camera id. InvalidArgument saying what is wrong.
absl::StatusOr<session::SessionOptions> SessionOptionsOf(const v1::CreateSessionRequest& request) {
  absl::StatusOr<geometry::TargetSpec> target = TargetFromProto(request.target());
  if (!target.ok()) return target.status();
  absl::StatusOr<calib::CalibrationOptions> calibration = OptionsFromProto(request.options());
  if (!calibration.ok()) return calibration.status();
  const int target_views =
      request.target_views() == 0 ? kDefaultTargetViews : request.target_views();
  if (target_views < kMinViews || target_views > kMaxTargetViews) {
    return absl::InvalidArgumentError(fmt::format("target_views {}: expected {}..{} (0 for {})",
                                                  target_views, kMinViews, kMaxTargetViews,
                                                  kDefaultTargetViews));
  }
  session::SessionOptions options;
  options.target = *target;
  options.calibration = *calibration;
  options.auto_capture = !request.has_auto_capture() || request.auto_capture();
  options.target_views = target_views;
  options.min_views = kMinViews;
  options.max_views = kMaxTargetViews;
  return options;
}

// Fills the image size, serial and camera id of `options`: from one frame of
// `camera` (also proof that it works: UNAVAILABLE when none comes within
// `timeout`), or for an image session (null camera) from the request.
grpc::Status SizeSession(const ManagedCamera* camera, const v1::CreateSessionRequest& request,
                         absl::Duration timeout, session::SessionOptions* options) {
  if (camera == nullptr) {
    // Refused now rather than at Commit, after the views were uploaded.
    if (request.serial().size() > store::kMaxSerialBytes) {
      return GrpcError(
          grpc::StatusCode::INVALID_ARGUMENT,
          fmt::format("serial '{}' is {} bytes long; serials are at most {}",
                      Echo(request.serial()), request.serial().size(), store::kMaxSerialBytes));
    }
    options->width = request.width();
    options->height = request.height();
    options->serial = request.serial();
    return grpc::Status::OK;
  }
  std::shared_ptr<drivers::FrameQueue> queue = camera->grabber->Subscribe();
  absl::StatusOr<drivers::Frame> frame = queue->Next(timeout);
  if (!frame.ok()) {
    return GrpcError(grpc::StatusCode::UNAVAILABLE,
                     fmt::format("camera {} delivered no frame: {}", camera->id,
                                 std::string(frame.status().message())));
  }
  options->width = frame->width;
  options->height = frame->height;
  options->serial = SerialOf(*camera);
  options->camera_id = camera->id;
  return grpc::Status::OK;
}

}  // namespace

absl::StatusOr<const ManagedCamera*> CalibrationServiceImpl::CameraOf(
    const v1::CreateSessionRequest& request) const {
  if (!request.camera_id().empty()) {
    absl::StatusOr<ManagedCamera*> found = context_.cameras->Find(request.camera_id());
    if (!found.ok()) return found.status();
    return *found;
  }
  if (request.width() < 0 || request.height() < 0 ||
      (request.width() == 0) != (request.height() == 0)) {
    return absl::InvalidArgumentError(fmt::format(
        "image size {}x{}: give both (positive) or neither", request.width(), request.height()));
  }
  return nullptr;
}

grpc::Status CalibrationServiceImpl::CreateSession(grpc::ServerContext* context,
                                                   const v1::CreateSessionRequest* request,
                                                   v1::Session* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<session::SessionOptions> options = SessionOptionsOf(*request);
  if (!options.ok()) return ToGrpcStatus(options.status());
  absl::StatusOr<const ManagedCamera*> camera = CameraOf(*request);
  if (!camera.ok()) return ToGrpcStatus(camera.status());

  if (request->take_over() && *camera == nullptr) {
    return GrpcError(grpc::StatusCode::INVALID_ARGUMENT,
                     "take_over needs a camera_id: image sessions hold no camera");
  }
  const std::string id = NewSessionId();
  std::shared_ptr<Entry> taken_over;
  absl::StatusOr<std::unique_ptr<Reservation>> reservation =
      Reservation::Take(this, *camera, id, request->take_over(), &taken_over);
  if (!reservation.ok()) return ToGrpcStatus(reservation.status());
  if (taken_over) {
    Close(*taken_over);
    CountEnded(*taken_over, SessionEvent::kTakenOver);
    LogLine(fmt::format("calibration session {} on {} taken over by {}", taken_over->id,
                        (*camera)->id, id),
            *camera);
  }
  if (grpc::Status s = SizeSession(*camera, *request, options_.first_frame_timeout, &*options);
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::unique_ptr<session::CalibrationSession>> created =
      session::CalibrationSession::Create(*options);
  if (!created.ok()) return ToGrpcStatus(created.status());

  auto entry = std::make_shared<Entry>();
  entry->id = id;
  entry->created_ns = drivers::MonotonicNowNs();
  entry->camera = *camera;
  entry->session = std::move(*created);
  if (*camera != nullptr) {
    entry->feed = session::CameraFeed::Start(entry->session, (*camera)->grabber.get());
  }
  (*reservation)->Commit(std::move(entry));
  if (context_.metrics != nullptr) context_.metrics->Session(SessionEvent::kCreated);
  LogLine(fmt::format("calibration session {} on {} ({}x{}, {} views wanted)", id,
                      *camera != nullptr ? (*camera)->id : "uploaded images", options->width,
                      options->height, options->target_views),
          *camera);
  response->set_session_id(id);
  response->set_camera_id(*camera != nullptr ? (*camera)->id : "");
  response->set_width(options->width);
  response->set_height(options->height);
  response->set_serial(options->serial);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::WatchSession(grpc::ServerContext* context,
                                                  const v1::WatchSessionRequest* request,
                                                  grpc::ServerWriter<v1::SessionProgress>* writer) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  // Held to the end: an open watch keeps the session's lease.
  const std::shared_ptr<session::CalibrationSession> session = (*entry)->session;
  uint64_t sent = 0;
  // Waits in short slices so that a cancelled call (or a server shutting
  // down) ends within ~0.1 s.
  while (!context->IsCancelled()) {
    if (context_.ShuttingDown())
      return GrpcError(grpc::StatusCode::UNAVAILABLE, "irisd is shutting down");
    const session::SessionProgress progress = session->WaitForChange(sent, absl::Milliseconds(100));
    if (progress.revision == sent) continue;
    if (!writer->Write(ToProto(progress))) break;
    sent = progress.revision;
    if (progress.state == session::SessionState::kClosed) {
      std::lock_guard lock(mutex_);
      if ((*entry)->ended_by.empty()) return grpc::Status::OK;
      return GrpcError(grpc::StatusCode::ABORTED, fmt::format("calibration session {} was {}",
                                                              (*entry)->id, (*entry)->ended_by));
    }
  }
  return GrpcError(grpc::StatusCode::CANCELLED, "the watch was cancelled");
}

grpc::Status CalibrationServiceImpl::Capture(grpc::ServerContext* context,
                                             const v1::CaptureRequest* request,
                                             v1::ViewEvent* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  if (!(*entry)->feed) {
    return GrpcError(grpc::StatusCode::FAILED_PRECONDITION,
                     "this session has no camera: add views with AddImage");
  }
  const double timeout_s = request->timeout_s() > 0 ? std::min(request->timeout_s(), 60.0) : 5.0;
  absl::StatusOr<session::ViewEvent> event = (*entry)->feed->CaptureNext(absl::Seconds(timeout_s));
  if (!event.ok()) return ToGrpcStatus(event.status());
  *response = ToProto(*event);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::AddImage(grpc::ServerContext* context,
                                              const v1::AddImageRequest* request,
                                              v1::ViewEvent* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request,
                         options_.max_image_bytes + kMaxSmallRequestBytes);
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  const std::string& bytes = request->image();
  if (int64_t(bytes.size()) > options_.max_image_bytes) {
    return GrpcError(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        fmt::format("image '{}' is {} bytes; at most {} ({} MiB) are accepted", request->name(),
                    bytes.size(), options_.max_image_bytes, options_.max_image_bytes >> 20));
  }
  std::string name = request->name();
  if (name.empty()) {
    const session::SessionProgress progress = (*entry)->session->Progress();
    name = fmt::format("image {}", progress.views_accepted + progress.views_rejected + 1);
  }
  // A client that gives up (deadline, cancel) or a server shutting down
  // stops the decode within a few rows.
  const session::UploadLimits limits{
      .max_pixels = options_.max_image_pixels, .budget = &image_memory_, .cancelled = [&] {
        return context->IsCancelled() || context_.ShuttingDown();
      }};
  absl::StatusOr<session::ViewEvent> event = (*entry)->session->AddEncodedImage(
      {reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()}, std::move(name), limits);
  if (!event.ok()) return ToGrpcStatus(event.status());
  *response = ToProto(*event);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::Solve(grpc::ServerContext* context,
                                           const v1::SolveRequest* request,
                                           v1::CalibrationResult* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  const int64_t start_ns = drivers::MonotonicNowNs();
  absl::StatusOr<session::SolveOutput> solved = (*entry)->session->Solve();
  if (context_.metrics != nullptr) {
    context_.metrics->SolveTook(absl::Nanoseconds(drivers::MonotonicNowNs() - start_ns));
    context_.metrics->Session(solved.ok() ? SessionEvent::kSolved : SessionEvent::kSolveFailed);
  }
  if (!solved.ok()) return ToGrpcStatus(solved.status());
  const session::SessionOptions& options = (*entry)->session->options();
  *response = ToProto(*solved, options.serial, options.camera_id);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::Commit(grpc::ServerContext* context,
                                            const v1::CommitRequest* request,
                                            v1::Calibration* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  const int64_t start_ns = drivers::MonotonicNowNs();
  absl::StatusOr<store::StoredCalibration> stored = (*entry)->session->Commit(context_.store);
  if (context_.metrics != nullptr && context_.store != nullptr) {
    context_.metrics->CommitTook(absl::Nanoseconds(drivers::MonotonicNowNs() - start_ns));
    if (stored.ok()) context_.metrics->Session(SessionEvent::kCommitted);
  }
  if (!stored.ok()) return ToGrpcStatus(stored.status());
  LogLine(fmt::format("session {} committed {} version {} ({})", (*entry)->id,
                      store::KeyName(stored->key), stored->version, stored->file),
          (*entry)->camera);
  *response = ToProto(*stored);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::CloseSession(grpc::ServerContext* context,
                                                  const v1::CloseSessionRequest* request,
                                                  v1::CloseSessionResponse* /*response*/) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  if (auto s = CheckIdLength("session id", request->session_id()); !s.ok()) {
    return ToGrpcStatus(s);
  }
  std::shared_ptr<Entry> entry;
  {
    std::lock_guard lock(mutex_);
    const auto it = sessions_.find(request->session_id());
    if (it == sessions_.end()) {
      return GrpcError(grpc::StatusCode::NOT_FOUND,
                       fmt::format("no calibration session '{}' (closed, or never created)",
                                   Echo(request->session_id())));
    }
    entry = RemoveLocked(it, "");
  }
  Close(*entry);
  CountEnded(*entry, SessionEvent::kClosed);
  LogLine(fmt::format("calibration session {} closed", entry->id), entry->camera);
  return grpc::Status::OK;
}

}  // namespace iris::service
