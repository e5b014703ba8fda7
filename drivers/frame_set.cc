#include "iris/drivers/frame_set.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>
#include <limits>
#include <utility>

#include "absl/status/status.h"

namespace iris::drivers {

FrameSetMatcher::FrameSetMatcher(size_t cameras, FrameSetOptions options)
    : options_(options), pending_(cameras), last_stamp_(cameras) {
  stats_.unmatched.assign(cameras, 0);
}

int64_t FrameSetMatcher::Stamp(const Frame& frame) const {
  switch (options_.clock) {
    case MatchClock::kDevice:
      return frame.device_timestamp_ns;
    case MatchClock::kHost:
      return frame.host_timestamp_ns;
    case MatchClock::kSequence:
      return int64_t(frame.sequence);
  }
  return 0;
}

std::optional<FrameSet> FrameSetMatcher::Add(size_t camera, Frame frame) {
  if (camera >= pending_.size()) std::abort();  // a programmer error
  const int64_t stamp = Stamp(frame);
  if (last_stamp_[camera] && stamp < *last_stamp_[camera]) {
    ++stats_.unmatched[camera];  // out of order: it cannot be matched in order
    return std::nullopt;
  }
  last_stamp_[camera] = stamp;
  pending_[camera].push_back(std::move(frame));
  if (pending_[camera].size() > std::max<size_t>(options_.max_pending, 1)) {
    pending_[camera].pop_front();
    ++stats_.unmatched[camera];
  }
  return Match();
}

std::optional<FrameSet> FrameSetMatcher::Match() {
  const int64_t tolerance =
      options_.clock == MatchClock::kSequence ? 0 : absl::ToInt64Nanoseconds(options_.tolerance);
  for (;;) {
    int64_t newest = std::numeric_limits<int64_t>::min();
    int64_t oldest = std::numeric_limits<int64_t>::max();
    for (const std::deque<Frame>& frames : pending_) {
      if (frames.empty()) return std::nullopt;
      newest = std::max(newest, Stamp(frames.front()));
      oldest = std::min(oldest, Stamp(frames.front()));
    }
    if (newest - oldest <= tolerance) {
      FrameSet set;
      set.stamp = Stamp(pending_[0].front());
      set.spread = newest - oldest;
      for (std::deque<Frame>& frames : pending_) {
        set.frames.push_back(std::move(frames.front()));
        frames.pop_front();
      }
      ++stats_.framesets;
      return set;
    }
    // A head older than the newest head by more than the tolerance can
    // match nothing still to come: every camera's later frames are later.
    for (size_t c = 0; c < pending_.size(); ++c) {
      if (Stamp(pending_[c].front()) < newest - tolerance) {
        pending_[c].pop_front();
        ++stats_.unmatched[c];
      }
    }
  }
}

absl::StatusOr<std::unique_ptr<FrameSetQueue>> FrameSetQueue::Start(
    std::vector<std::shared_ptr<FrameQueue>> members, FrameSetOptions options, size_t capacity) {
  if (members.size() < 2) {
    return absl::InvalidArgumentError(
        fmt::format("a frameset needs at least 2 cameras, got {}", members.size()));
  }
  for (size_t c = 0; c < members.size(); ++c) {
    if (members[c] == nullptr) {
      return absl::InvalidArgumentError(fmt::format("camera {}'s queue is null", c));
    }
  }
  std::unique_ptr<FrameSetQueue> queue(
      new FrameSetQueue(std::move(members), options, std::max<size_t>(capacity, 1)));
  for (size_t c = 0; c < queue->members_.size(); ++c) {
    queue->feeders_.emplace_back([q = queue.get(), c] { q->Feed(c); });
  }
  return queue;
}

FrameSetQueue::FrameSetQueue(std::vector<std::shared_ptr<FrameQueue>> members,
                             FrameSetOptions options, size_t capacity)
    : members_(std::move(members)), capacity_(capacity), matcher_(members_.size(), options) {}

FrameSetQueue::~FrameSetQueue() {
  stopping_ = true;
  for (std::thread& feeder : feeders_) feeder.join();
}

void FrameSetQueue::Feed(size_t camera) {
  // Short waits, so that the destructor never waits long for a thread.
  constexpr absl::Duration kPoll = absl::Milliseconds(50);
  while (!stopping_) {
    absl::StatusOr<Frame> frame = members_[camera]->Next(kPoll);
    if (frame.status().code() == absl::StatusCode::kDeadlineExceeded) continue;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!frame.ok()) {
      if (ended_.ok()) {
        ended_ = absl::Status(
            frame.status().code(),
            fmt::format("camera {}: {}", camera, std::string(frame.status().message())));
      }
      ready_.notify_all();
      return;
    }
    if (std::optional<FrameSet> set = matcher_.Add(camera, *std::move(frame))) {
      ready_sets_.push_back(*std::move(set));
      if (ready_sets_.size() > capacity_) {
        ready_sets_.pop_front();
        ++dropped_;
      }
      ready_.notify_all();
    }
  }
}

absl::StatusOr<FrameSet> FrameSetQueue::Next(absl::Duration timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  ready_.wait_for(lock, absl::ToChronoNanoseconds(timeout),
                  [&] { return !ready_sets_.empty() || !ended_.ok(); });
  if (!ready_sets_.empty()) {
    FrameSet set = std::move(ready_sets_.front());
    ready_sets_.pop_front();
    return set;
  }
  if (!ended_.ok()) return ended_;
  return absl::DeadlineExceededError(
      fmt::format("no complete frameset within {}", absl::FormatDuration(timeout)));
}

FrameSetStats FrameSetQueue::Stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return matcher_.stats();
}

}  // namespace iris::drivers
