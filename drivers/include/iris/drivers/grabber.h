// Runs a FrameSource on its own thread and fans frames out to consumers.
//
// Each consumer has its own bounded queue, so a slow consumer loses frames
// (counted) but never grows memory and never slows the others.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "iris/drivers/clock.h"
#include "iris/drivers/frame_queue.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers {

struct GrabberStats {
  uint64_t frames_grabbed = 0;  // frames the source delivered
  uint64_t frames_missed = 0;   // sequence gaps: lost before reaching us
  uint64_t grab_errors = 0;     // failed grabs other than timeouts
  uint64_t reconnects = 0;
  double fps = 0;  // over the last second or so
  // Since the last frame the source delivered (on GrabberOptions::clock);
  // nullopt before the first.
  std::optional<absl::Duration> last_frame_age;
  bool connected = false;
  // Controls set through SetControl that the camera refused when they were
  // set again after the last reconnect: "gain_db = 12: <the camera's error>".
  std::vector<std::string> controls_not_restored;
  // How the grabber thread is scheduled (GrabberOptions::realtime_priority):
  // "SCHED_FIFO 10", "nice -10", or "normal" with the reason.
  std::string priority;
  // The source's own counters (FrameSource::Statistics); empty while
  // reconnecting.
  std::map<std::string, uint64_t> source;
};

// Opens the source again after it was lost; used for reconnects.
using SourceOpener = std::function<absl::StatusOr<std::unique_ptr<FrameSource>>()>;

struct GrabberOptions {
  StreamConfig stream;
  absl::Duration grab_timeout = absl::Seconds(1);
  // After Unavailable from the source: close it and retry `reopen` this often.
  absl::Duration reconnect_interval = absl::Milliseconds(500);
  SourceOpener reopen;  // empty: a lost camera ends the stream
  // Times the reconnect_interval, the pause after a failed grab and the fps
  // estimate; null is MonotonicClock(). grab_timeout is the source's own.
  std::shared_ptr<Clock> clock = MonotonicClock();
  // Capture before serving: > 0 asks for SCHED_FIFO at this priority for the
  // grabber thread (and the threads it starts, such as a renderer's helpers,
  // which inherit it), else for nice -10; where neither is permitted
  // (CAP_SYS_NICE, or RLIMIT_RTPRIO / RLIMIT_NICE) it stays as it is. 0
  // leaves it alone.
  // WARNING: a source whose Grab spins instead of blocking would then keep a
  // core to itself (the kernel's real-time throttling leaves others 5%).
  int realtime_priority = 0;
};

class Grabber {
 public:
  // Starts the source and streams on its own thread at once. Returns the
  // source's Start error (naming the camera), or InvalidArgument for a null
  // source or a grab_timeout (or, with reopen, reconnect_interval) not positive.
  static absl::StatusOr<std::unique_ptr<Grabber>> Start(std::unique_ptr<FrameSource> source,
                                                        GrabberOptions options);
  ~Grabber();  // stops and joins; queues are closed with Cancelled

  // A new consumer; it sees frames grabbed from now on. Dropping the last
  // reference unsubscribes. Once the stream has ended the queue comes closed,
  // with the reason.
  std::shared_ptr<FrameQueue> Subscribe(SubscriptionOptions options = {});

  GrabberStats Stats() const;
  const CameraInfo& Info() const { return info_; }

  // Queues currently fed. A dropped subscriber is removed when the next frame
  // is published.
  size_t SubscriberCount() const;

  // Control access while streaming; Unavailable while reconnecting. Every
  // value SetControl set is set again on a reopened camera (a camera comes
  // back with its defaults), in the order last set; what the camera refuses
  // then is in GrabberStats::controls_not_restored.
  std::vector<ControlInfo> Controls() const;
  absl::StatusOr<double> GetControl(std::string_view name) const;
  absl::Status SetControl(std::string_view name, double value);

  // Idempotent and thread-safe; returns once the thread has ended, which can
  // take up to `grab_timeout` while a Grab is blocking.
  void Stop();

 private:
  Grabber(std::unique_ptr<FrameSource> source, GrabberOptions options);
  void Run();
  bool Reconnect();  // false when stopped first
  void RestoreControls(FrameSource& source);
  void RaisePriority();  // on the grabber thread
  void Record(const Frame& frame);
  std::shared_ptr<FrameSource> CurrentSource() const;
  bool WaitForStop(absl::Duration timeout);  // true once stopping

  const GrabberOptions options_;
  const std::shared_ptr<Clock> clock_;
  const CameraInfo info_;
  mutable std::mutex source_mutex_;  // guards the pointer, not the source's calls
  std::shared_ptr<FrameSource> source_;
  // What SetControl set, oldest first. SetControl and the restore on a
  // reconnect hold controls_mutex_ (not source_mutex_: a slow camera must not
  // hold up the grabs), so a value set meanwhile is never lost.
  std::mutex controls_mutex_;
  std::vector<std::pair<std::string, double>> controls_set_;

  FrameFanout fanout_;

  mutable std::mutex stats_mutex_;
  GrabberStats stats_;
  std::deque<int64_t> recent_host_ns_;  // for the fps estimate
  std::optional<int64_t> last_frame_ns_;
  uint64_t last_sequence_ = 0;
  bool have_sequence_ = false;

  std::mutex stop_mutex_;
  const std::unique_ptr<Clock::Waiter> stop_waiter_;
  std::atomic<bool> stopping_{false};
  std::once_flag stop_once_;
  std::thread thread_;
};

}  // namespace iris::drivers
