#include "undistorted_feed.h"

#include <fmt/format.h>

#include <algorithm>
#include <string>
#include <utility>

#include "iris/drivers/convert.h"

namespace iris::service {
namespace {

// How often the thread looks at stopping_ while the camera is silent.
constexpr absl::Duration kPollInterval = absl::Milliseconds(100);

// Threads sharing each frame's rows: the feed's own and one helper where
// there are cores for it (bench/undistort_bench.cc times a frame).
int ApplyThreads() { return std::clamp(int(std::thread::hardware_concurrency()) / 2, 1, 4); }

bool IsGrey(drivers::PixelFormat format) {
  return format == drivers::PixelFormat::kMono8 || format == drivers::PixelFormat::kMono16;
}

}  // namespace

UndistortedFeed::UndistortedFeed(drivers::Grabber* grabber,
                                 std::shared_ptr<const calib::UndistortMap> map,
                                 std::optional<drivers::PixelFormat> format, std::string camera_id)
    : map_(std::move(map)),
      format_(format),
      camera_id_(std::move(camera_id)),
      pool_(drivers::BufferPool::Create(8)),
      input_(grabber->Subscribe({drivers::QueuePolicy::kLatestFrame})) {
  thread_ = std::thread([this] { Run(); });
}

UndistortedFeed::~UndistortedFeed() {
  stopping_ = true;
  input_->Close(absl::OkStatus());  // wakes the thread's Next at once
  thread_.join();
  fanout_.CloseAll(
      absl::CancelledError(fmt::format("the undistortion of camera {} stopped", camera_id_)));
}

std::shared_ptr<drivers::FrameQueue> UndistortedFeed::Subscribe(
    drivers::SubscriptionOptions options) {
  return fanout_.Subscribe(options);
}

void UndistortedFeed::Run() {
  const geometry::Camera& source = map_->source();
  const calib::UndistortApplyOptions apply{.threads = ApplyThreads(), .pool = pool_.get()};
  while (!stopping_) {
    absl::StatusOr<drivers::Frame> frame = input_->Next(kPollInterval);
    if (absl::IsDeadlineExceeded(frame.status())) continue;
    if (!frame.ok()) {
      if (!stopping_) fanout_.CloseAll(frame.status());  // the camera's stream ended
      return;
    }
    if (frame->width != source.width || frame->height != source.height) {
      fanout_.CloseAll(absl::FailedPreconditionError(fmt::format(
          "camera {} streams {}x{} but its calibration is for {}x{}; calibrate it at this size",
          camera_id_, frame->width, frame->height, source.width, source.height)));
      return;
    }
    const drivers::PixelFormat format = format_.value_or(
        IsGrey(frame->format) ? drivers::PixelFormat::kMono8 : drivers::PixelFormat::kBgr8);
    absl::StatusOr<drivers::Frame> converted =
        format == drivers::PixelFormat::kMono8 ? drivers::ToMono8(*frame) : drivers::ToBgr8(*frame);
    if (!converted.ok()) continue;  // a corrupt frame (e.g. MJPEG): skip it, as the camera did
    absl::StatusOr<drivers::Frame> undistorted = map_->Apply(*converted, apply);
    if (!undistorted.ok()) {
      fanout_.CloseAll(absl::InternalError(fmt::format(
          "undistorting camera {}: {}", camera_id_, std::string(undistorted.status().message()))));
      return;
    }
    fanout_.Publish(*undistorted);
  }
}

}  // namespace iris::service
