// Folders of calibration images for the offline commands (`iris calibrate
// --images`, `iris rectify`): listing them in name order and reading them
// without trusting their headers.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/image/decode.h"

namespace iris::cli {

// PNG, JPEG, and the BMP and TIFF files that are listed only to be skipped
// with a reason (by extension, any case).
bool IsImageFile(const std::filesystem::path& path);

// The image files of `dir`, sorted by name. InvalidArgument (messages start
// "--images DIR:") when it does not exist, is not a folder, cannot be listed
// or holds no image.
absl::StatusOr<std::vector<std::filesystem::path>> ListImageFiles(const std::string& dir);

// An image file's bytes. Files larger than any PNG or JPEG of
// `max_pixels` grey pixels could be are not read into memory
// (ResourceExhausted); NotFound when it cannot be read.
absl::StatusOr<std::vector<uint8_t>> ReadImageFile(const std::filesystem::path& path,
                                                   int64_t max_pixels);

// Why an image is skipped, for a list of views, from its reading's error.
std::string SkipReason(const std::filesystem::path& path, const absl::Status& status);

}  // namespace iris::cli
