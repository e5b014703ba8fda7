// Camera frames made into iris.v1.Frame messages once per frame for every
// stream that asks for the same thing, instead of once per stream: a PNG or
// JPEG encode, a conversion or a scaling is paid once per camera frame
// whatever the number of clients.
//
// Thread-safe. The first stream to ask for a frame makes its message (under
// one of the EncoderSlots, so that at most a fixed number of encodes run at
// once across irisd); streams asking for the same frame meanwhile wait for
// it and share the result. Only the message of the newest frame is kept.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>

#include "absl/status/statusor.h"
#include "frame_encoding.h"
#include "iris/calib/undistort.h"
#include "iris/drivers/frame.h"
#include "iris/v1/camera.pb.h"

namespace iris::service {

// At most `slots` encodes at a time, handed out first come, first served
// (a ticket each), so that no stream waits behind others that came later.
class EncoderSlots {
 public:
  explicit EncoderSlots(int slots);
  // The default bound: one core fewer than the machine has (at least one),
  // so that encoding never takes every core from capture and serving.
  static int DefaultSlots();

  // Blocks for a slot; the slot is freed when the returned object dies.
  class Held {
   public:
    explicit Held(EncoderSlots* slots) : slots_(slots) {}
    Held(const Held&) = delete;
    Held& operator=(const Held&) = delete;
    ~Held() { slots_->Release(); }

   private:
    EncoderSlots* slots_;
  };
  [[nodiscard]] std::unique_ptr<Held> Acquire();

  int slots() const { return slots_; }

 private:
  void Release();

  const int slots_;
  std::mutex mutex_;
  std::condition_variable freed_;
  int in_use_ = 0;
  uint64_t next_ticket_ = 0;     // given to the next caller of Acquire
  uint64_t serving_ticket_ = 0;  // the oldest ticket not yet served
};

class EncodedFrames {
 public:
  // Messages of `spec` for frames of one source: the camera's grabber
  // (`undistort_map` null) or an undistortion feed with that map (its
  // frames come converted and at their output size). `slots` is borrowed
  // and outlives this object.
  EncodedFrames(const FrameSpec& spec, std::shared_ptr<const calib::UndistortMap> undistort_map,
                EncoderSlots* slots);

  // The message of `frame`: pixels, size, format, sequence, timestamps and
  // the undistortion fields. dropped_before and sent_timestamp_ns are the
  // caller's. A frame is the same frame when its sequence and host
  // timestamp are. Errors are those of PrepareFrame and EncodeFrame.
  absl::StatusOr<std::shared_ptr<const v1::Frame>> MessageOf(const drivers::Frame& frame);

  // Messages made so far (each made once, however many streams shared it).
  uint64_t encodes() const;

 private:
  struct FrameId {
    uint64_t sequence = 0;
    int64_t host_timestamp_ns = 0;
    bool operator==(const FrameId&) const = default;
  };
  absl::StatusOr<std::shared_ptr<const v1::Frame>> Make(const drivers::Frame& frame) const;

  const FrameSpec spec_;
  const std::shared_ptr<const calib::UndistortMap> undistort_map_;
  EncoderSlots* const slots_;

  mutable std::mutex mutex_;
  std::condition_variable made_;
  bool making_ = false;
  bool have_latest_ = false;
  FrameId latest_id_;
  std::shared_ptr<const v1::Frame> latest_;
  uint64_t encodes_ = 0;
};

}  // namespace iris::service
