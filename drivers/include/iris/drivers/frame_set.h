// Frames of several cameras taken at the same instant, grouped into
// framesets: what a rig calibration and a stereo stream consume.
//
// Frames are matched by a clock they share: the device timestamp (cameras
// on one hardware trigger or a synchronised clock: PTP on GigE Vision, a
// simulated rig), the host timestamp (free-running cameras, within their
// transfer jitter), or the sequence number (cameras started together and
// released by the same trigger, each counting its frames). A frame that
// finds no partner within the tolerance is counted per camera as
// unmatched, never dropped silently; so is a frame pushed out by one camera
// stalling while the others go on.
//
// Example:
//   FrameSetMatcher matcher(2, {.clock = MatchClock::kDevice,
//                               .tolerance = absl::Milliseconds(2)});
//   for (each frame f of camera c in arrival order) {
//     if (std::optional<FrameSet> set = matcher.Add(c, std::move(f))) Use(*set);
//   }
//   fmt::print("{} framesets, {} frames of camera 1 unmatched\n",
//              matcher.stats().framesets, matcher.stats().unmatched[1]);
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_queue.h"

namespace iris::drivers {

enum class MatchClock {
  kDevice,    // Frame::device_timestamp_ns
  kHost,      // Frame::host_timestamp_ns
  kSequence,  // Frame::sequence; the tolerance is then ignored (equal numbers match)
};

struct FrameSetOptions {
  MatchClock clock = MatchClock::kDevice;
  // Largest difference between the stamps of one frameset's frames.
  absl::Duration tolerance = absl::Milliseconds(5);
  // Unmatched frames held per camera while waiting for the others; beyond
  // it the oldest is given up (counted in FrameSetStats::unmatched).
  size_t max_pending = 8;
};

struct FrameSet {
  std::vector<Frame> frames;  // one per camera, in the cameras' order
  int64_t stamp = 0;          // the first camera's stamp on the matching clock
  int64_t spread = 0;         // largest minus smallest stamp (ns; frames for kSequence)
};

struct FrameSetStats {
  uint64_t framesets = 0;           // complete framesets made
  std::vector<uint64_t> unmatched;  // per camera: frames given up without a frameset
};

// The matching itself, without threads. Frames of each camera must arrive
// in their stamps' order (as a camera delivers them); a frame older than the
// camera's previous one is counted unmatched. Not thread-safe.
class FrameSetMatcher {
 public:
  FrameSetMatcher(size_t cameras, FrameSetOptions options);

  // Adds camera `camera`'s next frame; returns the frameset it completes.
  // CHECK-fails for a camera index out of range (a programmer error).
  std::optional<FrameSet> Add(size_t camera, Frame frame);
  const FrameSetStats& stats() const { return stats_; }
  size_t cameras() const { return pending_.size(); }

 private:
  int64_t Stamp(const Frame& frame) const;
  std::optional<FrameSet> Match();

  const FrameSetOptions options_;
  std::vector<std::deque<Frame>> pending_;
  std::vector<std::optional<int64_t>> last_stamp_;
  FrameSetStats stats_;
};

// Framesets from the queues of several cameras' grabbers (subscribe them
// with QueuePolicy::kDropOldest so that a frame waiting for its partners is
// not replaced): one thread per queue feeds a FrameSetMatcher, and Next
// hands out the framesets in order. Thread-safe.
class FrameSetQueue {
 public:
  // InvalidArgument for fewer than 2 queues or a null one.
  static absl::StatusOr<std::unique_ptr<FrameSetQueue>> Start(
      std::vector<std::shared_ptr<FrameQueue>> members, FrameSetOptions options,
      size_t capacity = 4);
  ~FrameSetQueue();  // stops and joins the threads

  // Blocks up to `timeout`. DeadlineExceeded when no frameset came; once a
  // member's queue has ended (its camera lost for good, or its grabber
  // stopped), that queue's status with "camera N: " before its message.
  absl::StatusOr<FrameSet> Next(absl::Duration timeout);
  FrameSetStats Stats() const;
  // Framesets made but lost because the consumer did not take them in time
  // (the oldest goes when `capacity` are waiting).
  uint64_t dropped() const { return dropped_.load(); }

 private:
  FrameSetQueue(std::vector<std::shared_ptr<FrameQueue>> members, FrameSetOptions options,
                size_t capacity);
  void Feed(size_t camera);

  const std::vector<std::shared_ptr<FrameQueue>> members_;
  const size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  FrameSetMatcher matcher_;
  std::deque<FrameSet> ready_sets_;
  absl::Status ended_ = absl::OkStatus();
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> dropped_{0};
  std::vector<std::thread> feeders_;
};

}  // namespace iris::drivers
