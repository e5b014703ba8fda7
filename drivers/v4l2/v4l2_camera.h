// Private to the V4L2 backend: one opened V4L2 capture node as a FrameSource.
// The contract (URIs, controls, buffer ownership, errors) is in
// iris/drivers/v4l2/v4l2_backend.h.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "device.h"
#include "formats.h"
#include "iris/drivers/frame_source.h"
#include "iris/drivers/v4l2/v4l2_backend.h"

namespace iris::drivers::v4l2::internal {

// What the URI asks for; a field Start's StreamConfig leaves unset takes it.
struct StreamDefaults {
  std::optional<drivers::PixelFormat> format;
  int width = 0;
  int height = 0;
  double fps = 0;
  int buffers = 6;
};

// A control as the backend maps it onto V4L2.
struct MappedControl {
  enum class Kind { kExposureUs, kAutoExposure, kGain, kFrameRate, kAutoFocus, kFocus };
  Kind kind = Kind::kGain;
  drivers::ControlInfo info;  // in Iris units
  uint32_t cid = 0;           // 0 for frame_rate (VIDIOC_S_PARM)
  int32_t device_min = 0;     // the driver's range, in its units
  int32_t device_max = 0;
  int32_t auto_item = 0;  // auto_exposure: the V4L2_CID_EXPOSURE_AUTO item meaning "auto"
};

class Stream;

// Counters since Open, shared with the streams (which frames may keep alive).
struct StreamCounters {
  std::atomic<uint64_t> frames_delivered{0};
  std::atomic<uint64_t> frames_copied{0};     // a reserve buffer's: copied, requeued at once
  std::atomic<uint64_t> buffers_rejected{0};  // V4L2_BUF_FLAG_ERROR or truncated: requeued
};

class V4l2Camera : public drivers::FrameSource {
 public:
  // Opens the node, checks that it streams video capture, and reads its
  // formats and controls. `uri` becomes Info().uri.
  static absl::StatusOr<std::unique_ptr<V4l2Camera>> Open(std::shared_ptr<V4l2Syscalls> syscalls,
                                                          const std::string& path, std::string uri,
                                                          StreamDefaults defaults,
                                                          V4l2Options options);
  ~V4l2Camera() override;

  const drivers::CameraInfo& Info() const override { return info_; }
  absl::Status Start(const drivers::StreamConfig& config) override;
  drivers::StreamConfig ActiveConfig() const override;
  absl::StatusOr<drivers::Frame> Grab(absl::Duration timeout) override;
  void Stop() override;

  std::vector<drivers::ControlInfo> Controls() const override;
  absl::StatusOr<double> GetControl(std::string_view name) const override;
  absl::Status SetControl(std::string_view name, double value) override;
  // "frames_delivered", "frames_copied", "buffers_rejected".
  std::map<std::string, uint64_t> Statistics() const override;

 private:
  V4l2Camera(std::shared_ptr<DeviceFd> device, drivers::CameraInfo info,
             std::vector<FormatOffer> offers, StreamDefaults defaults, V4l2Options options);
  void Log(const std::string& message) const;
  absl::Status Negotiate(const drivers::StreamConfig& config);
  void ProbeControls();
  void UpdateFrameRateRange(uint32_t fourcc, int width, int height);
  const MappedControl* Find(std::string_view name) const;  // under mutex_
  // NotFound listing the controls there are (under mutex_).
  absl::StatusOr<const MappedControl*> FindOrError(std::string_view name) const;
  absl::StatusOr<int32_t> ReadDevice(uint32_t cid, std::string_view name) const;
  absl::Status WriteDevice(uint32_t cid, int32_t value, std::string_view name);
  absl::StatusOr<double> ReadFrameRate() const;
  absl::Status WriteFrameRate(double fps);

  const std::shared_ptr<DeviceFd> device_;
  const drivers::CameraInfo info_;
  const std::vector<FormatOffer> offers_;
  const StreamDefaults defaults_;
  const V4l2Options options_;
  const std::shared_ptr<drivers::BufferPool> pool_;  // for frames copied out of the reserve
  const std::shared_ptr<StreamCounters> counters_;

  std::shared_ptr<Stream> stream_;  // the grabber thread's (Start, Grab, Stop)

  mutable std::mutex mutex_;  // guards what follows; any thread
  drivers::StreamConfig active_;
  std::vector<MappedControl> controls_;
};

}  // namespace iris::drivers::v4l2::internal
