#include "print_effects.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <variant>
#include <vector>

#include "iris/drivers/convert.h"
#include "random.h"

namespace iris::sim::internal {
namespace {

// The glare's radius (the Gaussian's sigma) in board pitches (a square, or a
// tag and its gap): above a tenth of its peak it spans 1.3 to 2.6 of them.
constexpr double kMinGlareRadius = 0.3;
constexpr double kMaxGlareRadius = 0.6;
// Board points sampled along each edge of the pattern for its outline.
constexpr int kOutlineSamplesPerEdge = 8;

double Pitch(const geometry::TargetSpec& target) {
  if (const auto* cb = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    return std::min(cb->col_spacing_m, cb->row_spacing_m);
  }
  const auto& grid = std::get<geometry::AprilGridSpec>(target.board);
  return grid.tag_size_m * (1 + grid.tag_spacing);
}

std::optional<std::array<double, 2>> Project(const SimScene& scene,
                                             const geometry::Rigid3& cam_from_board, double x,
                                             double y) {
  const auto point_in_cam = cam_from_board.Apply({x, y, 0});
  if (!(point_in_cam[2] > 0)) return std::nullopt;
  return scene.camera.ImgFromCam(point_in_cam);
}

}  // namespace

uint64_t ViewOfFrame(const SimScene& scene, uint64_t sequence) {
  const auto& scripted = scene.scripted_cam_from_board;
  if (!scripted.empty()) return sequence % scripted.size();
  if (scene.motion == SimScene::Motion::kSmooth) {
    // The view held, or being left (views.cc: SmoothPoseAt).
    return uint64_t(std::floor(double(sequence) / scene.fps / (scene.pause_s + scene.move_s)));
  }
  return sequence / uint64_t(std::max(scene.hold_frames, 1));
}

std::optional<BoardLighting> BoardLighting::ForView(const SimScene& scene,
                                                    const geometry::Rigid3& cam_from_board,
                                                    uint64_t sequence) {
  if (!(scene.gradient > 0) && !(scene.glare > 0)) return std::nullopt;
  // Every draw is made whichever effects are on, so that turning one on does
  // not move the other.
  Random rng(StreamSeed(scene.seed, Stream::kLighting, ViewOfFrame(scene, sequence)));
  const double angle = rng.Uniform(0, 2 * std::numbers::pi);
  const auto extent = scene.target.PatternExtent();
  const double glare_x = rng.Uniform(extent[0], extent[2]);
  const double glare_y = rng.Uniform(extent[1], extent[3]);
  const double radius = Pitch(scene.target) * rng.Uniform(kMinGlareRadius, kMaxGlareRadius);

  BoardLighting lighting;
  lighting.direction_ = {std::cos(angle), std::sin(angle)};
  if (scene.gradient > 0) {
    double lo = std::numeric_limits<double>::infinity();
    double hi = -lo;
    for (int k = 0; k < kOutlineSamplesPerEdge; ++k) {
      const double s = double(k) / kOutlineSamplesPerEdge;
      const double x0 = extent[0], y0 = extent[1], x1 = extent[2], y1 = extent[3];
      for (const auto& [x, y] : {std::pair{x0 + s * (x1 - x0), y0},
                                 {x1, y0 + s * (y1 - y0)},
                                 {x1 - s * (x1 - x0), y1},
                                 {x0, y1 - s * (y1 - y0)}}) {
        const auto pixel = Project(scene, cam_from_board, x, y);
        if (!pixel) continue;
        const double along =
            (*pixel)[0] * lighting.direction_[0] + (*pixel)[1] * lighting.direction_[1];
        lo = std::min(lo, along);
        hi = std::max(hi, along);
      }
    }
    if (hi > lo) {
      lighting.gradient_ = scene.gradient;
      lighting.t_scale_ = 1 / (hi - lo);
      lighting.t_offset_ = -lo / (hi - lo);
    }
  }
  if (scene.glare > 0) {
    const auto centre = Project(scene, cam_from_board, glare_x, glare_y);
    const auto along_x = Project(scene, cam_from_board, glare_x + radius, glare_y);
    const auto along_y = Project(scene, cam_from_board, glare_x, glare_y + radius);
    if (centre && along_x && along_y) {
      // The board's local affine map, its columns the radius along x and y.
      const double a = (*along_x)[0] - (*centre)[0], b = (*along_y)[0] - (*centre)[0];
      const double c = (*along_x)[1] - (*centre)[1], d = (*along_y)[1] - (*centre)[1];
      const double det = a * d - b * c;
      if (std::abs(det) > 1e-9) {
        lighting.glare_ = scene.glare;
        lighting.glare_centre_ = *centre;
        lighting.glare_from_pixel_ = {d / det, -b / det, -c / det, a / det};
      }
    }
  }
  if (lighting.gradient_ == 0 && lighting.glare_ == 0) return std::nullopt;
  return lighting;
}

void BoardLighting::Apply(int width, int row_begin, int row_end, float* albedo) const {
  const auto& m = glare_from_pixel_;
  for (int y = row_begin; y < row_end; ++y) {
    float* row = albedo + size_t(y) * size_t(width);
    if (gradient_ > 0) {
      for (int x = 0; x < width; ++x) {
        const double t =
            std::clamp((x * direction_[0] + y * direction_[1]) * t_scale_ + t_offset_, 0.0, 1.0);
        row[x] *= float(1 - gradient_ * t);
      }
    }
    if (glare_ > 0) {
      const double dy = y - glare_centre_[1];
      for (int x = 0; x < width; ++x) {
        const double dx = x - glare_centre_[0];
        const double qx = m[0] * dx + m[1] * dy, qy = m[2] * dx + m[3] * dy;
        const double r2 = qx * qx + qy * qy;
        if (r2 < 50) row[x] += float(glare_ * std::exp(-0.5 * r2));  // beyond, < 1.4e-11
      }
    }
  }
}

bool JpegRoundTrip(int quality, int width, int height, uint8_t* pixels) {
  drivers::Frame frame;
  frame.width = width;
  frame.height = height;
  frame.stride = width;
  frame.format = drivers::PixelFormat::kMono8;
  frame.size_bytes = size_t(width) * size_t(height);
  frame.data = std::shared_ptr<const uint8_t>(pixels, [](const uint8_t*) {});  // borrowed
  const auto encoded = drivers::EncodeAs(frame, drivers::PixelFormat::kMjpeg, quality);
  if (!encoded.ok()) return false;
  const auto decoded = drivers::ToMono8(*encoded);
  if (!decoded.ok() || decoded->width != width || decoded->height != height) return false;
  for (int y = 0; y < height; ++y) {
    std::memcpy(pixels + size_t(y) * size_t(width), decoded->Row(y), size_t(width));
  }
  return true;
}

}  // namespace iris::sim::internal
