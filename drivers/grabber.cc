#include "iris/drivers/grabber.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <string>
#include <utility>

namespace iris::drivers {
namespace {

// Pause after a failed grab, so that a broken source cannot spin the thread.
constexpr absl::Duration kErrorBackoff = absl::Milliseconds(10);
constexpr int64_t kFpsWindowNs = 1'000'000'000;

// Waits on `cv` until `done()` or `timeout`; true when done.
template <typename Predicate>
bool WaitFor(std::condition_variable& cv, std::unique_lock<std::mutex>& lock,
             absl::Duration timeout, Predicate done) {
  if (timeout == absl::InfiniteDuration()) {
    cv.wait(lock, done);
    return true;
  }
  return cv.wait_for(lock, absl::ToChronoNanoseconds(std::max(timeout, absl::ZeroDuration())),
                     done);
}

}  // namespace

FrameQueue::FrameQueue(SubscriptionOptions options) : options_(options) {}

absl::StatusOr<Frame> FrameQueue::Next(absl::Duration timeout) {
  std::unique_lock lock(mutex_);
  WaitFor(ready_, lock, timeout, [this] { return !frames_.empty() || is_closed_; });
  if (!frames_.empty()) {
    Frame frame = std::move(frames_.front());
    frames_.pop_front();
    ++delivered_;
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

absl::StatusOr<std::unique_ptr<Grabber>> Grabber::Start(std::unique_ptr<FrameSource> source,
                                                        GrabberOptions options) {
  if (source == nullptr) return absl::InvalidArgumentError("Grabber::Start needs a source");
  if (options.grab_timeout <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(fmt::format("grab_timeout = {}: expected a positive time",
                                                  absl::FormatDuration(options.grab_timeout)));
  }
  if (options.reopen && options.reconnect_interval <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(
        fmt::format("reconnect_interval = {}: expected a positive time",
                    absl::FormatDuration(options.reconnect_interval)));
  }
  if (absl::Status status = source->Start(options.stream); !status.ok()) {
    return absl::Status(status.code(), fmt::format("starting camera '{}': {}", source->Info().uri,
                                                   std::string(status.message())));
  }
  std::unique_ptr<Grabber> grabber(new Grabber(std::move(source), std::move(options)));
  grabber->thread_ = std::thread([g = grabber.get()] { g->Run(); });
  return grabber;
}

Grabber::Grabber(std::unique_ptr<FrameSource> source, GrabberOptions options)
    : options_(std::move(options)), info_(source->Info()), source_(std::move(source)) {
  stats_.connected = true;
}

Grabber::~Grabber() { Stop(); }

std::shared_ptr<FrameQueue> Grabber::Subscribe(SubscriptionOptions options) {
  auto queue = std::make_shared<FrameQueue>(options);
  std::lock_guard lock(subscribers_mutex_);
  if (ended_) {
    queue->Close(end_status_);
  } else {
    subscribers_.push_back(queue);
  }
  return queue;
}

size_t Grabber::SubscriberCount() const {
  std::lock_guard lock(subscribers_mutex_);
  return subscribers_.size();
}

GrabberStats Grabber::Stats() const {
  // Read before taking stats_mutex_: a source may take its time to answer.
  std::shared_ptr<FrameSource> source = CurrentSource();
  std::map<std::string, uint64_t> source_stats;
  if (source != nullptr) source_stats = source->Statistics();
  std::lock_guard lock(stats_mutex_);
  GrabberStats stats = stats_;
  stats.source = std::move(source_stats);
  // Frames of the last second; none lately reads as 0 fps.
  const int64_t now = MonotonicNowNs();
  const auto first =
      std::lower_bound(recent_host_ns_.begin(), recent_host_ns_.end(), now - kFpsWindowNs);
  const auto count = recent_host_ns_.end() - first;
  if (count >= 2) {
    const int64_t span_ns = recent_host_ns_.back() - *first;
    if (span_ns > 0) stats.fps = double(count - 1) * 1e9 / double(span_ns);
  }
  return stats;
}

std::shared_ptr<FrameSource> Grabber::CurrentSource() const {
  std::lock_guard lock(source_mutex_);
  return source_;
}

std::vector<ControlInfo> Grabber::Controls() const {
  std::shared_ptr<FrameSource> source = CurrentSource();
  if (source == nullptr) return {};
  return source->Controls();
}

absl::StatusOr<double> Grabber::GetControl(std::string_view name) const {
  std::shared_ptr<FrameSource> source = CurrentSource();
  if (source == nullptr) {
    return absl::UnavailableError(
        fmt::format("camera '{}' is not streaming; cannot read control {}", info_.uri, name));
  }
  return source->GetControl(name);
}

absl::Status Grabber::SetControl(std::string_view name, double value) {
  std::shared_ptr<FrameSource> source = CurrentSource();
  if (source == nullptr) {
    return absl::UnavailableError(fmt::format(
        "camera '{}' is not streaming; cannot set control {} = {}", info_.uri, name, value));
  }
  return source->SetControl(name, value);
}

void Grabber::Stop() {
  std::call_once(stop_once_, [this] {
    {
      std::lock_guard lock(stop_mutex_);
      stopping_ = true;
    }
    stop_cv_.notify_all();
    if (thread_.joinable()) thread_.join();
    CloseAll(absl::CancelledError(fmt::format("the grabber of camera '{}' stopped", info_.uri)));
    std::lock_guard lock(stats_mutex_);
    stats_.connected = false;
  });
}

bool Grabber::WaitForStop(absl::Duration timeout) {
  std::unique_lock lock(stop_mutex_);
  return WaitFor(stop_cv_, lock, timeout, [this] { return stopping_.load(); });
}

void Grabber::Run() {
  absl::Status lost = absl::OkStatus();  // why the camera went away, while it is away
  while (!stopping_) {
    std::shared_ptr<FrameSource> source = CurrentSource();
    if (source == nullptr) {
      if (!Reconnect()) break;
      lost = absl::OkStatus();
      continue;
    }
    absl::StatusOr<Frame> frame = source->Grab(options_.grab_timeout);
    if (frame.ok()) {
      Record(*frame);
      Publish(*frame);
      continue;
    }
    switch (frame.status().code()) {
      case absl::StatusCode::kDeadlineExceeded:
        break;
      case absl::StatusCode::kUnavailable: {
        {
          std::lock_guard lock(source_mutex_);
          source_.reset();
        }
        {
          std::lock_guard lock(stats_mutex_);
          stats_.connected = false;
        }
        source->Stop();
        source.reset();
        lost = frame.status();
        if (!options_.reopen) {
          CloseAll(lost);
          return;
        }
        break;
      }
      default: {
        {
          std::lock_guard lock(stats_mutex_);
          ++stats_.grab_errors;
        }
        WaitForStop(kErrorBackoff);
        break;
      }
    }
  }
  // Stopped while reconnecting: the lost camera is what ended the stream.
  if (!lost.ok()) CloseAll(lost);
  // Stop belongs to this thread, like Start and Grab (FrameSource's contract).
  std::shared_ptr<FrameSource> source;
  {
    std::lock_guard lock(source_mutex_);
    source = std::move(source_);
  }
  if (source != nullptr) source->Stop();
}

bool Grabber::Reconnect() {
  while (!WaitForStop(options_.reconnect_interval)) {
    absl::StatusOr<std::unique_ptr<FrameSource>> opened = options_.reopen();
    if (!opened.ok() || *opened == nullptr) continue;
    std::shared_ptr<FrameSource> source = std::move(*opened);
    if (!source->Start(options_.stream).ok()) continue;  // its destructor stops it
    {
      std::lock_guard lock(source_mutex_);
      source_ = std::move(source);
    }
    std::lock_guard lock(stats_mutex_);
    stats_.connected = true;
    ++stats_.reconnects;
    have_sequence_ = false;  // a new source numbers its frames afresh
    return true;
  }
  return false;
}

void Grabber::Record(const Frame& frame) {
  const int64_t now = MonotonicNowNs();
  std::lock_guard lock(stats_mutex_);
  ++stats_.frames_grabbed;
  if (have_sequence_ && frame.sequence > last_sequence_ + 1) {
    stats_.frames_missed += frame.sequence - last_sequence_ - 1;
  }
  last_sequence_ = frame.sequence;
  have_sequence_ = true;
  recent_host_ns_.push_back(now);
  while (recent_host_ns_.front() < now - kFpsWindowNs) recent_host_ns_.pop_front();
}

void Grabber::Publish(const Frame& frame) {
  std::lock_guard lock(subscribers_mutex_);
  std::erase_if(subscribers_, [&frame](const std::weak_ptr<FrameQueue>& subscriber) {
    std::shared_ptr<FrameQueue> queue = subscriber.lock();
    if (queue == nullptr) return true;
    queue->Push(frame);
    return false;
  });
}

void Grabber::CloseAll(const absl::Status& reason) {
  std::lock_guard lock(subscribers_mutex_);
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
