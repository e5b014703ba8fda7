#include "iris/drivers/grabber.h"

#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <string>
#include <utility>

namespace iris::drivers {
namespace {

// Pause after a failed grab, so that a broken source cannot spin the thread.
constexpr absl::Duration kErrorBackoff = absl::Milliseconds(10);
constexpr int64_t kFpsWindowNs = 1'000'000'000;

}  // namespace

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
    : options_(std::move(options)),
      clock_(options_.clock ? options_.clock : MonotonicClock()),
      info_(source->Info()),
      source_(std::move(source)),
      stop_waiter_(clock_->NewWaiter()) {
  stats_.connected = true;
}

Grabber::~Grabber() { Stop(); }

std::shared_ptr<FrameQueue> Grabber::Subscribe(SubscriptionOptions options) {
  return fanout_.Subscribe(options);
}

size_t Grabber::SubscriberCount() const { return fanout_.SubscriberCount(); }

GrabberStats Grabber::Stats() const {
  // Read before taking stats_mutex_: a source may take its time to answer.
  std::shared_ptr<FrameSource> source = CurrentSource();
  std::map<std::string, uint64_t> source_stats;
  if (source != nullptr) source_stats = source->Statistics();
  std::lock_guard lock(stats_mutex_);
  GrabberStats stats = stats_;
  stats.source = std::move(source_stats);
  // Frames of the last second; none lately reads as 0 fps.
  const int64_t now = clock_->NowNs();
  if (last_frame_ns_) stats.last_frame_age = absl::Nanoseconds(now - *last_frame_ns_);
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
  // A reconnect restores either the values before this call, or this one
  // too after the call set it on the new source.
  std::lock_guard lock(controls_mutex_);
  std::shared_ptr<FrameSource> source = CurrentSource();
  if (source == nullptr) {
    return absl::UnavailableError(fmt::format(
        "camera '{}' is not streaming; cannot set control {} = {}", info_.uri, name, value));
  }
  if (absl::Status status = source->SetControl(name, value); !status.ok()) return status;
  std::erase_if(controls_set_, [name](const auto& control) { return control.first == name; });
  controls_set_.emplace_back(std::string(name), value);
  return absl::OkStatus();
}

void Grabber::RestoreControls(FrameSource& source) {
  std::vector<std::string> failed;
  for (const auto& [name, value] : controls_set_) {
    if (absl::Status status = source.SetControl(name, value); !status.ok()) {
      failed.push_back(fmt::format("{} = {}: {}", name, value, std::string(status.message())));
    }
  }
  std::lock_guard lock(stats_mutex_);
  stats_.controls_not_restored = std::move(failed);
}

void Grabber::Stop() {
  std::call_once(stop_once_, [this] {
    {
      std::lock_guard lock(stop_mutex_);
      stopping_ = true;
    }
    stop_waiter_->WakeAll();
    if (thread_.joinable()) thread_.join();
    fanout_.CloseAll(
        absl::CancelledError(fmt::format("the grabber of camera '{}' stopped", info_.uri)));
    std::lock_guard lock(stats_mutex_);
    stats_.connected = false;
  });
}

bool Grabber::WaitForStop(absl::Duration timeout) {
  const int64_t deadline_ns = clock_->DeadlineNs(timeout);
  std::unique_lock lock(stop_mutex_);
  while (!stopping_ && clock_->NowNs() < deadline_ns) stop_waiter_->WaitUntil(lock, deadline_ns);
  return stopping_;
}

void Grabber::RaisePriority() {
  std::string priority = "normal";
  if (options_.realtime_priority > 0) {
    sched_param param{};
    param.sched_priority =
        std::clamp(options_.realtime_priority, sched_get_priority_min(SCHED_FIFO),
                   sched_get_priority_max(SCHED_FIFO));
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0) {
      priority = fmt::format("SCHED_FIFO {}", param.sched_priority);
    } else if (setpriority(PRIO_PROCESS, id_t(gettid()), -10) == 0) {
      priority = "nice -10";
    } else {
      priority = "normal (neither SCHED_FIFO nor nice -10 is permitted)";
    }
  }
  std::lock_guard lock(stats_mutex_);
  stats_.priority = std::move(priority);
}

void Grabber::Run() {
  RaisePriority();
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
      fanout_.Publish(*frame);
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
          fanout_.CloseAll(lost);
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
  if (!lost.ok()) fanout_.CloseAll(lost);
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
      std::lock_guard controls_lock(controls_mutex_);
      RestoreControls(*source);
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
  const int64_t now = clock_->NowNs();
  std::lock_guard lock(stats_mutex_);
  ++stats_.frames_grabbed;
  if (have_sequence_ && frame.sequence > last_sequence_ + 1) {
    stats_.frames_missed += frame.sequence - last_sequence_ - 1;
  }
  last_sequence_ = frame.sequence;
  have_sequence_ = true;
  last_frame_ns_ = now;
  recent_host_ns_.push_back(now);
  while (recent_host_ns_.front() < now - kFpsWindowNs) recent_host_ns_.pop_front();
}

}  // namespace iris::drivers
