#include "iris/server/camera_service.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "auth.h"
#include "frame_encoding.h"
#include "frame_streams.h"
#include "log.h"
#include "metrics.h"
#include "proto_convert.h"
#include "status.h"
#include "stream_watchdog.h"

namespace iris::service {
namespace {

// How often a waiting frame call looks whether its client went away.
constexpr absl::Duration kPollInterval = absl::Milliseconds(100);
constexpr double kDefaultGrabTimeoutS = 5;
constexpr double kMaxGrabTimeoutS = 3600;
constexpr double kMinMaxFps = 0.01;  // StreamFramesRequest.max_fps, when set

// Lets through at most `max_fps` frames per second (0: all), judged by the
// frames' own timestamps so that delivery jitter does not count. A frame up
// to 1/8 period early passes; falling behind never causes a burst.
class RateCap {
 public:
  explicit RateCap(double max_fps) : period_ns_(max_fps > 0 ? int64_t(1e9 / max_fps) : 0) {}

  bool Admit(int64_t timestamp_ns) {
    if (period_ns_ == 0) return true;
    if (started_ && timestamp_ns < next_due_ns_ - period_ns_ / 8) return false;
    next_due_ns_ = !started_ || next_due_ns_ + period_ns_ < timestamp_ns
                       ? timestamp_ns + period_ns_
                       : next_due_ns_ + period_ns_;
    started_ = true;
    return true;
  }

 private:
  const int64_t period_ns_;
  int64_t next_due_ns_ = 0;
  bool started_ = false;
};

// A closed queue: the camera's stream ended (lost and not reopened, or irisd
// stopping), or the undistortion cannot go on.
grpc::Status ShuttingDownStatus() {
  return grpc::Status(grpc::StatusCode::UNAVAILABLE, "irisd is shutting down");
}

grpc::Status StreamEnded(const ManagedCamera& camera, const absl::Status& reason) {
  if (absl::IsFailedPrecondition(reason) || absl::IsInternal(reason)) return ToGrpcStatus(reason);
  return grpc::Status(
      grpc::StatusCode::UNAVAILABLE,
      fmt::format("the frames of camera {} ended: {}", camera.id, std::string(reason.message())));
}

}  // namespace

CameraServiceImpl::CameraServiceImpl(ServiceContext context, CameraServiceOptions options)
    : context_(std::move(context)),
      clock_(options.clock ? options.clock : drivers::MonotonicClock()),
      streams_(std::make_unique<FrameStreams>(options.max_streams_per_camera,
                                              options.stream_queue_frames,
                                              options.max_streams_per_client)),
      watchdog_(std::make_unique<StreamWatchdog>(clock_, options.stream_idle_timeout)) {}

CameraServiceImpl::~CameraServiceImpl() = default;

std::optional<geometry::Camera> CameraServiceImpl::CalibrationOf(
    const ManagedCamera& camera) const {
  if (!context_.current_calibration) return std::nullopt;
  return context_.current_calibration(camera);
}

void CameraServiceImpl::Describe(const ManagedCamera& camera, v1::Camera* out) const {
  out->set_id(camera.id);
  out->set_uri(camera.uri);
  out->set_backend(camera.info.backend);
  out->set_model(camera.info.model);
  out->set_serial(camera.info.serial);
  for (const auto& format : camera.info.formats) *out->add_formats() = ToProto(format);
  const drivers::GrabberStats stats = camera.grabber->Stats();
  out->set_connected(stats.connected);
  out->set_calibrated(CalibrationOf(camera).has_value());
}

grpc::Status CameraServiceImpl::ListCameras(grpc::ServerContext* context,
                                            const v1::ListCamerasRequest* request,
                                            v1::ListCamerasResponse* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  for (const auto& camera : context_.cameras->cameras()) Describe(*camera, response->add_cameras());
  return grpc::Status::OK;
}

grpc::Status CameraServiceImpl::GetCamera(grpc::ServerContext* context,
                                          const v1::GetCameraRequest* request,
                                          v1::CameraDescription* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  Describe(**camera, response->mutable_camera());
  const drivers::Grabber& grabber = *(*camera)->grabber;
  for (const auto& control : grabber.Controls()) {
    auto value = grabber.GetControl(control.name);
    *response->add_controls() = ToProto(control, value.ok() ? *value : control.default_value);
  }
  const drivers::GrabberStats stats = grabber.Stats();
  auto* out = response->mutable_statistics();
  out->set_frames_grabbed(stats.frames_grabbed);
  out->set_frames_missed(stats.frames_missed);
  out->set_reconnects(stats.reconnects);
  out->set_fps(stats.fps);
  out->set_subscribers(int(grabber.SubscriberCount()));
  out->set_streams(streams_->Streams(**camera));
  for (const std::string& control : stats.controls_not_restored) {
    out->add_controls_not_restored(control);
  }
  return grpc::Status::OK;
}

grpc::Status CameraServiceImpl::SetControl(grpc::ServerContext* context,
                                           const v1::SetControlRequest* request,
                                           v1::Control* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  drivers::Grabber& grabber = *(*camera)->grabber;
  if (auto s = grabber.SetControl(request->name(), request->value()); !s.ok()) {
    return ToGrpcStatus(s);
  }
  for (const auto& control : grabber.Controls()) {
    if (control.name != request->name()) continue;
    auto value = grabber.GetControl(control.name);
    *response = ToProto(control, value.ok() ? *value : request->value());
  }
  return grpc::Status::OK;
}

absl::StatusOr<FrameSubscription> CameraServiceImpl::Subscribe(const ManagedCamera& camera,
                                                               const FrameSpec& spec,
                                                               std::string_view client,
                                                               bool stream) {
  const Subscriber subscriber{.client = client, .stream = stream};
  if (!spec.undistort) return streams_->SubscribeRaw(camera, subscriber, spec);
  const std::optional<geometry::Camera> lens = CalibrationOf(camera);
  if (!lens) {
    return absl::FailedPreconditionError(
        fmt::format("camera {} has no calibration; run a calibration session first", camera.id));
  }
  const std::array<int, 2> size = OutputSize(spec, lens->width, lens->height);
  return streams_->SubscribeUndistorted(camera, subscriber,
                                        {*lens, size[0], size[1], spec.balance, spec.format}, spec);
}

absl::Status CameraServiceImpl::ToMessage(const drivers::Frame& frame,
                                          const FrameSubscription& subscription,
                                          v1::Frame* out) const {
  // Made once per frame for every stream that asks for the same thing.
  absl::StatusOr<std::shared_ptr<const v1::Frame>> message =
      subscription.encoded().MessageOf(frame);
  if (!message.ok()) return message.status();
  *out = **message;
  return absl::OkStatus();
}

grpc::Status CameraServiceImpl::GrabFrame(grpc::ServerContext* context,
                                          const v1::GrabFrameRequest* request,
                                          v1::Frame* response) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  auto spec = ParseFrameOptions(request->options());
  if (!spec.ok()) return ToGrpcStatus(spec.status());
  const double timeout_s = request->timeout_s() == 0 ? kDefaultGrabTimeoutS : request->timeout_s();
  if (!(timeout_s > 0 && timeout_s <= kMaxGrabTimeoutS)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        fmt::format("timeout_s = {}: expected 0 < timeout_s <= {} (0: {} s)",
                                    request->timeout_s(), kMaxGrabTimeoutS, kDefaultGrabTimeoutS));
  }
  auto subscription = Subscribe(**camera, *spec, context->peer(), /*stream=*/false);
  if (!subscription.ok()) return ToGrpcStatus(subscription.status());

  // On the steady clock: a wall clock set back must not hold the call, nor
  // one set forward end it.
  const int64_t deadline_ns = clock_->DeadlineNs(absl::Seconds(timeout_s));
  while (!context->IsCancelled() && !context_.ShuttingDown()) {
    const absl::Duration left = absl::Nanoseconds(deadline_ns - clock_->NowNs());
    if (left <= absl::ZeroDuration()) break;
    absl::StatusOr<drivers::Frame> frame =
        subscription->queue().Next(std::min(left, kPollInterval));
    if (absl::IsDeadlineExceeded(frame.status())) continue;
    if (!frame.ok()) return StreamEnded(**camera, frame.status());
    if (auto s = ToMessage(*frame, *subscription, response); !s.ok()) {
      return ToGrpcStatus(s);
    }
    response->set_sent_timestamp_ns(drivers::MonotonicNowNs());
    return grpc::Status::OK;
  }
  if (context->IsCancelled()) return grpc::Status::CANCELLED;
  if (context_.ShuttingDown()) return ShuttingDownStatus();
  const drivers::GrabberStats stats = (*camera)->grabber->Stats();
  if (!stats.connected) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                        fmt::format("camera {} is lost; irisd keeps reopening it ({} so far)",
                                    (*camera)->id, stats.reconnects));
  }
  return grpc::Status(
      grpc::StatusCode::DEADLINE_EXCEEDED,
      fmt::format("no frame from camera {} within {} s (it delivers {:.1f} fps; in trigger mode "
                  "write 1 to trigger_software)",
                  (*camera)->id, timeout_s, stats.fps));
}

grpc::Status CameraServiceImpl::StreamFrames(grpc::ServerContext* context,
                                             const v1::StreamFramesRequest* request,
                                             grpc::ServerWriter<v1::Frame>* writer) {
  if (auto s = CheckCall(*context_.auth, *context, *request); !s.ok()) return s;
  auto camera = context_.cameras->Find(request->camera_id());
  if (!camera.ok()) return ToGrpcStatus(camera.status());
  auto spec = ParseFrameOptions(request->options());
  if (!spec.ok()) return ToGrpcStatus(spec.status());
  const double max_fps = request->max_fps();
  if (!(max_fps == 0 || (max_fps >= kMinMaxFps && std::isfinite(max_fps)))) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        fmt::format("max_fps = {}: expected 0 (as the camera) or a rate of at "
                                    "least {} frames per second",
                                    max_fps, kMinMaxFps));
  }

  auto subscription = Subscribe(**camera, *spec, context->peer(), /*stream=*/true);
  if (!subscription.ok()) return ToGrpcStatus(subscription.status());
  const std::unique_ptr<StreamWatchdog::Watch> watch = watchdog_->Add(context);
  const std::string client = context->peer();  // "unknown" once cancelled
  StreamMetrics* const metrics =
      context_.metrics != nullptr ? context_.metrics->StreamsOf(**camera) : nullptr;
  const StreamMetrics::Client counted(metrics);

  // The queue holds the newest frame (or --stream-queue-frames): while Write
  // blocks on a slow client, newer frames displace older ones there
  // (counted), and nothing else piles up.
  RateCap cap(max_fps);
  uint64_t queue_dropped = 0;     // subscription->queue().dropped() last reported
  uint64_t upstream_dropped = 0;  // likewise upstream_dropped()
  uint64_t skipped = 0;           // by the cap or unreadable, since the last message
  v1::Frame message;
  while (!context->IsCancelled()) {
    if (context_.ShuttingDown()) return ShuttingDownStatus();
    // The drops as of this frame, read with it: read after the encoding
    // instead, they would count frames newer than it (a slow encode, as under
    // ASan, made a max_fps stream report 3 dropped in a sequence gap of 3).
    uint64_t queue_now = 0;
    absl::StatusOr<drivers::Frame> frame = subscription->queue().Next(kPollInterval, &queue_now);
    if (absl::IsDeadlineExceeded(frame.status())) continue;  // e.g. reconnecting
    if (!frame.ok()) return StreamEnded(**camera, frame.status());
    const uint64_t upstream_now = subscription->upstream_dropped();
    if (!cap.Admit(frame->host_timestamp_ns)) {
      ++skipped;
      continue;
    }
    message.Clear();
    if (!ToMessage(*frame, *subscription, &message).ok()) {
      ++skipped;  // a corrupt camera frame (MJPEG): skip it, as if the camera had
      continue;
    }
    message.set_dropped_before(queue_now - queue_dropped + upstream_now - upstream_dropped +
                               skipped);
    queue_dropped = queue_now;
    upstream_dropped = upstream_now;
    skipped = 0;
    message.set_sent_timestamp_ns(drivers::MonotonicNowNs());
    watch->BeginWrite();
    const bool written = writer->Write(message);
    watch->EndWrite();
    if (!written) break;  // the client went away, or took nothing for too long
    if (metrics != nullptr) metrics->FrameSent(message.ByteSizeLong(), message.dropped_before());
  }
  if (watch->TimedOut()) {
    // The client reads nothing, so it sees the call cancelled; this is for
    // the log, and for a client that reads again before the reset reaches it.
    const std::string why = fmt::format(
        "the stream of camera {} to {} ended: its client took no frame for {} "
        "(--stream-idle-timeout)",
        (*camera)->id, Echo(client), absl::FormatDuration(watchdog_->idle_timeout()));
    LogLine(LogLevel::kWarning, why, *camera);
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, why);
  }
  return grpc::Status::OK;
}

}  // namespace iris::service
