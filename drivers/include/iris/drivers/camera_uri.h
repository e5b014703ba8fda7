// Camera URIs: "<scheme>:<path>[?key=value&key=value]".
//   sim:checkerboard?fx=900&seed=1    v4l2:/dev/video0
//   aravis:Aravis-Fake-GV01           libcamera:/base/soc/i2c0mux/...
#pragma once

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace iris::drivers {

struct CameraUri {
  std::string scheme;
  std::string path;
  std::map<std::string, std::string> query;  // percent-decoded

  // The query value for `key`, or `fallback` when absent.
  std::string Get(std::string_view key, std::string_view fallback = "") const;
  absl::StatusOr<double> GetDouble(std::string_view key, double fallback) const;
  absl::StatusOr<int> GetInt(std::string_view key, int fallback) const;
  // GetInt, then InvalidArgument "camera URI key <key> = <value>: expected
  // <expected>" when the value lies outside [min, max].
  absl::StatusOr<int> GetIntInRange(std::string_view key, int fallback, int min, int max,
                                    std::string_view expected) const;
  // Comma-separated numbers: "dist=-0.28,0.09,0,0,0".
  absl::StatusOr<std::vector<double>> GetDoubles(std::string_view key) const;
  // Errors for query keys outside `known`, so that typos do not pass silently.
  absl::Status CheckKeys(const std::vector<std::string_view>& known) const;

  // The URI text, keys in sorted order and what would end a part early
  // percent-encoded: one spelling per camera, parsed back to this URI.
  std::string ToString() const;
};

// InvalidArgument saying what was expected for a malformed URI.
absl::StatusOr<CameraUri> ParseCameraUri(std::string_view uri);

}  // namespace iris::drivers
