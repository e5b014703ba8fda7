// One opened Aravis camera as a FrameSource. Private to drivers/aravis/; the
// contract is in include/iris/drivers/aravis/aravis_backend.h.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "glib_handles.h"
#include "iris/drivers/frame_source.h"

namespace iris::drivers::aravis {

struct StreamOptions {
  int buffers = 8;
  int packet_size = 0;  // 0: the camera's
  bool packet_resend = true;
};

// Takes the opened `camera`; `uri` becomes Info().uri. Reads the camera's
// identity, formats and controls; Unavailable when a GigE Vision camera is
// controlled by someone else.
absl::StatusOr<std::unique_ptr<FrameSource>> MakeAravisSource(GObjectPtr<ArvCamera> camera,
                                                              std::string uri,
                                                              StreamOptions options);

// The formats `camera` can deliver at its largest size and current maximum
// frame rate (for listings).
std::vector<FormatDescriptor> DescribeFormats(ArvCamera* camera);

// What an Aravis camera this process has open reported when it was opened
// (its uri as it was opened); nullopt when none with this model and serial.
std::optional<CameraInfo> FindOpenCamera(const std::string& model, const std::string& serial);

}  // namespace iris::drivers::aravis
