// Camera frame ids to a 64-bit sequence that never wraps.
//
// GigE Vision 1.x block ids are 16 bits: 1..65535, and 0 is never used, so
// after 65535 comes 1. GigE Vision 2 extended ids and USB3 Vision block ids
// are 64 bits (USB3 Vision starts at 0). Aravis hands both out as they come.
//
// The first frame's sequence is its id; each later frame adds its forward
// distance from the previous id, so a jump of n ids means n - 1 frames were
// lost (the Grabber counts them as frames_missed).
//
// Example (16-bit): ids 65534, 65535, 1, 3  ->  sequence 65534, 65535, 65536, 65538.
#pragma once

#include <cstdint>
#include <optional>

namespace iris::drivers::aravis {

class FrameIdUnwrapper {
 public:
  enum class IdWidth {
    k16BitSkipZero,  // GigE Vision 1.x; switches to k64Bit if an id above 65535 arrives
    k64Bit,          // GigE Vision 2 extended ids, USB3 Vision
  };
  // GigE Vision 1.x ids are 16 bits; a gap of more than this many ids reads
  // as the camera going back (a restarted count), not as lost frames.
  static constexpr uint64_t kMaxForwardJump16 = 32767;

  explicit FrameIdUnwrapper(IdWidth width = IdWidth::k16BitSkipZero) : width_(width) {}

  // The sequence of the frame with `frame_id`. An id that is not ahead of
  // the last (a repeat, or a camera that restarted its count; for 16-bit ids
  // more than kMaxForwardJump16 ahead, which is the same as behind) continues
  // the sequence by one, so the sequence only goes forward. A 16-bit id 0
  // (invalid) likewise.
  uint64_t Next(uint64_t frame_id);

  // Forgets the last id: the next frame starts a new count at its id.
  void Reset() { last_id_.reset(); }

  IdWidth width() const { return width_; }

 private:
  IdWidth width_;
  std::optional<uint64_t> last_id_;
  uint64_t sequence_ = 0;
};

// Aravis stamps a buffer's arrival on the wall clock (CLOCK_REALTIME); Iris's
// host timestamps are on CLOCK_MONOTONIC. The arrival on the monotonic clock
// is `monotonic_now_ns` less the frame's age on the wall clock. A wall clock
// set back or forward between the arrival and now gives an age below 0 or
// above `kMaxFrameAgeNs` (no frame waits that long in Aravis's queue): the
// frame is then stamped `monotonic_now_ns`, never in the future or an hour
// back. `arrived_realtime_ns` <= 0 (no stamp) likewise.
inline constexpr int64_t kMaxFrameAgeNs = 1'000'000'000;
int64_t ArrivalOnMonotonicClock(int64_t monotonic_now_ns, int64_t realtime_now_ns,
                                int64_t arrived_realtime_ns);

}  // namespace iris::drivers::aravis
