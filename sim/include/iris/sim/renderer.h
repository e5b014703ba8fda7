// Renders the target through the scene's lens, and says exactly where every
// corner landed.
//
// Rendering is by inverse mapping: each pixel's footprint is mapped through
// the exact inverse distortion onto the board plane and the printed pattern
// is integrated over it (supersampled where an edge crosses the pixel). Then
// the light on the board (gradient, glare), blur, vignetting, exposure and
// gain, shot and read noise, 8-bit output (16-bit for mono16), and JPEG
// compression when the scene asks for it.
//
// Conventions: pixel (0,0) is the centre of the top-left pixel, which covers
// [-0.5, 0.5]^2 (OpenCV's convention; the AprilTag library's corners are
// 0.5 px larger). Paper has albedo 1, ink `black / white` (swapped with
// `invert`), the surround `background`; the back of a board is plain grey.
// The light on the board scales the albedo by 1 - gradient * t and adds the
// glare patch (scene.h), giving the radiance. The sensor is linear:
//   grey = white * radiance * vignetting(pixel) * (exposure_us / 10000) * gain,
// gain = 10^(gain_db / 20), plus Gaussian noise of variance
//   read_noise^2 + grey * (white / full_well) * gain      (shot noise)
// then clipped to 0..255 and rounded (mono16: times 257, so 65535 is 255, and
// rounded to 16 bits).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"
#include "iris/geometry/rigid3.h"
#include "iris/sim/scene.h"

namespace iris::sim {
namespace internal {
class Pattern;
}  // namespace internal

struct CornerTruth {
  int id = 0;                     // TargetSpec corner id
  std::array<double, 2> pixel{};  // OpenCV convention: (0,0) centre of the top-left pixel
};

struct FrameTruth {
  uint64_t sequence = 0;
  geometry::Rigid3 cam_from_board;
  std::vector<CornerTruth> corners;  // those inside the image, board facing the camera
};

// The board pose of frame `sequence`: a pure function of the scene (its
// seed or scripted poses), so a run can be reproduced frame by frame. For a
// camera of a rig, cam_from_rig * rig_from_board: every camera of the rig
// sees the same rig_from_board at the same sequence.
geometry::Rigid3 CamFromBoardForFrame(const SimScene& scene, uint64_t sequence);
FrameTruth TruthForFrame(const SimScene& scene, uint64_t sequence);

struct Exposure {
  double exposure_us = 10000;
  double gain_db = 0;
};

class Renderer {
 public:
  // Precomputes the per-pixel rays of the lens; InvalidArgument when the
  // lens cannot be inverted over the image.
  static absl::StatusOr<std::unique_ptr<Renderer>> Create(const SimScene& scene);
  ~Renderer();

  // A Mono8 frame of the scene at `sequence` (Mono16 when the scene's format
  // is mono16; JPEG-compressed and decoded when it sets jpeg_quality), with noise drawn from a
  // generator seeded by (scene.seed, sequence), and the camera's index in a
  // rig (camera 0's noise is a single camera's): the same call gives the same
  // image. Thread-safe (const); uses up to two threads, and keeps two float
  // scratch images per calling thread. `pool` (borrowed) supplies the pixels.
  drivers::Frame Render(uint64_t sequence, const Exposure& exposure,
                        drivers::BufferPool* pool = nullptr) const;
  // The noise-free, unblurred image for a pose, as linear albedo in [0,1].
  std::vector<float> RenderAlbedo(const geometry::Rigid3& cam_from_board) const;

  const SimScene& scene() const { return scene_; }

 private:
  explicit Renderer(SimScene scene);
  void RenderAlbedoInto(const geometry::Rigid3& cam_from_board, float* albedo) const;
  void RenderRows(const std::array<double, 9>& board_from_ray, bool front, int row_begin,
                  int row_end, float* albedo) const;

  SimScene scene_;
  std::vector<float> ray_grid_;  // (w+1) x (h+1) pixel-corner rays, x,y at z=1
  std::unique_ptr<const internal::Pattern> pattern_;
  std::vector<float> vignette_;  // w x h, fraction of the light reaching each pixel
};

}  // namespace iris::sim
