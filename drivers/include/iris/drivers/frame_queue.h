// Frames handed from one producer to any number of consumers, each through
// a bounded queue of its own: a slow consumer loses frames (counted) but
// never grows memory and never slows the producer or the others.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/frame.h"

namespace iris::drivers {

enum class QueuePolicy {
  kLatestFrame,  // hold only the newest frame: lowest latency (live view)
  kDropOldest,   // hold up to `capacity` frames, drop the oldest when full
};

struct SubscriptionOptions {
  QueuePolicy policy = QueuePolicy::kLatestFrame;
  size_t capacity = 4;  // kDropOldest only; kLatestFrame holds 1
};

// One consumer's queue. Thread-safe; held by the consumer, fed by a producer
// (a Grabber, or a FrameFanout's owner).
class FrameQueue {
 public:
  explicit FrameQueue(SubscriptionOptions options);

  // Blocks up to `timeout`. DeadlineExceeded when no frame came, Cancelled
  // once the queue is closed and empty, or the grabber's error (e.g.
  // Unavailable when the camera was lost and could not be reopened).
  // `dropped_so_far`, when given, gets dropped() as of the frame returned,
  // read with it: every frame dropped by then is older than it (the queue
  // drops its oldest), so the difference between two calls is exactly what
  // was lost between their frames.
  absl::StatusOr<Frame> Next(absl::Duration timeout, uint64_t* dropped_so_far = nullptr);

  uint64_t delivered() const { return delivered_.load(); }
  uint64_t dropped() const { return dropped_.load(); }  // lost in this queue
  size_t size() const;

  // Producer side.
  void Push(Frame frame);
  // Later Next() return `reason` (Cancelled for OK) once empty; later Push()
  // are ignored and a second Close keeps the first reason.
  void Close(absl::Status reason);

 private:
  const SubscriptionOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<Frame> frames_;
  absl::Status closed_ = absl::OkStatus();
  bool is_closed_ = false;
  std::atomic<uint64_t> delivered_{0};
  std::atomic<uint64_t> dropped_{0};
};

// The producer's side: the consumers' queues, fed with every frame
// published. Thread-safe. The Grabber fans out camera frames with one; so
// does every stage that makes new frames from them (the undistortion).
class FrameFanout {
 public:
  // A new consumer; it sees frames published from now on. Dropping the last
  // reference unsubscribes (the queue is forgotten at the next Publish).
  // Once CloseAll has run the queue comes closed, with its reason.
  std::shared_ptr<FrameQueue> Subscribe(SubscriptionOptions options = {});
  void Publish(const Frame& frame);
  // Closes every queue with `reason`, and every later one with the first
  // reason given.
  void CloseAll(const absl::Status& reason);
  // Queues still subscribed (dropped ones count until the next Publish).
  size_t SubscriberCount() const;

 private:
  mutable std::mutex mutex_;
  std::vector<std::weak_ptr<FrameQueue>> subscribers_;
  bool ended_ = false;
  absl::Status end_status_ = absl::OkStatus();
};

}  // namespace iris::drivers
