// GenICam pixel formats (PFNC names and values, as GigE Vision and USB3
// Vision cameras announce them) and the Iris PixelFormat each delivers.
//
//   Mono8 -> mono8          BayerRG8 -> bayer_rggb8   RGB8 -> rgb8
//   Mono10/12/14 -> mono16  BayerBG8 -> bayer_bggr8   BGR8 -> bgr8
//   Mono16 -> mono16        BayerGR8 -> bayer_grbg8   YUV422_8 (YUYV) -> yuyv
//                           BayerGB8 -> bayer_gbrg8
//
// 8-bit formats, Mono16, RGB8, BGR8 and YUYV reach Iris without a copy.
// Mono10/12/14 (unpacked: one little-endian 16-bit word per pixel, value in
// the low bits) are scaled up to the full 16 bits on the way in, one copy, so
// that every mono16 frame in Iris uses the whole range (drivers::ToMono8
// needs no bit depth). Packed formats (Mono12Packed, Mono12p...) and 10/12-bit
// Bayer are not supported: a camera that offers only those cannot stream.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "iris/drivers/frame.h"

namespace iris::drivers::aravis {

struct GenicamPixelFormat {
  std::string_view name;  // PFNC name, e.g. "BayerRG8"
  uint32_t pfnc = 0;      // PFNC / GigE Vision value, e.g. 0x01080009
  PixelFormat delivers = PixelFormat::kMono8;
  int significant_bits = 8;  // per sample; fewer than the container's means a rescaling copy
};

// Every format Iris takes, in order of preference for the same PixelFormat
// (for mono16: Mono16, Mono12, Mono14, Mono10).
std::span<const GenicamPixelFormat> SupportedGenicamFormats();

// nullptr for a format Iris does not take.
const GenicamPixelFormat* FindGenicamFormat(uint32_t pfnc);

// True when frames in `format` are rescaled (copied) rather than handed on.
bool NeedsRescale(const GenicamPixelFormat& format);

// Of the camera's formats (PFNC values), the ones that deliver `wanted`,
// best first; empty when none does.
std::vector<const GenicamPixelFormat*> FormatsDelivering(PixelFormat wanted,
                                                         std::span<const uint32_t> available);

// Scales `count` little-endian samples with `significant_bits` in the low
// bits to the full 16 bits (v << (16 - bits) | v >> (2 * bits - 16), so that
// full scale stays full scale). `out` may alias `in`.
void RescaleToMono16(const uint8_t* in, size_t count, int significant_bits, uint8_t* out);

}  // namespace iris::drivers::aravis
