#include "iris/drivers/aravis/pixel_formats.h"

namespace iris::drivers::aravis {
namespace {

// Values from the GenICam Pixel Format Naming Convention (PFNC), which
// GigE Vision and USB3 Vision share; <arvenums.h> has the same numbers.
constexpr GenicamPixelFormat kFormats[] = {
    {"Mono8", 0x01080001, PixelFormat::kMono8, 8},
    {"Mono16", 0x01100007, PixelFormat::kMono16, 16},
    {"Mono12", 0x01100005, PixelFormat::kMono16, 12},
    {"Mono14", 0x01100025, PixelFormat::kMono16, 14},
    {"Mono10", 0x01100003, PixelFormat::kMono16, 10},
    {"BayerRG8", 0x01080009, PixelFormat::kBayerRggb8, 8},
    {"BayerBG8", 0x0108000B, PixelFormat::kBayerBggr8, 8},
    {"BayerGR8", 0x01080008, PixelFormat::kBayerGrbg8, 8},
    {"BayerGB8", 0x0108000A, PixelFormat::kBayerGbrg8, 8},
    {"RGB8", 0x02180014, PixelFormat::kRgb8, 8},
    {"BGR8", 0x02180015, PixelFormat::kBgr8, 8},
    {"YUV422_8", 0x02100032, PixelFormat::kYuyv, 8},
};

}  // namespace

std::span<const GenicamPixelFormat> SupportedGenicamFormats() { return kFormats; }

const GenicamPixelFormat* FindGenicamFormat(uint32_t pfnc) {
  for (const GenicamPixelFormat& format : kFormats) {
    if (format.pfnc == pfnc) return &format;
  }
  return nullptr;
}

bool NeedsRescale(const GenicamPixelFormat& format) {
  return format.delivers == PixelFormat::kMono16 && format.significant_bits < 16;
}

std::vector<const GenicamPixelFormat*> FormatsDelivering(PixelFormat wanted,
                                                         std::span<const uint32_t> available) {
  std::vector<const GenicamPixelFormat*> found;
  for (const GenicamPixelFormat& format : kFormats) {  // in order of preference
    if (format.delivers != wanted) continue;
    for (uint32_t pfnc : available) {
      if (pfnc == format.pfnc) {
        found.push_back(&format);
        break;
      }
    }
  }
  return found;
}

void RescaleToMono16(const uint8_t* in, size_t count, int significant_bits, uint8_t* out) {
  const int up = 16 - significant_bits;
  const int down = significant_bits - up;  // refills the low bits from the top ones
  const uint32_t mask = (1u << significant_bits) - 1;
  for (size_t i = 0; i < count; ++i) {
    const uint32_t v = (uint32_t(in[2 * i]) | uint32_t(in[2 * i + 1]) << 8) & mask;
    const uint32_t scaled = (v << up) | (down > 0 ? v >> down : 0);
    out[2 * i] = uint8_t(scaled & 0xFF);
    out[2 * i + 1] = uint8_t(scaled >> 8);
  }
}

}  // namespace iris::drivers::aravis
