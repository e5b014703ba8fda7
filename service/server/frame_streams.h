// Where the frame calls of CameraService (GrabFrame, StreamFrames) get their
// frames: a latest-frame queue of the camera's grabber for raw frames, or of
// the camera's shared UndistortedFeed for undistorted ones. It counts the
// streams of each camera against a limit, keeps one feed per (calibration,
// output size, balance, format) while anyone reads it, and keeps the
// undistortion maps of recent calibrations so that a new feed does not
// recompute them.
//
// Thread-safe. Subscriptions borrow the FrameStreams: they must end first.
#pragma once

#include <array>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>

#include "absl/status/statusor.h"
#include "iris/calib/undistort.h"
#include "iris/drivers/grabber.h"
#include "iris/geometry/camera_models.h"
#include "iris/server/camera_manager.h"
#include "undistorted_feed.h"

namespace iris::service {

class FrameStreams;

// One consumer's frames. Move-only; destroying it leaves the camera (the
// feed stops when its last consumer leaves) and frees the stream slot.
class FrameSubscription {
 public:
  FrameSubscription(FrameSubscription&&) noexcept = default;
  FrameSubscription& operator=(FrameSubscription&&) noexcept = default;
  ~FrameSubscription() = default;

  drivers::FrameQueue& queue() const { return *queue_; }
  // Frames lost before this consumer's queue, on the way that every
  // consumer of the same feed shares (cumulative, from subscribing).
  uint64_t upstream_dropped() const;
  // The undistortion map, or null for raw frames.
  const calib::UndistortMap* map() const { return feed_ ? &feed_->map() : nullptr; }

 private:
  friend class FrameStreams;
  // Frees the camera's stream slot when destroyed (last, after the queue).
  struct Slot {
    FrameStreams* streams = nullptr;
    const ManagedCamera* camera = nullptr;
    ~Slot();
    Slot(FrameStreams* s, const ManagedCamera* c) : streams(s), camera(c) {}
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
  };

  FrameSubscription() = default;

  std::unique_ptr<Slot> slot_;
  std::shared_ptr<UndistortedFeed> feed_;
  std::shared_ptr<drivers::FrameQueue> queue_;
  uint64_t upstream_dropped_at_start_ = 0;
};

// An undistorted view: the lens it undoes, and the output it makes.
struct UndistortRequest {
  geometry::Camera lens;  // the camera's calibration
  int width = 0;          // output size, pixels
  int height = 0;
  double balance = 0;                          // calib::UndistortedCameraOptions::balance
  std::optional<drivers::PixelFormat> format;  // kMono8, kBgr8, or as the camera
};

class FrameStreams {
 public:
  // At most `max_streams_per_camera` subscriptions per camera at a time,
  // each holding up to `queue_frames` frames (1: the newest only; more: the
  // oldest is dropped when full).
  explicit FrameStreams(int max_streams_per_camera, int queue_frames = 1)
      : max_streams_(max_streams_per_camera), queue_(QueueOptions(queue_frames)) {}
  ~FrameStreams();

  // ResourceExhausted when the camera has its maximum of subscriptions.
  absl::StatusOr<FrameSubscription> SubscribeRaw(const ManagedCamera& camera);
  // Also InvalidArgument when no map can be made for the lens (e.g. a lens
  // whose border cannot be inverted).
  absl::StatusOr<FrameSubscription> SubscribeUndistorted(const ManagedCamera& camera,
                                                         const UndistortRequest& request);

  // Subscriptions and running undistortion feeds of `camera` now.
  int Streams(const ManagedCamera& camera) const;
  int Feeds(const ManagedCamera& camera) const;
  int max_streams_per_camera() const { return max_streams_; }
  static drivers::SubscriptionOptions QueueOptions(int queue_frames);

 private:
  struct FeedKey {
    geometry::ModelId model;
    int lens_width, lens_height;
    std::array<double, 16> params;
    int width, height;
    double balance;
    int format;  // -1: as the camera
    auto operator<=>(const FeedKey&) const = default;
  };
  struct CameraState {
    int streams = 0;
    std::map<FeedKey, std::weak_ptr<UndistortedFeed>> feeds;
  };
  friend struct FrameSubscription::Slot;
  static FeedKey KeyOf(const UndistortRequest& request);

  absl::StatusOr<std::unique_ptr<FrameSubscription::Slot>> TakeSlot(const ManagedCamera& camera);
  void ReleaseSlot(const ManagedCamera* camera);
  // The map for `key`, from the cache or made now (outside the lock).
  absl::StatusOr<std::shared_ptr<const calib::UndistortMap>> MapFor(
      const FeedKey& key, const UndistortRequest& request);

  const int max_streams_;
  const drivers::SubscriptionOptions queue_;
  mutable std::mutex mutex_;
  std::map<const ManagedCamera*, CameraState> cameras_;
  // Most recently used first; a handful of maps (4 bytes per output pixel each).
  std::list<std::pair<FeedKey, std::shared_ptr<const calib::UndistortMap>>> maps_;
};

}  // namespace iris::service
