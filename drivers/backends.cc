#include "iris/drivers/backends.h"

#include "iris/sim/sim_camera.h"

namespace iris::drivers {

const CameraRegistry& AllBackends() {
  static const CameraRegistry* const registry = [] {
    auto* r = new CameraRegistry;
    r->Add(sim::MakeSimBackend());
    return r;
  }();
  return *registry;
}

}  // namespace iris::drivers
