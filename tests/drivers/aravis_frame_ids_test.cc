#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "iris/drivers/aravis/frame_ids.h"

namespace iris::drivers::aravis {
namespace {

using IdWidth = FrameIdUnwrapper::IdWidth;

std::vector<uint64_t> Unwrap(FrameIdUnwrapper& unwrapper, const std::vector<uint64_t>& ids) {
  std::vector<uint64_t> sequence;
  for (uint64_t id : ids) sequence.push_back(unwrapper.Next(id));
  return sequence;
}

TEST(FrameIdUnwrapper, FirstFrameKeepsItsIdAsSequence) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  EXPECT_EQ(unwrapper.Next(65401), 65401u);
  EXPECT_EQ(unwrapper.Next(65402), 65402u);
}

TEST(FrameIdUnwrapper, SixteenBitIdsWrapPastZeroWithoutAGap) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  // GigE Vision 1.x never uses id 0: 65535 is followed by 1.
  EXPECT_EQ(Unwrap(unwrapper, {65534, 65535, 1, 2}),
            (std::vector<uint64_t>{65534, 65535, 65536, 65537}));
}

TEST(FrameIdUnwrapper, GapAcrossTheWrapCountsTheLostFrames) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  // 65535 and 1 lost: the sequence jumps by 3.
  EXPECT_EQ(Unwrap(unwrapper, {65534, 2}), (std::vector<uint64_t>{65534, 65537}));
}

TEST(FrameIdUnwrapper, KeepsCountingOverManyWraps) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  uint64_t id = 65400;
  uint64_t sequence = unwrapper.Next(id);
  for (int i = 0; i < 3 * 65535; ++i) {
    id = id == 65535 ? 1 : id + 1;
    const uint64_t next = unwrapper.Next(id);
    ASSERT_EQ(next, sequence + 1) << "at id " << id;
    sequence = next;
  }
  EXPECT_EQ(sequence, 65400u + 3 * 65535u);
}

TEST(FrameIdUnwrapper, RepeatedOrOlderIdNeverMovesTheSequenceBack) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  EXPECT_EQ(Unwrap(unwrapper, {100, 101, 101, 50, 51}),
            (std::vector<uint64_t>{100, 101, 102, 103, 104}));
}

TEST(FrameIdUnwrapper, InvalidZeroIdContinuesByOne) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  EXPECT_EQ(Unwrap(unwrapper, {10, 0, 12}), (std::vector<uint64_t>{10, 11, 13}));
}

TEST(FrameIdUnwrapper, SixtyFourBitIdsNeverWrapAndStartAtZero) {
  FrameIdUnwrapper unwrapper(IdWidth::k64Bit);
  EXPECT_EQ(Unwrap(unwrapper, {0, 1, 65535, 65536, 70000}),
            (std::vector<uint64_t>{0, 1, 65535, 65536, 70000}));
}

TEST(FrameIdUnwrapper, SwitchesToSixtyFourBitsWhenAnExtendedIdArrives) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  EXPECT_EQ(Unwrap(unwrapper, {65535, 65536, 65537}), (std::vector<uint64_t>{65535, 65536, 65537}));
  EXPECT_EQ(unwrapper.width(), IdWidth::k64Bit);
}

TEST(FrameIdUnwrapper, ResetStartsANewCount) {
  FrameIdUnwrapper unwrapper(IdWidth::k16BitSkipZero);
  unwrapper.Next(500);
  unwrapper.Reset();
  EXPECT_EQ(unwrapper.Next(7), 7u);
}

TEST(ArrivalOnMonotonicClock, MovesTheWallClockArrivalOntoTheMonotonicClock) {
  constexpr int64_t kMs = 1'000'000;
  // Arrived 3 ms ago on the wall clock: 3 ms ago on the monotonic one.
  EXPECT_EQ(ArrivalOnMonotonicClock(500 * kMs, 1'700'000'000'000 * kMs,
                                    1'700'000'000'000 * kMs - 3 * kMs),
            497 * kMs);
  EXPECT_EQ(ArrivalOnMonotonicClock(500 * kMs, 1'700'000'000'000 * kMs, 0), 500 * kMs);
}

TEST(ArrivalOnMonotonicClock, AWallClockJumpOfAnHourNeitherStampsTheFutureNorAnHourBack) {
  constexpr int64_t kMs = 1'000'000, kHour = 3'600'000 * kMs;
  const int64_t arrived = 1'700'000'000'000 * kMs;
  // The wall clock set back an hour after the frame arrived (age -1 h).
  EXPECT_EQ(ArrivalOnMonotonicClock(500 * kMs, arrived - kHour + 2 * kMs, arrived), 500 * kMs);
  // Set forward an hour (age +1 h): not an hour before now.
  EXPECT_EQ(ArrivalOnMonotonicClock(500 * kMs, arrived + kHour + 2 * kMs, arrived), 500 * kMs);
}

}  // namespace
}  // namespace iris::drivers::aravis
