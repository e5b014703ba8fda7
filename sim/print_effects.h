// What prints and rooms do to a board's image beyond the pattern itself
// (private to sim): uneven light, a specular glare patch, JPEG compression.
//
// Lighting acts on the board's radiance before the optics (blur, vignetting)
// and the sensor, in units of white paper under full light:
//   radiance = albedo * (1 - gradient * t) + glare * exp(-|q|^2 / 2)
// t runs from 0 to 1 across the board's outline in the image, along a
// direction drawn per view; q is the pixel's offset from the glare's centre
// in units of its radius, both drawn per view on the board (so the patch
// lies over a few squares or tags, foreshortened with the board). Past
// white (255) the sensor clips: a strong patch hides what lies under it.
//
// A view's draws come from (seed, view): the same view lit the same way in
// every frame that holds it.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "iris/drivers/frame.h"
#include "iris/geometry/rigid3.h"
#include "iris/sim/scene.h"

namespace iris::sim::internal {

class BoardLighting {
 public:
  // nullopt when the scene has neither a gradient nor glare.
  static std::optional<BoardLighting> ForView(const SimScene& scene,
                                              const geometry::Rigid3& cam_from_board,
                                              uint64_t sequence);

  // Lights rows [row_begin, row_end) of a width-wide albedo image in place.
  void Apply(int width, int row_begin, int row_end, float* albedo) const;

  // The glare's centre in the image (pixels), for tests.
  const std::array<double, 2>& glare_centre() const { return glare_centre_; }

 private:
  double gradient_ = 0;
  std::array<double, 2> direction_{1, 0};  // unit, image axes: the light falls along it
  double t_offset_ = 0, t_scale_ = 0;      // t = clamp(p . direction * t_scale_ + t_offset_)
  double glare_ = 0;
  std::array<double, 2> glare_centre_{};
  std::array<double, 4> glare_from_pixel_{};  // 2x2, row-major: pixel offset to q
};

// The view whose draws frame `sequence` uses: the random view it shows
// (with smooth motion, the one held or being left), or the scripted pose's
// index.
uint64_t ViewOfFrame(const SimScene& scene, uint64_t sequence);

// Compresses packed Mono8 pixels (width x height, stride = width) as JPEG at
// `quality` (1..100) and decodes them again in place, through the drivers'
// codec (drivers::EncodeAs, drivers::ToMono8), as a camera's MJPEG stream
// delivers them. False if the codec failed (the pixels are then unchanged).
bool JpegRoundTrip(int quality, int width, int height, uint8_t* pixels);

}  // namespace iris::sim::internal
