#include "iris/drivers/aravis/frame_ids.h"

namespace iris::drivers::aravis {
namespace {

// 16-bit ids live on a circle of 65535 values (0 is skipped).
constexpr uint64_t kIdCircle16 = 65535;

}  // namespace

uint64_t FrameIdUnwrapper::Next(uint64_t frame_id) {
  if (width_ == IdWidth::k16BitSkipZero && frame_id > kIdCircle16) width_ = IdWidth::k64Bit;
  if (!last_id_) {
    last_id_ = frame_id;
    sequence_ = frame_id;
    return sequence_;
  }
  uint64_t forward = 0;
  if (width_ == IdWidth::k64Bit) {
    forward = frame_id > *last_id_ ? frame_id - *last_id_ : 0;
  } else if (frame_id != 0 && *last_id_ != 0) {
    // Position on the circle: ids 1..65535 -> 0..65534.
    const uint64_t from = (*last_id_ - 1) % kIdCircle16;
    const uint64_t to = (frame_id - 1) % kIdCircle16;
    forward = (to + kIdCircle16 - from) % kIdCircle16;
    if (forward > kMaxForwardJump16) forward = 0;
  }
  if (frame_id != 0) last_id_ = frame_id;
  sequence_ += forward == 0 ? 1 : forward;
  return sequence_;
}

int64_t ArrivalOnMonotonicClock(int64_t monotonic_now_ns, int64_t realtime_now_ns,
                                int64_t arrived_realtime_ns) {
  if (arrived_realtime_ns <= 0) return monotonic_now_ns;
  const int64_t age_ns = realtime_now_ns - arrived_realtime_ns;
  if (age_ns < 0 || age_ns > kMaxFrameAgeNs) return monotonic_now_ns;
  return monotonic_now_ns - age_ns;
}

}  // namespace iris::drivers::aravis
