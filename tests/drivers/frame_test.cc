#include "iris/drivers/frame.h"

#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace iris::drivers {
namespace {

TEST(BufferPool, ReusesReleasedBuffers) {
  auto pool = BufferPool::Create();
  const uint8_t* first = nullptr;
  {
    std::shared_ptr<uint8_t> buffer = pool->Acquire(1024);
    first = buffer.get();
    EXPECT_EQ(pool->OutstandingBuffers(), 1u);
    EXPECT_EQ(pool->FreeBuffers(), 0u);
  }
  EXPECT_EQ(pool->OutstandingBuffers(), 0u);
  EXPECT_EQ(pool->FreeBuffers(), 1u);
  std::shared_ptr<uint8_t> again = pool->Acquire(1024);
  EXPECT_EQ(again.get(), first);
  EXPECT_EQ(pool->FreeBuffers(), 0u);
}

TEST(BufferPool, CountsOutstandingAndFreeBuffers) {
  auto pool = BufferPool::Create();
  std::vector<std::shared_ptr<uint8_t>> held;
  for (int i = 0; i < 3; ++i) held.push_back(pool->Acquire(64));
  EXPECT_EQ(pool->OutstandingBuffers(), 3u);
  held.pop_back();
  EXPECT_EQ(pool->OutstandingBuffers(), 2u);
  EXPECT_EQ(pool->FreeBuffers(), 1u);
  // Copies share one buffer: it returns when the last copy goes.
  std::shared_ptr<uint8_t> copy = held[0];
  held.clear();
  EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  copy.reset();
  EXPECT_EQ(pool->OutstandingBuffers(), 0u);
  EXPECT_EQ(pool->FreeBuffers(), 3u);
}

TEST(BufferPool, KeepsAtMostMaxFreeBuffers) {
  auto pool = BufferPool::Create(2);
  std::vector<std::shared_ptr<uint8_t>> held;
  for (int i = 0; i < 5; ++i) held.push_back(pool->Acquire(64));
  held.clear();
  EXPECT_EQ(pool->OutstandingBuffers(), 0u);
  EXPECT_EQ(pool->FreeBuffers(), 2u);
}

TEST(BufferPool, HandsOutWholeBuffersWhenTheIdleOnesAreTooSmall) {
  auto pool = BufferPool::Create();
  pool->Acquire(16).reset();
  std::shared_ptr<uint8_t> big = pool->Acquire(1 << 16);
  std::memset(big.get(), 0x5A, 1 << 16);  // all of it is writable
  EXPECT_EQ(big.get()[(1 << 16) - 1], 0x5A);
  EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  big.reset();
  // An idle buffer serves a smaller request.
  std::shared_ptr<uint8_t> small = pool->Acquire(8);
  EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  EXPECT_EQ(pool->FreeBuffers(), 1u);
}

TEST(BufferPool, FramesOutliveThePool) {
  auto pool = BufferPool::Create();
  std::weak_ptr<BufferPool> weak_pool = pool;
  const std::vector<uint8_t> pixels(16, 9);
  auto frame = Frame::FromBytes(4, 4, PixelFormat::kMono8, pixels, 0, pool.get());
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  pool.reset();
  EXPECT_TRUE(weak_pool.expired());
  EXPECT_EQ(frame->Row(3)[3], 9);  // still readable
  Frame copy = *frame;
  frame = absl::InternalError("drop the frame");
  EXPECT_EQ(copy.Row(0)[0], 9);
  copy = Frame{};  // the buffer is freed, not returned to the dead pool
}

TEST(FrameFromBytes, CopiesPackedPixels) {
  std::vector<uint8_t> pixels = {1, 2, 3, 4, 5, 6};
  auto frame = Frame::FromBytes(3, 2, PixelFormat::kMono8, pixels);
  ASSERT_TRUE(frame.ok()) << frame.status();
  pixels[0] = 99;  // a copy, not a view
  EXPECT_EQ(frame->Row(0)[0], 1);
  EXPECT_EQ(frame->Row(1)[2], 6);
  EXPECT_EQ(frame->stride, 3);
  EXPECT_EQ(frame->size_bytes, 6u);
  EXPECT_GT(frame->host_timestamp_ns, 0);
  EXPECT_LE(frame->host_timestamp_ns, MonotonicNowNs());
}

TEST(FrameFromBytes, KeepsAGivenStride) {
  const std::vector<uint8_t> bytes = {1, 2, 3, 0, 4, 5, 6, 0};
  auto frame = Frame::FromBytes(3, 2, PixelFormat::kMono8, bytes, 4);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->stride, 4);
  EXPECT_EQ(frame->size_bytes, 8u);
  EXPECT_EQ(frame->Row(1)[0], 4);
}

TEST(FrameFromBytes, PacksByBytesPerPixel) {
  const std::vector<uint8_t> bytes(2 * 2 * 3);
  auto frame = Frame::FromBytes(2, 2, PixelFormat::kBgr8, bytes);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->stride, 6);
  auto mono16 = Frame::FromBytes(2, 3, PixelFormat::kMono16, bytes);
  ASSERT_TRUE(mono16.ok()) << mono16.status();
  EXPECT_EQ(mono16->stride, 4);
}

TEST(FrameFromBytes, MjpegTakesAllBytesAndNoStride) {
  const std::vector<uint8_t> bytes(123, 7);
  auto frame = Frame::FromBytes(640, 480, PixelFormat::kMjpeg, bytes, 2000);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_EQ(frame->stride, 0);
  EXPECT_EQ(frame->size_bytes, 123u);
}

TEST(FrameFromBytes, RejectsTooFewBytes) {
  const std::vector<uint8_t> bytes(11);
  auto frame = Frame::FromBytes(3, 2, PixelFormat::kYuyv, bytes);
  ASSERT_EQ(frame.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(frame.status().message().find("needs 12 bytes, got 11"), absl::string_view::npos)
      << frame.status();
}

TEST(FrameFromBytes, RejectsStrideShorterThanARow) {
  const std::vector<uint8_t> bytes(100);
  auto frame = Frame::FromBytes(4, 2, PixelFormat::kRgb8, bytes, 11);
  ASSERT_EQ(frame.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(frame.status().message().find("stride 11"), absl::string_view::npos) << frame.status();
}

TEST(FrameFromBytes, RejectsEmptySize) {
  const std::vector<uint8_t> bytes(100);
  EXPECT_EQ(Frame::FromBytes(0, 2, PixelFormat::kMono8, bytes).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Frame::FromBytes(2, -1, PixelFormat::kMono8, bytes).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(FrameFromBytes, UsesThePool) {
  auto pool = BufferPool::Create();
  const std::vector<uint8_t> bytes(16);
  {
    auto frame = Frame::FromBytes(4, 4, PixelFormat::kMono8, bytes, 0, pool.get());
    ASSERT_TRUE(frame.ok()) << frame.status();
    EXPECT_EQ(pool->OutstandingBuffers(), 1u);
  }
  EXPECT_EQ(pool->OutstandingBuffers(), 0u);
  EXPECT_EQ(pool->FreeBuffers(), 1u);
}

TEST(PixelFormat, NamesRoundTrip) {
  for (PixelFormat format : kAllPixelFormats) {
    auto parsed = ParsePixelFormat(PixelFormatName(format));
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    EXPECT_EQ(*parsed, format);
  }
  EXPECT_EQ(PixelFormatName(PixelFormat::kBayerGrbg8), "bayer_grbg8");
}

TEST(PixelFormat, UnknownNameListsTheKnownOnes) {
  auto parsed = ParsePixelFormat("rgba8");
  ASSERT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(parsed.status().message().find("'rgba8'"), absl::string_view::npos);
  EXPECT_NE(parsed.status().message().find("mono8, mono16, rgb8"), absl::string_view::npos)
      << parsed.status();
}

TEST(PixelFormat, BytesPerPixelAndStride) {
  EXPECT_EQ(BytesPerPixel(PixelFormat::kMono8), 1);
  EXPECT_EQ(BytesPerPixel(PixelFormat::kMono16), 2);
  EXPECT_EQ(BytesPerPixel(PixelFormat::kRgb8), 3);
  EXPECT_EQ(BytesPerPixel(PixelFormat::kYuyv), 2);
  EXPECT_EQ(BytesPerPixel(PixelFormat::kBayerRggb8), 1);
  EXPECT_EQ(BytesPerPixel(PixelFormat::kMjpeg), 0);
  EXPECT_EQ(PackedStride(PixelFormat::kBgr8, 640), 1920);
  EXPECT_EQ(PackedStride(PixelFormat::kMjpeg, 640), 0);
}

}  // namespace
}  // namespace iris::drivers
