// EncodedFrames and EncoderSlots (service/server/encoded_frames.h): a frame
// is encoded once for every stream that asks for the same thing, and no more
// encodes run at once than there are slots.
#include "encoded_frames.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace iris::service {
namespace {

drivers::Frame GreyFrame(uint64_t sequence) {
  std::vector<uint8_t> pixels(64 * 48);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = uint8_t(i * 7 + sequence);
  absl::StatusOr<drivers::Frame> frame =
      drivers::Frame::FromBytes(64, 48, drivers::PixelFormat::kMono8, pixels);
  EXPECT_TRUE(frame.ok()) << frame.status();
  frame->sequence = sequence;
  frame->host_timestamp_ns = int64_t(sequence) * 33'000'000;
  return *frame;
}

FrameSpec Png() {
  FrameSpec spec;
  spec.encoding = v1::ENCODING_PNG;
  return spec;
}

TEST(EncodedFrames, StreamsAskingForTheSameFrameShareOneEncode) {
  EncoderSlots slots(1);
  EncodedFrames encoded(Png(), nullptr, &slots);
  const drivers::Frame frame = GreyFrame(5);
  std::vector<std::shared_ptr<const v1::Frame>> messages(16);
  std::vector<std::thread> streams;
  for (size_t i = 0; i < messages.size(); ++i) {
    streams.emplace_back([&, i] {
      absl::StatusOr<std::shared_ptr<const v1::Frame>> message = encoded.MessageOf(frame);
      ASSERT_TRUE(message.ok()) << message.status();
      messages[i] = *message;
    });
  }
  for (auto& stream : streams) stream.join();
  EXPECT_EQ(encoded.encodes(), 1u);
  for (const auto& message : messages) EXPECT_EQ(message, messages[0]);
  EXPECT_EQ(messages[0]->sequence(), 5u);
  EXPECT_EQ(messages[0]->encoding(), v1::ENCODING_PNG);
  EXPECT_EQ(messages[0]->width(), 64);
  EXPECT_EQ(messages[0]->data().substr(1, 3), "PNG");
}

TEST(EncodedFrames, EachNewFrameIsEncodedOnceAndCarriesItsOwnSequence) {
  EncoderSlots slots(1);
  EncodedFrames encoded(Png(), nullptr, &slots);
  for (uint64_t sequence = 1; sequence <= 3; ++sequence) {
    const drivers::Frame frame = GreyFrame(sequence);
    for (int stream = 0; stream < 4; ++stream) {
      absl::StatusOr<std::shared_ptr<const v1::Frame>> message = encoded.MessageOf(frame);
      ASSERT_TRUE(message.ok()) << message.status();
      EXPECT_EQ((*message)->sequence(), sequence);
      EXPECT_EQ((*message)->host_timestamp_ns(), frame.host_timestamp_ns);
    }
    EXPECT_EQ(encoded.encodes(), sequence);
  }
}

TEST(EncodedFrames, AStreamBehindTheOthersDoesNotMakeTheNewerFrameBeEncodedAgain) {
  EncoderSlots slots(1);
  EncodedFrames encoded(Png(), nullptr, &slots);
  ASSERT_TRUE(encoded.MessageOf(GreyFrame(2)).ok());
  absl::StatusOr<std::shared_ptr<const v1::Frame>> older = encoded.MessageOf(GreyFrame(1));
  ASSERT_TRUE(older.ok()) << older.status();
  EXPECT_EQ((*older)->sequence(), 1u);
  ASSERT_TRUE(encoded.MessageOf(GreyFrame(2)).ok());
  EXPECT_EQ(encoded.encodes(), 2u);
}

TEST(EncodedFrames, RawFramesKeepTheCameraBytes) {
  EncoderSlots slots(1);
  EncodedFrames encoded(FrameSpec{}, nullptr, &slots);
  const drivers::Frame frame = GreyFrame(2);
  absl::StatusOr<std::shared_ptr<const v1::Frame>> message = encoded.MessageOf(frame);
  ASSERT_TRUE(message.ok()) << message.status();
  EXPECT_EQ((*message)->encoding(), v1::ENCODING_RAW);
  ASSERT_EQ((*message)->data().size(), frame.size_bytes);
  EXPECT_TRUE(std::equal(frame.Bytes().begin(), frame.Bytes().end(),
                         reinterpret_cast<const uint8_t*>((*message)->data().data())));
}

TEST(EncoderSlots, NeverRunsMoreHoldersAtOnceThanItHasSlots) {
  EncoderSlots slots(2);
  std::atomic<int> holding{0};
  std::atomic<int> most{0};
  std::vector<std::thread> encoders;
  for (int i = 0; i < 8; ++i) {
    encoders.emplace_back([&] {
      for (int round = 0; round < 200; ++round) {
        const auto slot = slots.Acquire();
        const int now = ++holding;
        int seen = most.load();
        while (now > seen && !most.compare_exchange_weak(seen, now)) {
        }
        std::this_thread::yield();
        --holding;
      }
    });
  }
  for (auto& encoder : encoders) encoder.join();
  EXPECT_LE(most.load(), 2);
  EXPECT_GE(most.load(), 1);
}

TEST(EncoderSlots, TheDefaultLeavesACoreFree) {
  const int cores = int(std::thread::hardware_concurrency());
  EXPECT_EQ(EncoderSlots::DefaultSlots(), std::max(1, cores - 1));
}

}  // namespace
}  // namespace iris::service
