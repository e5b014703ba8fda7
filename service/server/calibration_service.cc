#include "iris/server/calibration_service.h"

#include <fmt/format.h>

#include <iostream>
#include <random>

#include "auth.h"
#include "calibration_convert.h"
#include "iris/server/current_calibration.h"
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

}  // namespace

CalibrationServiceImpl::~CalibrationServiceImpl() {
  std::map<std::string, std::shared_ptr<Entry>> sessions;
  {
    std::lock_guard lock(mutex_);
    sessions.swap(sessions_);
    busy_cameras_.clear();
  }
  for (auto& [id, entry] : sessions) {
    entry->session->Close();
    if (entry->feed) entry->feed->Stop();
  }
}

absl::StatusOr<std::shared_ptr<CalibrationServiceImpl::Entry>> CalibrationServiceImpl::Find(
    const std::string& session_id) const {
  if (absl::Status s = CheckIdLength("session id", session_id); !s.ok()) return s;
  std::lock_guard lock(mutex_);
  const auto it = sessions_.find(session_id);
  if (it == sessions_.end()) {
    return absl::NotFoundError(
        fmt::format("no calibration session '{}' (closed, or never created); {} session(s) open",
                    Echo(session_id), sessions_.size()));
  }
  return it->second;
}

// A session slot (counted against max_sessions) and, for a camera session,
// the camera, held while the session is being made. Destroyed before Commit,
// it gives both back; Commit turns the slot into the session `id`, and the
// camera stays busy until the session is closed.
class CalibrationServiceImpl::Reservation {
 public:
  // FailedPrecondition when `camera` already has a session, ResourceExhausted
  // when max_sessions are open or being made.
  static absl::StatusOr<std::unique_ptr<Reservation>> Take(CalibrationServiceImpl* service,
                                                           const ManagedCamera* camera,
                                                           const std::string& id) {
    std::lock_guard lock(service->mutex_);
    if (camera != nullptr) {
      if (const auto it = service->busy_cameras_.find(camera); it != service->busy_cameras_.end()) {
        return absl::FailedPreconditionError(
            fmt::format("camera {} already has calibration session {}: close it first", camera->id,
                        it->second));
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
    std::lock_guard lock(service_->mutex_);
    service_->sessions_[entry->id] = std::move(entry);
    --service_->pending_;
    committed_ = true;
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
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<session::SessionOptions> options = SessionOptionsOf(*request);
  if (!options.ok()) return ToGrpcStatus(options.status());
  absl::StatusOr<const ManagedCamera*> camera = CameraOf(*request);
  if (!camera.ok()) return ToGrpcStatus(camera.status());

  const std::string id = NewSessionId();
  absl::StatusOr<std::unique_ptr<Reservation>> reservation = Reservation::Take(this, *camera, id);
  if (!reservation.ok()) return ToGrpcStatus(reservation.status());
  if (grpc::Status s = SizeSession(*camera, *request, options_.first_frame_timeout, &*options);
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::unique_ptr<session::CalibrationSession>> created =
      session::CalibrationSession::Create(*options);
  if (!created.ok()) return ToGrpcStatus(created.status());

  auto entry = std::make_shared<Entry>();
  entry->id = id;
  entry->camera = *camera;
  entry->session = std::move(*created);
  if (*camera != nullptr) {
    entry->feed = session::CameraFeed::Start(entry->session, (*camera)->grabber.get());
  }
  (*reservation)->Commit(std::move(entry));
  std::cerr << fmt::format("irisd: calibration session {} on {} ({}x{}, {} views wanted)\n", id,
                           *camera != nullptr ? (*camera)->id : "uploaded images", options->width,
                           options->height, options->target_views);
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
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  const std::shared_ptr<session::CalibrationSession> session = (*entry)->session;
  entry->reset();  // hold the session only: closing may free the rest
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
    if (progress.state == session::SessionState::kClosed) return grpc::Status::OK;
  }
  return GrpcError(grpc::StatusCode::CANCELLED, "the watch was cancelled");
}

grpc::Status CalibrationServiceImpl::Capture(grpc::ServerContext* context,
                                             const v1::CaptureRequest* request,
                                             v1::ViewEvent* response) {
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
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
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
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
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  absl::StatusOr<session::SolveOutput> solved = (*entry)->session->Solve();
  if (!solved.ok()) return ToGrpcStatus(solved.status());
  const session::SessionOptions& options = (*entry)->session->options();
  *response = ToProto(*solved, options.serial, options.camera_id);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::Commit(grpc::ServerContext* context,
                                            const v1::CommitRequest* request,
                                            v1::Calibration* response) {
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  absl::StatusOr<store::StoredCalibration> stored = (*entry)->session->Commit(context_.store);
  if (!stored.ok()) return ToGrpcStatus(stored.status());
  std::cerr << fmt::format("irisd: session {} committed {} version {} ({})\n", (*entry)->id,
                           store::KeyName(stored->key), stored->version, stored->file);
  *response = ToProto(*stored);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::CloseSession(grpc::ServerContext* context,
                                                  const v1::CloseSessionRequest* request,
                                                  v1::CloseSessionResponse* /*response*/) {
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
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
    entry = it->second;
    sessions_.erase(it);
    if (entry->camera != nullptr) busy_cameras_.erase(entry->camera);
  }
  entry->session->Close();
  if (entry->feed) entry->feed->Stop();
  std::cerr << fmt::format("irisd: calibration session {} closed\n", entry->id);
  return grpc::Status::OK;
}

}  // namespace iris::service
