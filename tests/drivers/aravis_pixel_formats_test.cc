#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "iris/drivers/aravis/pixel_formats.h"

namespace iris::drivers::aravis {
namespace {

TEST(GenicamPixelFormats, MapPfncValuesOntoIrisFormats) {
  struct Case {
    uint32_t pfnc;
    PixelFormat format;
  };
  for (const Case& c : {Case{0x01080001, PixelFormat::kMono8},
                        {0x01100007, PixelFormat::kMono16},
                        {0x01100005, PixelFormat::kMono16},
                        {0x01080009, PixelFormat::kBayerRggb8},
                        {0x0108000B, PixelFormat::kBayerBggr8},
                        {0x01080008, PixelFormat::kBayerGrbg8},
                        {0x0108000A, PixelFormat::kBayerGbrg8},
                        {0x02180014, PixelFormat::kRgb8},
                        {0x02180015, PixelFormat::kBgr8},
                        {0x02100032, PixelFormat::kYuyv}}) {
    const GenicamPixelFormat* format = FindGenicamFormat(c.pfnc);
    ASSERT_NE(format, nullptr) << std::hex << c.pfnc;
    EXPECT_EQ(format->delivers, c.format) << format->name;
  }
}

TEST(GenicamPixelFormats, PackedAndUyvyFormatsAreNotTaken) {
  EXPECT_EQ(FindGenicamFormat(0x010C0006), nullptr);  // Mono12Packed
  EXPECT_EQ(FindGenicamFormat(0x0210001F), nullptr);  // YUV422Packed (UYVY)
  EXPECT_EQ(FindGenicamFormat(0x01100009), nullptr);  // BayerRG10 (no 16-bit Bayer in Iris)
}

TEST(GenicamPixelFormats, OnlyTwelveAndTenBitMonoNeedRescaling) {
  EXPECT_TRUE(NeedsRescale(*FindGenicamFormat(0x01100005)));   // Mono12
  EXPECT_TRUE(NeedsRescale(*FindGenicamFormat(0x01100003)));   // Mono10
  EXPECT_FALSE(NeedsRescale(*FindGenicamFormat(0x01100007)));  // Mono16
  EXPECT_FALSE(NeedsRescale(*FindGenicamFormat(0x01080001)));  // Mono8
}

TEST(GenicamPixelFormats, PrefersSixteenBitMonoOverTwelve) {
  const std::vector<uint32_t> camera = {0x01080001, 0x01100005, 0x01100007};
  std::vector<const GenicamPixelFormat*> found = FormatsDelivering(PixelFormat::kMono16, camera);
  ASSERT_EQ(found.size(), 2u);
  EXPECT_EQ(found[0]->name, "Mono16");
  EXPECT_EQ(found[1]->name, "Mono12");
  EXPECT_TRUE(FormatsDelivering(PixelFormat::kYuyv, camera).empty());
}

TEST(GenicamPixelFormats, RescalingKeepsBlackAndFullScale) {
  // Mono12 samples 0, 4095, 2048 (little-endian words).
  const std::vector<uint8_t> in = {0x00, 0x00, 0xFF, 0x0F, 0x00, 0x08};
  std::vector<uint8_t> out(in.size());
  RescaleToMono16(in.data(), 3, 12, out.data());
  auto word = [&out](int i) { return out[2 * i] | out[2 * i + 1] << 8; };
  EXPECT_EQ(word(0), 0);
  EXPECT_EQ(word(1), 65535);
  EXPECT_EQ(word(2), 0x8008);
}

TEST(GenicamPixelFormats, RescalingIgnoresBitsAboveTheSignificantOnes) {
  const std::vector<uint8_t> in = {0xFF, 0xF3};  // junk above bit 9 of a Mono10 sample
  std::vector<uint8_t> out(2);
  RescaleToMono16(in.data(), 1, 10, out.data());
  EXPECT_EQ(out[0] | out[1] << 8, 65535);
}

}  // namespace
}  // namespace iris::drivers::aravis
