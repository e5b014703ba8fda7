#include "iris/image/decode.h"

#include <fmt/format.h>
#include <jerror.h>
#include <png.h>

#include <algorithm>
#include <csetjmp>
#include <cstdio>
#include <optional>
#include <utility>
// jpeglib.h needs size_t and FILE declared before it.
#include <jpeglib.h>

namespace iris::image {
namespace {

constexpr uint8_t kPngSignature[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

// PNG polls the cancel callback every few rows, which keeps it cheap and the
// stop prompt (a row of a 50 MP image decodes in microseconds); libjpeg
// calls its progress monitor once per scanline call and per input row of
// a progressive file.
constexpr int kRowsPerCancelCheck = 16;
// A progressive JPEG can repeat scans without limit, each a pass over the
// whole image; real encoders write about ten.
constexpr int kMaxJpegScans = 1000;
// Ancillary PNG chunks (text, ICC profiles) are decompressed into memory:
// bounded here, not by the image limits.
constexpr png_alloc_size_t kMaxPngChunkBytes = 8 << 20;

std::optional<ImageFormat> Sniff(std::span<const uint8_t> bytes) {
  if (bytes.size() >= sizeof(kPngSignature) &&
      std::equal(std::begin(kPngSignature), std::end(kPngSignature), bytes.begin())) {
    return ImageFormat::kPng;
  }
  if (bytes.size() >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF) {
    return ImageFormat::kJpeg;
  }
  return std::nullopt;
}

absl::Status NotAnImage(std::span<const uint8_t> bytes) {
  std::string start;
  for (size_t i = 0; i < std::min<size_t>(bytes.size(), 8); ++i) {
    start += fmt::format("{:02x}", bytes[i]);
  }
  return absl::InvalidArgumentError(fmt::format("not a PNG or JPEG ({} bytes starting {})",
                                                bytes.size(),
                                                start.empty() ? "with nothing" : start));
}

absl::Status CheckPixels(const ImageHeader& header, const DecodeLimits& limits) {
  if (header.width <= 0 || header.height <= 0) {
    return absl::InvalidArgumentError(fmt::format("{} declares {}x{} pixels: corrupt",
                                                  FormatName(header.format), header.width,
                                                  header.height));
  }
  if (header.Pixels() > limits.max_pixels) {
    return absl::ResourceExhaustedError(
        fmt::format("{} declares {}x{} pixels ({:.1f} MP); at most {:.1f} MP are accepted",
                    FormatName(header.format), header.width, header.height,
                    double(header.Pixels()) * 1e-6, double(limits.max_pixels) * 1e-6));
  }
  return absl::OkStatus();
}

bool Cancelled(const DecodeLimits& limits) { return limits.cancelled && limits.cancelled(); }

absl::Status CancelledError(ImageFormat format) {
  return absl::CancelledError(fmt::format("{} decoding was cancelled", FormatName(format)));
}

// ---- JPEG (libjpeg-turbo) ----

// libjpeg reports through these callbacks; they leave libjpeg by longjmp to
// the frame that set `jump`, which then destroys the decompressor.
struct JpegErrors {
  jpeg_error_mgr mgr;
  jpeg_progress_mgr progress;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {};
  bool cancelled = false;
  const DecodeLimits* limits = nullptr;
};

[[noreturn]] void JpegFail(j_common_ptr cinfo) {
  auto* errors = reinterpret_cast<JpegErrors*>(cinfo->err);
  std::longjmp(errors->jump, 1);
}

[[noreturn]] void JpegErrorExit(j_common_ptr cinfo) {
  auto* errors = reinterpret_cast<JpegErrors*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, errors->message);
  JpegFail(cinfo);
}

// Warnings about the data (libjpeg fills what is missing with grey and goes
// on) make the image corrupt; the others (an unusual JFIF version, an Adobe
// transform) do not.
void JpegEmitMessage(j_common_ptr cinfo, int level) {
  if (level >= 0) return;  // traces
  switch (cinfo->err->msg_code) {
    case JWRN_JPEG_EOF:
    case JWRN_HIT_MARKER:
    case JWRN_MUST_RESYNC:
    case JWRN_HUFF_BAD_CODE:
    case JWRN_BOGUS_PROGRESSION:
      JpegErrorExit(cinfo);
    default:
      break;
  }
}

void JpegProgress(j_common_ptr cinfo) {
  auto* errors = reinterpret_cast<JpegErrors*>(cinfo->err);
  if (Cancelled(*errors->limits)) {
    errors->cancelled = true;
    JpegFail(cinfo);
  }
  const auto* decompress = reinterpret_cast<j_decompress_ptr>(cinfo);
  if (decompress->input_scan_number > kMaxJpegScans) {
    std::snprintf(errors->message, sizeof(errors->message), "more than %d scans", kMaxJpegScans);
    JpegFail(cinfo);
  }
}

// Owns a decompressor; its errors longjmp to the guard's caller.
class JpegReader {
 public:
  explicit JpegReader(const DecodeLimits& limits) {
    cinfo_.err = jpeg_std_error(&errors_.mgr);
    errors_.mgr.error_exit = JpegErrorExit;
    errors_.mgr.emit_message = JpegEmitMessage;
    errors_.progress.progress_monitor = JpegProgress;
    errors_.limits = &limits;
    jpeg_create_decompress(&cinfo_);
    cinfo_.progress = &errors_.progress;
  }
  ~JpegReader() { jpeg_destroy_decompress(&cinfo_); }
  JpegReader(const JpegReader&) = delete;
  JpegReader& operator=(const JpegReader&) = delete;

  absl::Status Failure() const {
    if (errors_.cancelled) return CancelledError(ImageFormat::kJpeg);
    return absl::InvalidArgumentError(
        fmt::format("JPEG is corrupt or truncated: {}", errors_.message));
  }

  jpeg_decompress_struct cinfo_{};
  JpegErrors errors_;
};

// Runs `step`; false when libjpeg gave up (see JpegReader::Failure). Not
// inlined (setjmp), and `step` must hold nothing with a destructor where
// libjpeg can fail.
template <typename Step>
bool JpegGuarded(JpegReader* reader, Step&& step) {
  if (setjmp(reader->errors_.jump) != 0) return false;
  step();
  return true;
}

absl::StatusOr<ImageHeader> JpegHeader(JpegReader* reader, std::span<const uint8_t> bytes) {
  j_decompress_ptr cinfo = &reader->cinfo_;
  if (!JpegGuarded(reader, [&] {
        jpeg_mem_src(cinfo, bytes.data(), static_cast<unsigned long>(bytes.size()));
        jpeg_read_header(cinfo, TRUE);
      })) {
    return reader->Failure();
  }
  return ImageHeader{ImageFormat::kJpeg, int64_t(cinfo->image_width), int64_t(cinfo->image_height)};
}

absl::StatusOr<GreyImageBuffer> DecodeJpeg(std::span<const uint8_t> bytes,
                                           const DecodeLimits& limits) {
  JpegReader reader(limits);
  absl::StatusOr<ImageHeader> header = JpegHeader(&reader, bytes);
  if (!header.ok()) return header.status();
  if (absl::Status s = CheckPixels(*header, limits); !s.ok()) return s;
  j_decompress_ptr cinfo = &reader.cinfo_;
  if (cinfo->jpeg_color_space == JCS_CMYK || cinfo->jpeg_color_space == JCS_YCCK) {
    return absl::InvalidArgumentError("JPEG is CMYK: only grey, YCbCr and RGB JPEGs are read");
  }
  GreyImageBuffer grey;
  grey.width = int(header->width);
  grey.height = int(header->height);
  grey.pixels.resize(size_t(header->Pixels()));
  uint8_t* const pixels = grey.pixels.data();
  const size_t width = size_t(grey.width);
  if (!JpegGuarded(&reader, [&] {
        cinfo->out_color_space = JCS_GRAYSCALE;
        jpeg_start_decompress(cinfo);
        while (cinfo->output_scanline < cinfo->output_height) {
          JSAMPROW row = pixels + size_t(cinfo->output_scanline) * width;
          jpeg_read_scanlines(cinfo, &row, 1);  // polls JpegProgress first
        }
        // Reads to the end: a file cut after the last row still warns here.
        jpeg_finish_decompress(cinfo);
      })) {
    return reader.Failure();
  }
  return grey;
}

// ---- PNG (libpng) ----

struct PngInput {
  std::span<const uint8_t> bytes;
  size_t at = 0;
  char message[256] = {};
};

void PngRead(png_structp png, png_bytep out, size_t length) {
  auto* input = static_cast<PngInput*>(png_get_io_ptr(png));
  if (input->bytes.size() - input->at < length) {
    png_error(png, "the file ends early (truncated)");
  }
  std::copy_n(input->bytes.data() + input->at, length, out);
  input->at += length;
}

[[noreturn]] void PngError(png_structp png, png_const_charp message) {
  auto* input = static_cast<PngInput*>(png_get_error_ptr(png));
  std::snprintf(input->message, sizeof(input->message), "%s", message);
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}

class PngReader {
 public:
  explicit PngReader(std::span<const uint8_t> bytes) {
    input_.bytes = bytes;
    png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, &input_, PngError, PngWarning);
    if (png_ != nullptr) info_ = png_create_info_struct(png_);
  }
  ~PngReader() { png_destroy_read_struct(&png_, &info_, nullptr); }
  PngReader(const PngReader&) = delete;
  PngReader& operator=(const PngReader&) = delete;

  bool ok() const { return png_ != nullptr && info_ != nullptr; }
  absl::Status Failure() const {
    return absl::InvalidArgumentError(
        fmt::format("PNG is corrupt or truncated: {}", input_.message));
  }

  PngInput input_;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
};

template <typename Step>
bool PngGuarded(PngReader* reader, Step&& step) {
  if (setjmp(png_jmpbuf(reader->png_)) != 0) return false;
  step();
  return true;
}

absl::StatusOr<ImageHeader> PngHeader(PngReader* reader) {
  if (!reader->ok()) return absl::ResourceExhaustedError("libpng could not allocate a reader");
  png_structp png = reader->png_;
  png_infop info = reader->info_;
  if (!PngGuarded(reader, [&] {
        // libpng's own default (1e6 x 1e6) would refuse large sizes as
        // corrupt; the size limit is DecodeLimits', checked next.
        png_set_user_limits(png, PNG_UINT_31_MAX, PNG_UINT_31_MAX);
        png_set_chunk_malloc_max(png, kMaxPngChunkBytes);
        png_set_read_fn(png, &reader->input_, PngRead);
        png_read_info(png, info);
      })) {
    return reader->Failure();
  }
  return ImageHeader{ImageFormat::kPng, int64_t(png_get_image_width(png, info)),
                     int64_t(png_get_image_height(png, info))};
}

absl::StatusOr<GreyImageBuffer> DecodePng(std::span<const uint8_t> bytes,
                                          const DecodeLimits& limits) {
  PngReader reader(bytes);
  absl::StatusOr<ImageHeader> header = PngHeader(&reader);
  if (!header.ok()) return header.status();
  if (absl::Status s = CheckPixels(*header, limits); !s.ok()) return s;
  png_structp png = reader.png_;
  png_infop info = reader.info_;
  int passes = 1;
  size_t row_bytes = 0;
  if (!PngGuarded(&reader, [&] {
        const int color_type = png_get_color_type(png, info);
        const int bit_depth = png_get_bit_depth(png, info);
        if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
        if (color_type == PNG_COLOR_TYPE_GRAY && bit_depth < 8) {
          png_set_expand_gray_1_2_4_to_8(png);
        }
        if (bit_depth == 16) png_set_strip_16(png);
        // Also the alpha that expanding a palette or grey with tRNS adds.
        png_set_strip_alpha(png);
        if ((color_type & PNG_COLOR_MASK_COLOR) != 0) {
          png_set_rgb_to_gray_fixed(png, 1, 29900, 58700);  // OpenCV's weights
        }
        passes = png_set_interlace_handling(png);
        png_read_update_info(png, info);
        row_bytes = png_get_rowbytes(png, info);
      })) {
    return reader.Failure();
  }
  if (row_bytes != size_t(header->width)) {
    return absl::InvalidArgumentError(fmt::format(
        "PNG rows of {} bytes after conversion to grey; expected {}", row_bytes, header->width));
  }
  GreyImageBuffer grey;
  grey.width = int(header->width);
  grey.height = int(header->height);
  grey.pixels.resize(size_t(header->Pixels()));
  uint8_t* const pixels = grey.pixels.data();
  const int height = grey.height;
  bool cancelled = false;
  // Interlaced images come in 7 passes over the same rows, each adding
  // pixels to what is there.
  if (!PngGuarded(&reader, [&] {
        for (int pass = 0; pass < passes && !cancelled; ++pass) {
          for (int y = 0; y < height; ++y) {
            png_read_row(png, pixels + size_t(y) * row_bytes, nullptr);
            if (y % kRowsPerCancelCheck == 0 && Cancelled(limits)) {
              cancelled = true;
              break;
            }
          }
        }
        if (!cancelled) png_read_end(png, nullptr);
      })) {
    return reader.Failure();
  }
  if (cancelled) return CancelledError(ImageFormat::kPng);
  return grey;
}

}  // namespace

std::string_view FormatName(ImageFormat format) {
  return format == ImageFormat::kPng ? "PNG" : "JPEG";
}

absl::StatusOr<ImageHeader> ReadImageHeader(std::span<const uint8_t> bytes) {
  const std::optional<ImageFormat> format = Sniff(bytes);
  if (!format) return NotAnImage(bytes);
  if (*format == ImageFormat::kPng) {
    PngReader reader(bytes);
    return PngHeader(&reader);
  }
  const DecodeLimits limits;
  JpegReader reader(limits);
  return JpegHeader(&reader, bytes);
}

absl::StatusOr<GreyImageBuffer> DecodeGrey(std::span<const uint8_t> bytes,
                                           const DecodeLimits& limits) {
  const std::optional<ImageFormat> format = Sniff(bytes);
  if (!format) return NotAnImage(bytes);
  if (Cancelled(limits)) return CancelledError(*format);
  return *format == ImageFormat::kPng ? DecodePng(bytes, limits) : DecodeJpeg(bytes, limits);
}

MemoryBudget::Lease::Lease(Lease&& other) noexcept
    : budget_(std::exchange(other.budget_, nullptr)), bytes_(std::exchange(other.bytes_, 0)) {}

MemoryBudget::Lease& MemoryBudget::Lease::operator=(Lease&& other) noexcept {
  if (this != &other) {
    if (budget_ != nullptr) budget_->Release(bytes_);
    budget_ = std::exchange(other.budget_, nullptr);
    bytes_ = std::exchange(other.bytes_, 0);
  }
  return *this;
}

MemoryBudget::Lease::~Lease() {
  if (budget_ != nullptr) budget_->Release(bytes_);
}

absl::StatusOr<MemoryBudget::Lease> MemoryBudget::Reserve(int64_t bytes) {
  std::lock_guard lock(mutex_);
  if (bytes > capacity_ - in_use_) {
    return absl::ResourceExhaustedError(fmt::format(
        "decoding needs {} MiB and {} of the {} MiB for images are in use: try again later or "
        "send a smaller image",
        (bytes + (1 << 20) - 1) >> 20, (in_use_ + (1 << 20) - 1) >> 20, capacity_ >> 20));
  }
  in_use_ += bytes;
  return Lease(this, bytes);
}

int64_t MemoryBudget::in_use() const {
  std::lock_guard lock(mutex_);
  return in_use_;
}

void MemoryBudget::Release(int64_t bytes) {
  std::lock_guard lock(mutex_);
  in_use_ -= bytes;
}

}  // namespace iris::image
