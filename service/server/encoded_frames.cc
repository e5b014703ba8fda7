#include "encoded_frames.h"

#include <algorithm>
#include <thread>
#include <utility>

namespace iris::service {

EncoderSlots::EncoderSlots(int slots) : slots_(std::max(1, slots)) {}

int EncoderSlots::DefaultSlots() {
  return std::max(1, int(std::thread::hardware_concurrency()) - 1);
}

std::unique_ptr<EncoderSlots::Held> EncoderSlots::Acquire() {
  std::unique_lock lock(mutex_);
  const uint64_t ticket = next_ticket_++;
  freed_.wait(lock, [&] { return ticket == serving_ticket_ && in_use_ < slots_; });
  ++serving_ticket_;
  ++in_use_;
  lock.unlock();
  // The next ticket may go ahead too while slots are left.
  freed_.notify_all();
  return std::make_unique<Held>(this);
}

void EncoderSlots::Release() {
  {
    std::lock_guard lock(mutex_);
    --in_use_;
  }
  freed_.notify_all();
}

EncodedFrames::EncodedFrames(const FrameSpec& spec,
                             std::shared_ptr<const calib::UndistortMap> undistort_map,
                             EncoderSlots* slots)
    : spec_(spec), undistort_map_(std::move(undistort_map)), slots_(slots) {}

uint64_t EncodedFrames::encodes() const {
  std::lock_guard lock(mutex_);
  return encodes_;
}

absl::StatusOr<std::shared_ptr<const v1::Frame>> EncodedFrames::MessageOf(
    const drivers::Frame& frame) {
  const FrameId id{frame.sequence, frame.host_timestamp_ns};
  std::unique_lock lock(mutex_);
  // One message in the making at a time: a stream with the same frame
  // shares it, one with another frame makes its own after it.
  while (true) {
    if (have_latest_ && latest_id_ == id) return latest_;
    if (!making_) break;
    made_.wait(lock);
  }
  making_ = true;
  lock.unlock();
  absl::StatusOr<std::shared_ptr<const v1::Frame>> message = Make(frame);
  lock.lock();
  making_ = false;
  // A stream behind the others (its frame older than the one kept) must not
  // make the newer frame be encoded again.
  if (message.ok() && (!have_latest_ || id.host_timestamp_ns >= latest_id_.host_timestamp_ns)) {
    have_latest_ = true;
    latest_id_ = id;
    latest_ = *message;
  }
  if (message.ok()) ++encodes_;
  lock.unlock();
  made_.notify_all();
  return message;
}

absl::StatusOr<std::shared_ptr<const v1::Frame>> EncodedFrames::Make(
    const drivers::Frame& frame) const {
  auto message = std::make_shared<v1::Frame>();
  {
    const std::unique_ptr<EncoderSlots::Held> slot = slots_->Acquire();
    // Undistorted frames come converted and at their output size.
    absl::StatusOr<drivers::Frame> prepared =
        undistort_map_ != nullptr ? frame : PrepareFrame(frame, spec_);
    if (!prepared.ok()) return prepared.status();
    if (absl::Status s = EncodeFrame(*prepared, spec_, message.get()); !s.ok()) return s;
  }
  if (undistort_map_ != nullptr) {
    const auto params = undistort_map_->output().Params();  // pinhole: fx fy cx cy
    message->set_undistorted(true);
    for (double value : {params[0], 0.0, params[2], 0.0, params[1], params[3], 0.0, 0.0, 1.0}) {
      message->add_new_camera_matrix(value);
    }
  }
  return std::shared_ptr<const v1::Frame>(std::move(message));
}

}  // namespace iris::service
