// Conversions between Iris's C++ types and the iris.v1 messages.
#pragma once

#include "iris/drivers/frame_source.h"
#include "iris/v1/camera.pb.h"

namespace iris::service {

v1::PixelFormat ToProto(drivers::PixelFormat format);
// nullopt for PIXEL_FORMAT_UNSPECIFIED.
std::optional<drivers::PixelFormat> FromProto(v1::PixelFormat format);
v1::VideoFormat ToProto(const drivers::FormatDescriptor& format);
v1::Control ToProto(const drivers::ControlInfo& info, double value);

}  // namespace iris::service
