#include "iris/sim/renderer.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cmath>
#include <mutex>
#include <optional>
#include <utility>

#include "absl/status/status.h"
#include "parallel.h"
#include "pattern.h"
#include "print_effects.h"
#include "random.h"
#include "views.h"

namespace iris::sim {
namespace {

// Homogeneous board coordinates of a pixel corner's ray, and the pattern
// segments (x, y) it hits.
struct CornerSample {
  float x, y, w;
  int segment_x;  // kMiss when the ray does not reach the board plane
  int segment_y;
};

constexpr int kMiss = -1;
// A pixel whose corners span at most this many cells is checked cell by cell
// before it is supersampled.
constexpr int kMaxBlockCells = 16;

// board_from_ray maps a ray (x, y, 1) to homogeneous board coordinates on
// z = 0: the inverse of [r1 r2 t] of cam_from_board. nullopt when the camera
// lies in the board plane (the board is seen edge-on).
std::optional<std::array<double, 9>> BoardFromRay(const geometry::Rigid3& cam_from_board) {
  const auto& r = cam_from_board.rotation;
  const auto& t = cam_from_board.translation;
  const double a = r[0], b = r[1], c = t[0];
  const double d = r[3], e = r[4], f = t[1];
  const double g = r[6], h = r[7], i = t[2];
  const double co00 = e * i - f * h, co01 = f * g - d * i, co02 = d * h - e * g;
  const double det = a * co00 + b * co01 + c * co02;
  if (!(std::abs(det) > 1e-12)) return std::nullopt;
  const double s = 1 / det;
  return std::array<double, 9>{co00 * s, (c * h - b * i) * s, (b * f - c * e) * s,
                               co01 * s, (a * i - c * g) * s, (c * d - a * f) * s,
                               co02 * s, (b * g - a * h) * s, (a * e - b * d) * s};
}

// Fraction of the light reaching each pixel: cos^4 of the pinhole field
// angle, rescaled so that the darkest image corner loses `vignetting`.
std::vector<float> VignetteMap(const geometry::Camera& camera, double vignetting) {
  const int w = camera.width, h = camera.height;
  std::vector<float> map(size_t(w) * size_t(h), 1.0f);
  if (vignetting <= 0) return map;
  const double fx = camera.params[0], fy = camera.params[1];
  const double cx = camera.params[2], cy = camera.params[3];
  auto falloff = [&](double u, double v) {
    const double r2 = std::pow((u - cx) / fx, 2) + std::pow((v - cy) / fy, 2);
    return 1 - 1 / ((1 + r2) * (1 + r2));
  };
  double corner = 0;
  for (double u : {-0.5, w - 0.5})
    for (double v : {-0.5, h - 0.5}) corner = std::max(corner, falloff(u, v));
  if (corner <= 0) return map;
  const double scale = vignetting / corner;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) map[size_t(y) * w + x] = float(1 - scale * falloff(x, y));
  return map;
}

// Sampled Gaussian taps, normalised, out to 3 sigma; empty for no blur.
std::vector<float> GaussianTaps(double sigma) {
  if (!(sigma > 0)) return {};
  const int radius = std::max(1, int(std::ceil(3 * sigma)));
  std::vector<float> taps(size_t(2 * radius + 1));
  double sum = 0;
  for (int k = -radius; k <= radius; ++k) sum += std::exp(-k * k / (2 * sigma * sigma));
  for (int k = -radius; k <= radius; ++k)
    taps[k + radius] = float(std::exp(-k * k / (2 * sigma * sigma)) / sum);
  return taps;
}

// Blurs each row of the w x h image `in` into `out` with the (odd-length)
// Gaussian `taps`, replicating the edge pixels.
void BlurRows(const std::vector<float>& taps, int w, int h, const float* in_image,
              float* out_image) {
  const int radius = int(taps.size()) / 2;
  internal::ParallelRows(h, [&](int row_begin, int row_end) {
    for (int y = row_begin; y < row_end; ++y) {
      const float* in = &in_image[size_t(y) * w];
      float* out = &out_image[size_t(y) * w];
      const int inner_end = std::max(radius, w - radius);
      // Tap by tap over the row's interior: a loop the compiler vectorises.
      std::fill(out + radius, out + inner_end, 0.0f);
      for (int k = -radius; k <= radius; ++k) {
        const float tap = taps[k + radius];
        const float* shifted = in + k;
        for (int x = radius; x < inner_end; ++x) out[x] += tap * shifted[x];
      }
      // The ends, replicating the edge pixels.
      auto clamped = [&](int x) {
        float sum = 0;
        for (int k = -radius; k <= radius; ++k)
          sum += taps[k + radius] * in[std::clamp(x + k, 0, w - 1)];
        return sum;
      };
      for (int x = 0; x < std::min(radius, w); ++x) out[x] = clamped(x);
      for (int x = inner_end; x < w; ++x) out[x] = clamped(x);
    }
  });
}

// Linear sensor: grey = white * albedo * light, light = vignetting *
// exposure / 10 ms * gain. White paper at 10 ms collects `full_well`
// electrons, so the photon noise variance in grey levels is
// grey * (white / full_well) * gain.
struct Sensor {
  Sensor(const SimScene& scene, const Exposure& exposure) {
    const double gain = std::pow(10.0, exposure.gain_db / 20);
    scale = float(scene.white * (exposure.exposure_us / 10000) * gain);
    shot_per_level = scene.shot_noise ? float(scene.white / scene.full_well * gain) : 0.0f;
    read_variance = float(scene.read_noise * scene.read_noise);
    noisy = shot_per_level > 0 || read_variance > 0;
  }

  float scale;
  float shot_per_level;
  float read_variance;
  bool noisy;
};

// The sensor pass over the w x h image `source` (row-blurred albedo): the
// column blur, light, noise and quantisation into Mono8, or Mono16 (65535 is
// 255, keeping the levels' fractions) with `stride` = 2 * w.
void ExposeRows(const SimScene& scene, const Sensor& sensor, const std::vector<float>& taps,
                const float* source, const float* vignette, uint64_t sequence, bool mono16,
                int stride, uint8_t* pixels) {
  const int w = scene.camera.width, h = scene.camera.height;
  const int radius = int(taps.size()) / 2;
  // The cameras of a rig draw noise of their own (camera 0's is a single camera's).
  const uint64_t noise_seed =
      scene.rig && scene.rig->index > 0
          ? internal::StreamSeed(scene.seed, internal::Stream::kRigCameraNoise,
                                 uint64_t(scene.rig->index))
          : scene.seed;
  internal::ParallelRows(h, [&](int row_begin, int row_end) {
    std::vector<float> level(size_t(w), 0.0f);
    for (int y = row_begin; y < row_end; ++y) {
      if (radius > 0) {
        std::fill(level.begin(), level.end(), 0.0f);
        for (int k = -radius; k <= radius; ++k) {
          const float tap = taps[k + radius];
          const float* in = source + size_t(std::clamp(y + k, 0, h - 1)) * w;
          for (int x = 0; x < w; ++x) level[x] += tap * in[x];
        }
      } else {
        std::copy(source + size_t(y) * w, source + size_t(y + 1) * w, level.begin());
      }
      const float* light = &vignette[size_t(y) * w];
      for (int x = 0; x < w; ++x) level[x] *= sensor.scale * light[x];
      if (sensor.noisy) {
        // One generator per row: the image does not depend on the thread split.
        internal::FastNormal normal(
            internal::StreamSeed(noise_seed, internal::Stream::kNoise, sequence, uint64_t(y)));
        for (int x = 0; x < w; ++x) {
          const float variance =
              sensor.read_variance + sensor.shot_per_level * std::max(level[x], 0.0f);
          level[x] += std::sqrt(variance) * normal.Next();
        }
      }
      uint8_t* out = pixels + size_t(y) * size_t(stride);
      if (mono16) {
        for (int x = 0; x < w; ++x) {
          const auto value = uint16_t(std::clamp(level[x], 0.0f, 255.0f) * 257.0f + 0.5f);
          out[2 * x] = uint8_t(value & 0xFF);  // little-endian
          out[2 * x + 1] = uint8_t(value >> 8);
        }
      } else {
        for (int x = 0; x < w; ++x) out[x] = uint8_t(std::clamp(level[x], 0.0f, 255.0f) + 0.5f);
      }
    }
  });
}

}  // namespace

Renderer::Renderer(SimScene scene) : scene_(std::move(scene)) {}
Renderer::~Renderer() = default;

absl::StatusOr<std::unique_ptr<Renderer>> Renderer::Create(const SimScene& scene) {
  const geometry::Camera& camera = scene.camera;
  const int w = camera.width, h = camera.height;
  if (w <= 0 || h <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("scene '{}': image size must be positive, got {}x{}", scene.name, w, h));
  }
  if (scene.supersample < 1) {
    return absl::InvalidArgumentError(
        fmt::format("scene '{}': supersample must be >= 1, got {}", scene.name, scene.supersample));
  }
  std::unique_ptr<Renderer> renderer(new Renderer(scene));
  std::vector<float>& rays = renderer->ray_grid_;
  rays.resize(size_t(w + 1) * size_t(h + 1) * 2);
  // The first pixel corner the lens cannot unproject, if any.
  std::mutex failure_mutex;
  std::optional<std::array<double, 2>> failure;
  std::atomic<bool> failed{false};
  internal::ParallelRows(h + 1, [&](int row_begin, int row_end) {
    for (int j = row_begin; j < row_end && !failed; ++j) {
      for (int i = 0; i <= w; ++i) {
        const std::array<double, 2> corner{i - 0.5, j - 0.5};
        const auto ray = camera.CamFromImg(corner);
        if (!ray) {
          std::lock_guard lock(failure_mutex);
          if (!failure) failure = corner;
          failed = true;
          return;
        }
        float* out = &rays[(size_t(j) * (w + 1) + i) * 2];
        out[0] = float((*ray)[0]);
        out[1] = float((*ray)[1]);
      }
    }
  });
  if (failure) {
    return absl::InvalidArgumentError(fmt::format(
        "scene '{}': the {} lens with distortion [{}] cannot be inverted at pixel ({}, {}) "
        "of the {}x{} image; expected distortion that stays one-to-one over the whole image",
        scene.name, geometry::ModelName(camera.model), fmt::join(camera.Distortion(), ", "),
        (*failure)[0], (*failure)[1], w, h));
  }
  renderer->pattern_ = std::make_unique<internal::Pattern>(
      scene.target, float(scene.black / scene.white), float(scene.background), scene.corner_squares,
      scene.invert);
  renderer->vignette_ = VignetteMap(camera, scene.vignetting);
  return renderer;
}

void Renderer::RenderRows(const std::array<double, 9>& g, bool front, int row_begin, int row_end,
                          float* albedo) const {
  const int w = scene_.camera.width;
  const internal::Pattern& pattern = *pattern_;
  const float* table = pattern.Albedos(front).data();
  const float background = pattern.background();
  const int n = std::max(scene_.supersample, 1);
  const float inv_samples = 1.0f / float(n * n);

  auto cell_of = [&](float x, float y, float hw) {
    if (!(hw > 0)) return kMiss;
    const float inv = 1.0f / hw;
    return pattern.Cell(x * inv, y * inv);
  };
  auto fill_row = [&](int j, std::vector<CornerSample>& row) {
    const float* ray = &ray_grid_[size_t(j) * (w + 1) * 2];
    for (int i = 0; i <= w; ++i) {
      const double rx = ray[2 * i], ry = ray[2 * i + 1];
      CornerSample& c = row[i];
      c.x = float(g[0] * rx + g[1] * ry + g[2]);
      c.y = float(g[3] * rx + g[4] * ry + g[5]);
      c.w = float(g[6] * rx + g[7] * ry + g[8]);
      if (c.w > 0) {
        const float inv = 1.0f / c.w;
        c.segment_x = pattern.SegmentX(c.x * inv);
        c.segment_y = pattern.SegmentY(c.y * inv);
      } else {
        c.segment_x = c.segment_y = kMiss;
      }
    }
  };

  std::vector<CornerSample> top(w + 1), bottom(w + 1);
  fill_row(row_begin, top);
  for (int j = row_begin; j < row_end; ++j) {
    fill_row(j + 1, bottom);
    float* out = albedo + size_t(j) * w;
    for (int i = 0; i < w; ++i) {
      const CornerSample& c00 = top[i];
      const CornerSample& c10 = top[i + 1];
      const CornerSample& c01 = bottom[i];
      const CornerSample& c11 = bottom[i + 1];
      const int misses = (c00.segment_x == kMiss) + (c10.segment_x == kMiss) +
                         (c01.segment_x == kMiss) + (c11.segment_x == kMiss);
      if (misses == 4) {
        out[i] = background;  // rays that miss the plane form a convex set
        continue;
      }
      if (misses == 0) {
        // The footprint lies in the convex hull of its corners, so within the
        // block of cells their segments span; one albedo there is the answer.
        const int x0 = std::min({c00.segment_x, c10.segment_x, c01.segment_x, c11.segment_x});
        const int x1 = std::max({c00.segment_x, c10.segment_x, c01.segment_x, c11.segment_x});
        const int y0 = std::min({c00.segment_y, c10.segment_y, c01.segment_y, c11.segment_y});
        const int y1 = std::max({c00.segment_y, c10.segment_y, c01.segment_y, c11.segment_y});
        const float first = table[pattern.CellOf(x0, y0)];
        bool uniform = (x1 - x0 + 1) * (y1 - y0 + 1) <= kMaxBlockCells;
        for (int sy = y0; sy <= y1 && uniform; ++sy)
          for (int sx = x0; sx <= x1 && uniform; ++sx)
            uniform = table[pattern.CellOf(sx, sy)] == first;
        if (uniform) {
          out[i] = first;
          continue;
        }
      }
      // An edge crosses the pixel: average n x n samples, bilinear between the
      // corners (exact in homogeneous board coordinates: the map is projective).
      // The samples form an n-rooks pattern (one per coarse cell, and each of
      // the n^2 columns and rows holds one) so that an edge near a pixel axis
      // still sees n^2 coverage levels, not n.
      float sum = 0;
      for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          const float s = (float(a * n + b) + 0.5f) * inv_samples;
          const float t = (float(b * n + a) + 0.5f) * inv_samples;
          const float lx = c00.x + t * (c01.x - c00.x), rx = c10.x + t * (c11.x - c10.x);
          const float ly = c00.y + t * (c01.y - c00.y), ry = c10.y + t * (c11.y - c10.y);
          const float lw = c00.w + t * (c01.w - c00.w), rw = c10.w + t * (c11.w - c10.w);
          const int sample = cell_of(lx + s * (rx - lx), ly + s * (ry - ly), lw + s * (rw - lw));
          sum += sample == kMiss ? background : table[sample];
        }
      }
      out[i] = sum * inv_samples;
    }
    std::swap(top, bottom);
  }
}

void Renderer::RenderAlbedoInto(const geometry::Rigid3& cam_from_board, float* albedo) const {
  const int w = scene_.camera.width, h = scene_.camera.height;
  const auto board_from_ray = BoardFromRay(cam_from_board);
  if (!board_from_ray) {
    std::fill(albedo, albedo + size_t(w) * size_t(h), pattern_->background());
    return;
  }
  const bool front = internal::BoardFacesCamera(scene_.target, cam_from_board);
  internal::ParallelRows(h, [&](int row_begin, int row_end) {
    RenderRows(*board_from_ray, front, row_begin, row_end, albedo);
  });
}

std::vector<float> Renderer::RenderAlbedo(const geometry::Rigid3& cam_from_board) const {
  std::vector<float> albedo(size_t(scene_.camera.width) * size_t(scene_.camera.height));
  RenderAlbedoInto(cam_from_board, albedo.data());
  return albedo;
}

drivers::Frame Renderer::Render(uint64_t sequence, const Exposure& exposure,
                                drivers::BufferPool* pool) const {
  const int w = scene_.camera.width, h = scene_.camera.height;
  // Scratch images reused from frame to frame: fresh multi-megabyte buffers
  // cost more in page faults than the rendering itself. (Locals refer to this
  // thread's instances; the worker threads below must not name them.)
  thread_local std::vector<float> albedo_scratch, rows_scratch;
  std::vector<float>& albedo = albedo_scratch;
  std::vector<float>& blurred_rows = rows_scratch;
  albedo.resize(size_t(w) * size_t(h));
  // A board moving during the exposure leaves the average of where it was.
  const std::vector<geometry::Rigid3> poses =
      internal::PosesDuringExposure(scene_, sequence, exposure.exposure_us * 1e-6);
  RenderAlbedoInto(poses.front(), albedo.data());
  if (poses.size() > 1) {
    thread_local std::vector<float> sample_scratch;
    std::vector<float>& sample = sample_scratch;
    sample.resize(albedo.size());
    for (size_t i = 1; i < poses.size(); ++i) {
      RenderAlbedoInto(poses[i], sample.data());
      for (size_t k = 0; k < albedo.size(); ++k) albedo[k] += sample[k];
    }
    const float weight = 1.0f / float(poses.size());
    for (float& a : albedo) a *= weight;
  }
  // Light on the board (gradient, glare) as at mid-exposure.
  if (const auto lighting = internal::BoardLighting::ForView(
          scene_, CamFromBoardForFrame(scene_, sequence), sequence)) {
    internal::ParallelRows(h, [&](int row_begin, int row_end) {
      lighting->Apply(w, row_begin, row_end, albedo.data());
    });
  }

  // Separable Gaussian blur: rows here, columns fused into the sensor pass.
  const std::vector<float> taps = GaussianTaps(scene_.blur_sigma_px);
  const int radius = int(taps.size()) / 2;
  if (radius > 0) {
    blurred_rows.resize(albedo.size());
    BlurRows(taps, w, h, albedo.data(), blurred_rows.data());
  }
  const float* source = radius > 0 ? blurred_rows.data() : albedo.data();

  // Mono16 keeps the levels' fractions: 65535 is 255.
  const bool mono16 = scene_.format == drivers::PixelFormat::kMono16;
  const int stride = mono16 ? 2 * w : w;
  const size_t size = size_t(stride) * size_t(h);
  std::shared_ptr<uint8_t> buffer =
      pool != nullptr
          ? pool->Acquire(size)
          : std::shared_ptr<uint8_t>(new uint8_t[size], std::default_delete<uint8_t[]>());
  uint8_t* pixels = buffer.get();
  ExposeRows(scene_, Sensor(scene_, exposure), taps, source, vignette_.data(), sequence, mono16,
             stride, pixels);
  if (scene_.jpeg_quality > 0 && !mono16) {
    [[maybe_unused]] const bool coded = internal::JpegRoundTrip(scene_.jpeg_quality, w, h, pixels);
    assert(coded);  // OpenCV encodes and decodes any Mono8 image
  }

  drivers::Frame frame;
  frame.width = w;
  frame.height = h;
  frame.stride = stride;
  frame.format = mono16 ? drivers::PixelFormat::kMono16 : drivers::PixelFormat::kMono8;
  frame.size_bytes = size;
  frame.data = std::move(buffer);
  frame.sequence = sequence;
  frame.device_timestamp_ns = int64_t(std::llround(double(sequence) * 1e9 / scene_.fps));
  frame.host_timestamp_ns = frame.device_timestamp_ns;  // not grabbed: as if it came on time
  return frame;
}

}  // namespace iris::sim
