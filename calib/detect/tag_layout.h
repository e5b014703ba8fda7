// What the aprilgrid detector's stages share about a tag36h11 tag in
// Kalibr's layout (private to calib).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <map>
#include <optional>

#include "iris/calib/detect.h"
#include "iris/geometry/target.h"

namespace iris::calib {

inline constexpr int kDataBits = 6;  // tag36h11's data bits per side

// A tag's four corners in the image, in the library's order.
using TagQuad = std::array<Eigen::Vector2d, 4>;
// A refined position per corner of a tag; nullopt where none was found.
using CornerFits = std::array<std::optional<Eigen::Vector2d>, 4>;
using TagsById = std::map<int, AprilTagDetection>;

// Around a tag corner of Kalibr's layout the pattern is a pure X-junction
// (the tag's black border, the crossing square, the two white gaps) out to
// the nearer of the border's width and the gap's. In tag bits.
inline double PureRadiusBits(const geometry::AprilGridSpec& grid) {
  const double bits = kDataBits + 2 * grid.border_bits;
  return std::min(double(grid.border_bits), grid.tag_spacing * bits);
}

// Pixels per tag bit near corner k of a tag, from its two edges.
inline double BitPx(const TagQuad& quad, int k, int border_bits) {
  const double edges = (quad[size_t(k)] - quad[size_t((k + 3) % 4)]).norm() +
                       (quad[size_t((k + 1) % 4)] - quad[size_t(k)]).norm();
  return edges / 2 / (kDataBits + 2 * border_bits);
}

// Each corner's fit where there is one, else the quad's.
inline TagQuad FittedOrQuad(const CornerFits& fit, const TagQuad& quad) {
  TagQuad best;
  for (size_t k = 0; k < 4; ++k) best[k] = fit[k].value_or(quad[k]);
  return best;
}

}  // namespace iris::calib
