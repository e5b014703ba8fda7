#include "image_files.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <iterator>

#include "absl/status/status.h"

namespace iris::cli {

namespace fs = std::filesystem;

namespace {

std::string LowerExtension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  return ext;
}

}  // namespace

bool IsImageFile(const fs::path& path) {
  const std::string ext = LowerExtension(path);
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
         ext == ".tiff";
}

absl::StatusOr<std::vector<fs::path>> ListImageFiles(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    return absl::InvalidArgumentError(fmt::format("--images {}: no such folder", dir));
  }
  if (!fs::is_directory(dir, ec)) {
    return absl::InvalidArgumentError(fmt::format("--images {}: not a folder", dir));
  }
  std::vector<fs::path> images;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_regular_file(ec) && IsImageFile(it->path())) images.push_back(it->path());
  }
  if (ec) {
    return absl::InvalidArgumentError(
        fmt::format("--images {}: cannot list: {}", dir, ec.message()));
  }
  if (images.empty()) {
    return absl::InvalidArgumentError(
        fmt::format("--images {}: no images (png, jpg, jpeg) in the folder", dir));
  }
  std::sort(images.begin(), images.end());
  return images;
}

absl::StatusOr<std::vector<uint8_t>> ReadImageFile(const fs::path& path, int64_t max_pixels) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) return absl::NotFoundError(fmt::format("cannot be read: {}", ec.message()));
  // A PNG of 16-bit RGBA, uncompressed, with room for chunks.
  if (size > uintmax_t(8 * max_pixels + (16 << 20))) {
    return absl::ResourceExhaustedError(
        fmt::format("the file is {} MiB, more than an image of at most {:.0f} MP needs", size >> 20,
                    double(max_pixels) * 1e-6));
  }
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) return absl::NotFoundError("cannot be read");
  return bytes;
}

std::string SkipReason(const fs::path& path, const absl::Status& status) {
  const std::string ext = LowerExtension(path);
  if (ext == ".bmp" || ext == ".tif" || ext == ".tiff") {
    return "cannot be read as an image: only PNG and JPEG are read (their size is checked "
           "before decoding); convert it";
  }
  if (status.code() == absl::StatusCode::kResourceExhausted) {
    return fmt::format("too large: {} (--max-megapixels)", std::string(status.message()));
  }
  return fmt::format("cannot be read as an image (corrupt, truncated or not an image): {}",
                     std::string(status.message()));
}

}  // namespace iris::cli
