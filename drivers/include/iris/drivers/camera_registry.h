// The backends, and opening a camera by URI.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers {

// One camera stack (sim, V4L2, Aravis, libcamera). Thread-safe.
class CameraBackend {
 public:
  virtual ~CameraBackend() = default;
  virtual std::string_view Scheme() const = 0;  // "sim", "v4l2", ...
  // The cameras present now. No cameras is an empty list, not an error.
  virtual absl::StatusOr<std::vector<CameraInfo>> Enumerate() = 0;
  // `uri.scheme` is Scheme(). NotFound for a camera that is not there,
  // InvalidArgument for a malformed path or query.
  virtual absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) = 0;
};

struct EnumerationResult {
  std::vector<CameraInfo> cameras;
  // One per backend that failed to enumerate; the others still list.
  std::vector<absl::Status> errors;
};

class CameraRegistry {
 public:
  void Add(std::unique_ptr<CameraBackend> backend);

  // Opens `uri`; InvalidArgument naming the known schemes for an unknown one.
  absl::StatusOr<std::unique_ptr<FrameSource>> Open(std::string_view uri) const;
  EnumerationResult EnumerateAll() const;
  std::vector<std::string> Schemes() const;

 private:
  std::vector<std::unique_ptr<CameraBackend>> backends_;
};

}  // namespace iris::drivers
