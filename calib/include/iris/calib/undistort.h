// Undistortion by a precomputed map: built once per (calibration, output
// camera), then applied to every frame in fixed point.
//
// The output is an ideal pinhole camera (`UndistortedCamera` picks one, or
// bring your own). For every output pixel the map holds the source pixel that
// sees the same ray, quantised to 1/32 px (OpenCV's INTER_BITS = 5), and
// `Apply` samples it bilinearly with OpenCV's fixed-point arithmetic: with the
// same positions the grey values are bit-identical to cv::remap(INTER_LINEAR)
// with CV_16SC2 maps.
//
// Conventions (docs/CONVENTIONS.md): pixel (0,0) is the centre of the
// top-left pixel; a w x h image covers [-0.5, w-0.5] x [-0.5, h-0.5].
// A source position inside that area is sampled, the outermost pixels
// replicated over the last half pixel; outside it (or where the lens model
// folds back) the output is black (0). OpenCV's BORDER_CONSTANT instead
// blends the outermost half pixel with black.
//
// Example:
//   absl::StatusOr<UndistortMap> map =
//       UndistortMap::Create(calibration.camera, {.balance = 0});
//   if (!map.ok()) return map.status();
//   // In the grabber, once per frame, shared by every undistorted consumer:
//   absl::StatusOr<drivers::Frame> undistorted =
//       map->Apply(frame, {.threads = 2, .pool = pool.get()});
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/camera_models.h"

namespace iris::drivers {
class WorkerPool;
}  // namespace iris::drivers

namespace iris::calib {

struct UndistortedCameraOptions {
  // How much of the source the output shows, in [0, 1]:
  //   0: only pixels the source saw: the largest view without black borders;
  //   1: every source pixel: the smallest view holding the whole image.
  // In between, the field of view (1/f) and the centre of view are
  // interpolated linearly between the two.
  //
  // WARNING: not OpenCV's definitions. cv::getOptimalNewCameraMatrix(alpha)
  // fits fx and fy independently (the output pixels stop being square) and
  // interpolates the matrix entries; cv::fisheye's
  // estimateNewCameraMatrixForUndistortRectify(balance) interpolates the
  // focal length (not its inverse) between bounds from the four edge
  // midpoints only, so its balance 1 cuts the corners of a wide lens. Here
  // the output keeps the source's pixel aspect fy/fx, balance 0 never shows
  // black and balance 1 never cuts the source.
  double balance = 0;
  // Output size in pixels; 0 keeps the source's (for a scaled output pass
  // e.g. width = source.width / 2, height = source.height / 2).
  int width = 0;
  int height = 0;
};

// The pinhole camera of the undistorted image (model pinhole, the output size,
// fx fy cx cy). Found by sampling the source border every pixel through the
// exact inverse model (geometry::Camera::CamFromImg), and checked: at balance
// 0 the whole output area maps inside the source image (it is shrunk until it
// does, for lenses where the inscribed rectangle is not where the edges are
// innermost).
//
// Border points the model cannot invert (beyond 90 degrees off-axis for a
// fisheye kb4, or a distortion that folds) are left out of the balance-1 view:
// a perspective image cannot hold them.
// InvalidArgument for balance outside [0, 1], a negative size, or a lens whose
// border mostly cannot be inverted.
absl::StatusOr<geometry::Camera> UndistortedCamera(const geometry::Camera& source,
                                                   const UndistortedCameraOptions& options = {});

struct UndistortApplyOptions {
  // Threads sharing the rows, 1 to 8; the caller is one of them. Helper
  // threads start on the first call that wants them and live as long as the
  // map. A second Apply on the same map at the same time runs on its caller
  // alone. The bytes do not depend on the thread count.
  int threads = 1;
  // Supplies the output pixels when given (borrowed for the call).
  drivers::BufferPool* pool = nullptr;
  // false forces the portable scalar code (tests, benchmarks); the bytes are
  // the same. Otherwise AVX2 is used when the CPU has it (checked at run time).
  bool use_simd = true;
};

// Output pixel -> source pixel, precomputed. Immutable after Create; Apply is
// thread-safe. Move-only.
//
// Memory: 4 bytes per output pixel that reads the source interior (the
// integer source offset with the two 5-bit fractions packed in), plus a short
// list of the pixels along the image border.
class UndistortMap {
 public:
  // The map from `source` (any model) to `output`, which must be a pinhole
  // camera (geometry::ModelId::kPinhole) of positive size.
  static absl::StatusOr<UndistortMap> Create(const geometry::Camera& source,
                                             const geometry::Camera& output);
  // The same, with the output camera turned by `output_from_source` (a
  // rotation, row-major): a rectified view, as cv::initUndistortRectifyMap
  // takes R (e.g. StereoRectification's R1, stereo.h) and P's left 3x3 as
  // the output camera. InvalidArgument when it is not a rotation.
  static absl::StatusOr<UndistortMap> Create(const geometry::Camera& source,
                                             const geometry::Camera& output,
                                             const std::array<double, 9>& output_from_source);
  // Shorthand for Create(source, UndistortedCamera(source, options)).
  static absl::StatusOr<UndistortMap> Create(const geometry::Camera& source,
                                             const UndistortedCameraOptions& options = {});

  UndistortMap(UndistortMap&&) noexcept;
  UndistortMap& operator=(UndistortMap&&) noexcept;
  ~UndistortMap();

  const geometry::Camera& source() const { return source_; }
  const geometry::Camera& output() const { return output_; }

  // The source position output pixel (x, y) samples: quantised to 1/32 px,
  // clamped to the outermost pixel centres near the border. nullopt where the
  // output is black, or (x, y) is outside the output.
  std::optional<std::array<double, 2>> SourcePixel(int x, int y) const;

  // Undistorts a Mono8 or Bgr8 frame of the source's size into a packed frame
  // of the same format and the output's size, keeping sequence and
  // timestamps. InvalidArgument for another format, another size, a buffer
  // smaller than stride * height, or threads outside 1..8.
  //
  // WARNING: rows padded beyond the packed stride cost one extra copy of the
  // input; cameras that pad should be converted (drivers::ToMono8) first.
  absl::StatusOr<drivers::Frame> Apply(const drivers::Frame& in,
                                       const UndistortApplyOptions& options = {}) const;

 private:
  struct Run;
  struct EdgeTap;
  class Builder;

  UndistortMap();
  void ApplyRows(const uint8_t* src, int bytes_per_pixel, bool use_simd, int row_begin, int row_end,
                 uint8_t* out) const;

  geometry::Camera source_;
  geometry::Camera output_;
  std::array<double, 9> output_from_source_{1, 0, 0, 0, 1, 0, 0, 0, 1};
  // Per output row y, its runs are runs_[row_runs_[y] .. row_runs_[y + 1]).
  std::vector<Run> runs_;
  std::vector<int32_t> row_runs_;
  std::vector<uint32_t> entries_;                 // interior pixels, in output order
  std::vector<EdgeTap> edge_taps_;                // border pixels, in output order
  std::vector<int64_t> row_cost_;                 // prefix sums of the work per row, for splitting
  std::unique_ptr<drivers::WorkerPool> helpers_;  // null once moved from
};

}  // namespace iris::calib
