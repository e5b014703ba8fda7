// Where the frame calls of CameraService (GrabFrame, StreamFrames) get their
// frames: a latest-frame queue of the camera's grabber for raw frames, or of
// the camera's shared UndistortedFeed for undistorted ones. It counts the
// streams of each camera against a limit, and those of each client (its
// connection, grpc::ServerContext::peer()) on a camera against another, keeps one feed per
// (calibration, output size, balance, format) while anyone reads it, and keeps the undistortion
// maps of recent calibrations so that a new feed does not recompute them. Streams of a camera
// (or of one feed) that ask for the same encoding, quality, scale and format share one
// EncodedFrames: each frame is encoded once for all of them, under the FrameStreams' encoder
// slots (at most EncoderSlots::DefaultSlots() encodes at once).
//
// Thread-safe. Subscriptions borrow the FrameStreams: they must end first.
#pragma once

#include <array>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "encoded_frames.h"
#include "frame_encoding.h"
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
  // The messages of this subscription's frames, shared with every
  // subscription of the same source and FrameSpec.
  EncodedFrames& encoded() const { return *encoded_; }

 private:
  friend class FrameStreams;
  // Frees the camera's stream slot when destroyed (last, after the queue).
  struct Slot {
    FrameStreams* streams = nullptr;
    const ManagedCamera* camera = nullptr;
    std::string client;
    bool counts_for_camera = true;
    ~Slot();
    Slot(FrameStreams* s, const ManagedCamera* c, std::string_view peer, bool for_camera)
        : streams(s), camera(c), client(peer), counts_for_camera(for_camera) {}
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
  };

  FrameSubscription() = default;

  std::unique_ptr<Slot> slot_;
  std::shared_ptr<UndistortedFeed> feed_;
  std::shared_ptr<EncodedFrames> encoded_;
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

// Who asks for frames, and how long for.
struct Subscriber {
  std::string_view client;  // grpc::ServerContext::peer(): one per connection
  // A stream (StreamFrames) counts against the camera's limit; a single
  // frame (GrabFrame) only against its client's, so that streams filling a
  // camera never stop others from grabbing a frame.
  bool stream = true;
};

class FrameStreams {
 public:
  // At most `max_streams_per_camera` streams per camera at a time, and
  // `max_streams_per_client` subscriptions of one client on one camera; each
  // holds up to `queue_frames` frames (1: the newest only; more: the oldest
  // is dropped when full).
  FrameStreams(int max_streams_per_camera, int queue_frames, int max_streams_per_client)
      : max_streams_(max_streams_per_camera),
        max_per_client_(max_streams_per_client),
        queue_(QueueOptions(queue_frames)),
        encoder_slots_(EncoderSlots::DefaultSlots()) {}
  ~FrameStreams();

  // ResourceExhausted when the camera, or the subscriber's client on it, has
  // its maximum of subscriptions.
  // `spec` says what the frames are made into (FrameSubscription::encoded).
  absl::StatusOr<FrameSubscription> SubscribeRaw(const ManagedCamera& camera,
                                                 const Subscriber& subscriber,
                                                 const FrameSpec& spec);
  // Also InvalidArgument when no map can be made for the lens (e.g. a lens
  // whose border cannot be inverted).
  absl::StatusOr<FrameSubscription> SubscribeUndistorted(const ManagedCamera& camera,
                                                         const Subscriber& subscriber,
                                                         const UndistortRequest& request,
                                                         const FrameSpec& spec);

  // Streams (not single frames) and running undistortion feeds of `camera` now.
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
  // What makes two subscriptions' messages the same: their source (the
  // grabber, or a feed) and what is asked of the encoding.
  struct EncodeKey {
    const UndistortedFeed* feed;  // null: the camera's own frames
    int encoding;
    int jpeg_quality;  // 0 unless JPEG
    double scale;
    int format;  // -1: as the camera
    auto operator<=>(const EncodeKey&) const = default;
  };
  struct CameraState {
    int streams = 0;
    std::map<std::string, int, std::less<>> per_client;  // every subscription
    std::map<FeedKey, std::weak_ptr<UndistortedFeed>> feeds;
    std::map<EncodeKey, std::weak_ptr<EncodedFrames>> encoders;
  };
  friend struct FrameSubscription::Slot;
  static FeedKey KeyOf(const UndistortRequest& request);
  // The subscription's shared EncodedFrames, found or made.
  void ShareEncoder(const ManagedCamera& camera, const FrameSpec& spec,
                    FrameSubscription& subscription);

  absl::StatusOr<std::unique_ptr<FrameSubscription::Slot>> TakeSlot(const ManagedCamera& camera,
                                                                    const Subscriber& subscriber);
  void ReleaseSlot(const FrameSubscription::Slot& slot);
  // The map for `key`, from the cache or made now (outside the lock).
  absl::StatusOr<std::shared_ptr<const calib::UndistortMap>> MapFor(
      const FeedKey& key, const UndistortRequest& request);

  const int max_streams_;
  const int max_per_client_;
  const drivers::SubscriptionOptions queue_;
  EncoderSlots encoder_slots_;
  mutable std::mutex mutex_;
  std::map<const ManagedCamera*, CameraState> cameras_;
  // Most recently used first; a handful of maps (4 bytes per output pixel each).
  std::list<std::pair<FeedKey, std::shared_ptr<const calib::UndistortMap>>> maps_;
};

}  // namespace iris::service
