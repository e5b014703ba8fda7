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

grpc::Status Error(grpc::StatusCode code, std::string message) {
  return grpc::Status(code, std::move(message));
}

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
  std::lock_guard lock(mutex_);
  const auto it = sessions_.find(session_id);
  if (it == sessions_.end()) {
    return absl::NotFoundError(
        fmt::format("no calibration session '{}' (closed, or never created); {} session(s) open",
                    session_id, sessions_.size()));
  }
  return it->second;
}

grpc::Status CalibrationServiceImpl::CreateSession(grpc::ServerContext* context,
                                                   const v1::CreateSessionRequest* request,
                                                   v1::Session* response) {
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<geometry::TargetSpec> target = TargetFromProto(request->target());
  if (!target.ok()) return ToGrpcStatus(target.status());
  absl::StatusOr<calib::CalibrationOptions> calibration = OptionsFromProto(request->options());
  if (!calibration.ok()) return ToGrpcStatus(calibration.status());
  const int target_views =
      request->target_views() == 0 ? kDefaultTargetViews : request->target_views();
  if (target_views < kMinViews || target_views > kMaxTargetViews) {
    return Error(grpc::StatusCode::INVALID_ARGUMENT,
                 fmt::format("target_views {}: expected {}..{} (0 for {})", target_views, kMinViews,
                             kMaxTargetViews, kDefaultTargetViews));
  }

  session::SessionOptions options;
  options.target = *target;
  options.calibration = *calibration;
  options.auto_capture = !request->has_auto_capture() || request->auto_capture();
  options.target_views = target_views;
  options.min_views = kMinViews;
  options.max_views = kMaxTargetViews;

  const ManagedCamera* camera = nullptr;
  if (!request->camera_id().empty()) {
    absl::StatusOr<ManagedCamera*> found = context_.cameras->Find(request->camera_id());
    if (!found.ok()) return ToGrpcStatus(found.status());
    camera = *found;
  } else if (request->width() < 0 || request->height() < 0 ||
             (request->width() == 0) != (request->height() == 0)) {
    return Error(grpc::StatusCode::INVALID_ARGUMENT,
                 fmt::format("image size {}x{}: give both (positive) or neither", request->width(),
                             request->height()));
  }

  const std::string id = NewSessionId();
  {
    std::lock_guard lock(mutex_);
    if (camera != nullptr) {
      if (const auto it = busy_cameras_.find(camera); it != busy_cameras_.end()) {
        return Error(grpc::StatusCode::FAILED_PRECONDITION,
                     fmt::format("camera {} already has calibration session {}: close it first",
                                 camera->id, it->second));
      }
    }
    if (int(sessions_.size()) + pending_ >= options_.max_sessions) {
      return Error(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   fmt::format("{} calibration sessions are open, the most this irisd holds: "
                               "close one first",
                               sessions_.size()));
    }
    if (camera != nullptr) busy_cameras_[camera] = id;
    ++pending_;
  }
  // From here on, any failure releases the camera and the slot.
  auto release = [&] {
    std::lock_guard lock(mutex_);
    if (camera != nullptr) busy_cameras_.erase(camera);
    --pending_;
  };

  if (camera != nullptr) {
    // One frame first: the session's image size, and proof the camera works.
    std::shared_ptr<drivers::FrameQueue> queue = camera->grabber->Subscribe();
    absl::StatusOr<drivers::Frame> frame = queue->Next(options_.first_frame_timeout);
    if (!frame.ok()) {
      release();
      return Error(grpc::StatusCode::UNAVAILABLE,
                   fmt::format("camera {} delivered no frame: {}", camera->id,
                               std::string(frame.status().message())));
    }
    options.width = frame->width;
    options.height = frame->height;
    options.serial = SerialOf(*camera);
    options.camera_id = camera->id;
  } else {
    options.width = request->width();
    options.height = request->height();
    options.serial = request->serial();
  }

  absl::StatusOr<std::unique_ptr<session::CalibrationSession>> created =
      session::CalibrationSession::Create(options);
  if (!created.ok()) {
    release();
    return ToGrpcStatus(created.status());
  }
  auto entry = std::make_shared<Entry>();
  entry->id = id;
  entry->camera = camera;
  entry->session = std::move(*created);
  if (camera != nullptr)
    entry->feed = session::CameraFeed::Start(entry->session, camera->grabber.get());
  {
    std::lock_guard lock(mutex_);
    sessions_[id] = entry;
    --pending_;
  }
  std::cerr << fmt::format("irisd: calibration session {} on {} ({}x{}, {} views wanted)\n", id,
                           camera != nullptr ? camera->id : "uploaded images", options.width,
                           options.height, target_views);
  response->set_session_id(id);
  response->set_camera_id(camera != nullptr ? camera->id : "");
  response->set_width(options.width);
  response->set_height(options.height);
  response->set_serial(options.serial);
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
      return Error(grpc::StatusCode::UNAVAILABLE, "irisd is shutting down");
    const session::SessionProgress progress = session->WaitForChange(sent, absl::Milliseconds(100));
    if (progress.revision == sent) continue;
    if (!writer->Write(ToProto(progress))) break;
    sent = progress.revision;
    if (progress.state == session::SessionState::kClosed) return grpc::Status::OK;
  }
  return Error(grpc::StatusCode::CANCELLED, "the watch was cancelled");
}

grpc::Status CalibrationServiceImpl::Capture(grpc::ServerContext* context,
                                             const v1::CaptureRequest* request,
                                             v1::ViewEvent* response) {
  if (auto s = CheckToken(*context_.auth, *context); !s.ok()) return s;
  absl::StatusOr<std::shared_ptr<Entry>> entry = Find(request->session_id());
  if (!entry.ok()) return ToGrpcStatus(entry.status());
  if (!(*entry)->feed) {
    return Error(grpc::StatusCode::FAILED_PRECONDITION,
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
    return Error(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        fmt::format("image '{}' is {} bytes; at most {} ({} MiB) are accepted", request->name(),
                    bytes.size(), options_.max_image_bytes, options_.max_image_bytes >> 20));
  }
  std::string name = request->name();
  if (name.empty()) {
    const session::SessionProgress progress = (*entry)->session->Progress();
    name = fmt::format("image {}", progress.views_accepted + progress.views_rejected + 1);
  }
  absl::StatusOr<session::ViewEvent> event = (*entry)->session->AddEncodedImage(
      {reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()}, std::move(name));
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
  std::shared_ptr<Entry> entry;
  {
    std::lock_guard lock(mutex_);
    const auto it = sessions_.find(request->session_id());
    if (it == sessions_.end()) {
      return Error(grpc::StatusCode::NOT_FOUND,
                   fmt::format("no calibration session '{}' (closed, or never created)",
                               request->session_id()));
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
