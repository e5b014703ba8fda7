// Undistorted frames of one camera, made once per camera frame for every
// consumer that wants the same calibration, output size and format.
//
// A feed subscribes to the camera's Grabber like any consumer (one latest-
// frame queue), and on its own thread converts each frame to Mono8 or Bgr8,
// applies the precomputed UndistortMap and publishes the result through a
// FrameFanout of its own, as the grabber does: each consumer's queue is
// bounded, and a slow consumer loses frames and never slows the others.
//
// Ownership: consumers share the feed (shared_ptr) with their queue; the
// feed stops and leaves the grabber when the last one lets go.
#pragma once

#include <atomic>
#include <memory>
#include <optional>
#include <thread>

#include "absl/status/status.h"
#include "iris/calib/undistort.h"
#include "iris/drivers/frame.h"
#include "iris/drivers/frame_queue.h"
#include "iris/drivers/grabber.h"

namespace iris::service {

class UndistortedFeed {
 public:
  // Subscribes to `grabber` (borrowed; it outlives the feed) and starts the
  // thread. `format` is kMono8 or kBgr8, or nullopt: kMono8 for grey cameras
  // and kBgr8 for colour ones. Frames whose size is not the map's source
  // size close the consumers' queues with FailedPrecondition naming `camera_id`.
  UndistortedFeed(drivers::Grabber* grabber, std::shared_ptr<const calib::UndistortMap> map,
                  std::optional<drivers::PixelFormat> format, std::string camera_id);
  ~UndistortedFeed();  // stops and joins; the grabber drops its queue
  UndistortedFeed(const UndistortedFeed&) = delete;
  UndistortedFeed& operator=(const UndistortedFeed&) = delete;

  // A latest-frame queue of undistorted frames from now on; closed with the
  // camera's reason when its stream ends.
  std::shared_ptr<drivers::FrameQueue> Subscribe(drivers::SubscriptionOptions options);

  const calib::UndistortMap& map() const { return *map_; }
  const std::shared_ptr<const calib::UndistortMap>& shared_map() const { return map_; }
  // Camera frames the feed itself skipped because undistorting was slower
  // than the camera (cumulative; every consumer lost them).
  uint64_t dropped() const { return input_->dropped(); }

 private:
  void Run();

  const std::shared_ptr<const calib::UndistortMap> map_;
  const std::optional<drivers::PixelFormat> format_;
  const std::string camera_id_;
  const std::shared_ptr<drivers::BufferPool> pool_;
  const std::shared_ptr<drivers::FrameQueue> input_;

  drivers::FrameFanout fanout_;

  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace iris::service
