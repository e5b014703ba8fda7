// Hostile image files, made in the test (of the decoder, the sessions and
// the CLI): small files that declare huge images, a JPEG whose real frame
// hides behind a fake one, and the process's peak memory to check what
// decoding them costs.
#pragma once

#include <zlib.h>

#include <cstdint>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

namespace iris::testing {

inline void PutBe32(std::vector<uint8_t>* out, uint32_t value) {
  for (int shift : {24, 16, 8, 0}) out->push_back(uint8_t(value >> shift));
}

// A PNG chunk: length, type, data, CRC over type and data.
inline void PutPngChunk(std::vector<uint8_t>* out, const char type[4],
                        const std::vector<uint8_t>& data) {
  PutBe32(out, uint32_t(data.size()));
  const size_t type_at = out->size();
  out->insert(out->end(), type, type + 4);
  out->insert(out->end(), data.begin(), data.end());
  PutBe32(out, uint32_t(crc32(0, out->data() + type_at, uInt(out->size() - type_at))));
}

inline std::vector<uint8_t> PngIhdr(uint32_t width, uint32_t height) {
  std::vector<uint8_t> ihdr;
  PutBe32(&ihdr, width);
  PutBe32(&ihdr, height);
  ihdr.insert(ihdr.end(), {8, 0, 0, 0, 0});  // 8-bit grey, deflate, no filter, no interlace
  return ihdr;
}

// A valid 8-bit grey PNG of zeros: width x height pixels in ~1/1000 of
// their size (10000 x 10000 is about 100 KB).
inline std::vector<uint8_t> PngOfZeros(uint32_t width, uint32_t height) {
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  PutPngChunk(&png, "IHDR", PngIhdr(width, height));
  z_stream z{};
  deflateInit(&z, 9);
  const std::vector<uint8_t> row(size_t(width) + 1, 0);  // filter byte 0, then the pixels
  std::vector<uint8_t> idat;
  std::vector<uint8_t> buffer(1 << 16);
  for (uint32_t y = 0; y <= height; ++y) {
    const bool last = y == height;
    z.next_in = const_cast<Bytef*>(row.data());
    z.avail_in = last ? 0 : uInt(row.size());
    do {
      z.next_out = buffer.data();
      z.avail_out = uInt(buffer.size());
      deflate(&z, last ? Z_FINISH : Z_NO_FLUSH);
      idat.insert(idat.end(), buffer.data(), buffer.data() + (buffer.size() - z.avail_out));
    } while (z.avail_out == 0);
  }
  deflateEnd(&z);
  PutPngChunk(&png, "IDAT", idat);
  PutPngChunk(&png, "IEND", {});
  return png;
}

// `png` (as cv::imencode writes it: IHDR first) declaring another size,
// with the IHDR's CRC made right again so that only the size is a lie.
inline std::vector<uint8_t> PngDeclaring(std::vector<uint8_t> png, uint32_t width,
                                         uint32_t height) {
  std::vector<uint8_t> chunk;
  PutPngChunk(&chunk, "IHDR", PngIhdr(width, height));
  std::copy(chunk.begin(), chunk.end(), png.begin() + 8);
  return png;
}

// `jpeg` with a fake 100 x 100 SOF that only a marker walker sees: after
// SOI, a TEM marker (FF 01, which has no length: libjpeg reads none) and an
// APP0 segment of 65535 bytes holding the fake SOF. A walker that reads a
// length after TEM takes the APP0 marker (FF E0) for one, jumps 65504 bytes
// and lands on the fake SOF; libjpeg skips the APP0 and decodes the real
// frame that follows.
inline std::vector<uint8_t> JpegWithHiddenSof(const std::vector<uint8_t>& jpeg) {
  std::vector<uint8_t> out = {0xFF, 0xD8, 0xFF, 0x01, 0xFF, 0xE0, 0xFF, 0xFF};
  const size_t tem_at = 2;
  out.resize(tem_at + 4 + 65535, 0);  // APP0 payload: zeros
  const uint8_t fake_sof[] = {0xFF, 0xC0, 0x00, 0x0B, 0x08, 0x00, 0x64, 0x00, 0x64, 0x01, 0x01};
  std::copy(std::begin(fake_sof), std::end(fake_sof), out.begin() + tem_at + 2 + 0xFFE0);
  out.insert(out.end(), jpeg.begin() + 2, jpeg.end());  // the real file after its SOI
  return out;
}

inline int64_t StatusKiB(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) return std::stoll(line.substr(std::string(key).size()));
  }
  return -1;
}

// How far `work` raised the process's peak resident memory (VmHWM) above
// its resident memory at the start, in MiB. The peak is reset first
// (clear_refs 5), so earlier tests do not hide this one's.
inline double PeakRssGrowthMiB(const std::function<void()>& work) {
  std::ofstream("/proc/self/clear_refs") << "5";
  const int64_t before = StatusKiB("VmRSS:");
  work();
  return double(StatusKiB("VmHWM:") - before) / 1024;
}

}  // namespace iris::testing
