#include "iris/backends/backends.h"

#include "iris/sim/sim_camera.h"
#if IRIS_HAVE_ARAVIS
#include "iris/drivers/aravis/aravis_backend.h"
#endif
#if IRIS_HAVE_LIBCAMERA
#include "iris/drivers/libcamera/libcamera_backend.h"
#endif
#if IRIS_HAVE_V4L2
#include "iris/drivers/v4l2/v4l2_backend.h"
#endif

namespace iris::backends {

using drivers::CameraRegistry;

const CameraRegistry& AllBackends() {
  static const CameraRegistry* const registry = [] {
    auto* r = new CameraRegistry;
    r->Add(sim::MakeSimBackend());
#if IRIS_HAVE_ARAVIS
    r->Add(drivers::aravis::MakeAravisBackend());
#endif
#if IRIS_HAVE_LIBCAMERA
    r->Add(drivers::libcam::MakeLibcameraBackend());
#endif
#if IRIS_HAVE_V4L2
    r->Add(drivers::v4l2::MakeV4l2Backend());
#endif
    return r;
  }();
  return *registry;
}

}  // namespace iris::backends
