// Camera URIs ("sim:checkerboard?fx=900") into drivers::ParseCameraUri, and
// a parsed sim: URI into sim::SceneFromUri (every key the simulator reads).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "iris/drivers/camera_uri.h"
#include "iris/sim/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto uri = iris::drivers::ParseCameraUri(text);
  if (!uri.ok()) return 0;
  (void)uri->ToString();
  (void)uri->GetInt("width", 640);
  (void)uri->GetDoubles("dist");
  if (uri->scheme == "sim") (void)iris::sim::SceneFromUri(*uri);
  return 0;
}
