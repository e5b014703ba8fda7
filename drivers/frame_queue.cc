#include "iris/drivers/frame_queue.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <utility>

namespace iris::drivers {

FrameQueue::FrameQueue(SubscriptionOptions options) : options_(options) {}

absl::StatusOr<Frame> FrameQueue::Next(absl::Duration timeout, uint64_t* dropped_so_far) {
  std::unique_lock lock(mutex_);
  const auto ready = [this] { return !frames_.empty() || is_closed_; };
  if (timeout == absl::InfiniteDuration()) {
    ready_.wait(lock, ready);
  } else {
    ready_.wait_for(lock, absl::ToChronoNanoseconds(std::max(timeout, absl::ZeroDuration())),
                    ready);
  }
  if (!frames_.empty()) {
    Frame frame = std::move(frames_.front());
    frames_.pop_front();
    ++delivered_;
    if (dropped_so_far != nullptr) *dropped_so_far = dropped_.load();
    return frame;
  }
  if (is_closed_) return closed_;
  return absl::DeadlineExceededError(
      fmt::format("no frame within {}", absl::FormatDuration(timeout)));
}

size_t FrameQueue::size() const {
  std::lock_guard lock(mutex_);
  return frames_.size();
}

void FrameQueue::Push(Frame frame) {
  const size_t capacity =
      options_.policy == QueuePolicy::kLatestFrame ? 1 : std::max<size_t>(options_.capacity, 1);
  {
    std::lock_guard lock(mutex_);
    if (is_closed_) return;
    while (frames_.size() >= capacity) {
      frames_.pop_front();
      ++dropped_;
    }
    frames_.push_back(std::move(frame));
  }
  ready_.notify_one();
}

void FrameQueue::Close(absl::Status reason) {
  {
    std::lock_guard lock(mutex_);
    // The first reason is the one consumers need (a lost camera, not the
    // Stop that followed).
    if (is_closed_) return;
    is_closed_ = true;
    closed_ = reason.ok() ? absl::CancelledError("the frame queue was closed") : std::move(reason);
  }
  ready_.notify_all();
}

std::shared_ptr<FrameQueue> FrameFanout::Subscribe(SubscriptionOptions options) {
  auto queue = std::make_shared<FrameQueue>(options);
  std::lock_guard lock(mutex_);
  if (ended_) {
    queue->Close(end_status_);
  } else {
    subscribers_.push_back(queue);
  }
  return queue;
}

size_t FrameFanout::SubscriberCount() const {
  std::lock_guard lock(mutex_);
  return subscribers_.size();
}

void FrameFanout::Publish(const Frame& frame) {
  std::lock_guard lock(mutex_);
  std::erase_if(subscribers_, [&frame](const std::weak_ptr<FrameQueue>& subscriber) {
    std::shared_ptr<FrameQueue> queue = subscriber.lock();
    if (queue == nullptr) return true;
    queue->Push(frame);
    return false;
  });
}

void FrameFanout::CloseAll(const absl::Status& reason) {
  std::lock_guard lock(mutex_);
  if (!ended_) {
    ended_ = true;
    end_status_ = reason;
  }
  for (const std::weak_ptr<FrameQueue>& subscriber : subscribers_) {
    if (std::shared_ptr<FrameQueue> queue = subscriber.lock()) queue->Close(end_status_);
  }
  subscribers_.clear();
}

}  // namespace iris::drivers
