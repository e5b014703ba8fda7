#include "iris/calib/undistort.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "iris/drivers/worker_pool.h"
#include "remap_kernels.h"

namespace iris::calib {
namespace {

constexpr int kMaxThreads = 8;
constexpr int kChunksPerThread = 8;
constexpr int kOne = 1 << internal::kFractionBits;

// Work per pixel, to split rows evenly between threads.
constexpr int64_t kInteriorCost = 16;
constexpr int64_t kBorderCost = 64;
constexpr int64_t kBlackCost = 1;

struct Ray {
  double x;
  double y;
};

// The border of a w x h image's area, [-0.5, w-0.5] x [-0.5, h-0.5], about
// one sample per pixel along each edge, corners included in two edges.
struct BorderSamples {
  std::vector<std::array<double, 2>> top, bottom, left, right;
};

BorderSamples SampleBorder(int width, int height) {
  BorderSamples border;
  for (int i = 0; i <= width; ++i) {
    border.top.push_back({i - 0.5, -0.5});
    border.bottom.push_back({i - 0.5, height - 0.5});
  }
  for (int i = 0; i <= height; ++i) {
    border.left.push_back({-0.5, i - 0.5});
    border.right.push_back({width - 0.5, i - 0.5});
  }
  return border;
}

// Smallest radius (of the ray at z = 1, in any of 16 directions, up to
// `max_radius`) beyond which the model stops moving outwards: rays further
// out would fold back onto pixels that nearer rays already own.
template <typename Model>
double FoldRadius(const double* params, double max_radius) {
  constexpr int kDirections = 16;
  constexpr int kSteps = 4096;
  const double step = max_radius / kSteps;
  double fold = std::numeric_limits<double>::infinity();
  for (int d = 0; d < kDirections; ++d) {
    const double angle = 2 * std::numbers::pi * d / kDirections;
    const double dx = std::cos(angle), dy = std::sin(angle);
    double previous = -1;
    for (int s = 0; s <= kSteps + 1; ++s) {
      const double r = s * step;
      const double point[3] = {r * dx, r * dy, 1};
      double pixel[2];
      if (!Model::ImgFromCam(params, point, pixel)) break;
      const double distance = std::hypot(pixel[0] - params[2], pixel[1] - params[3]);
      if (!(distance > previous)) {
        fold = std::min(fold, r - step);
        break;
      }
      previous = distance;
    }
  }
  return fold;
}

}  // namespace

enum class RunKind : uint8_t { kBlack, kInterior, kBorder };

// Consecutive output pixels [x_begin, x_end) of one row, handled alike.
struct UndistortMap::Run {
  int32_t x_begin;
  int32_t x_end;
  RunKind kind;
  int32_t data;  // first index into entries_ (interior) or edge_taps_ (border)
  int32_t base;  // interior: source pixel index the entries are relative to
};

// A pixel whose 2x2 taps reach past the image: taps clamped to the image.
struct UndistortMap::EdgeTap {
  int32_t top_left;  // source pixel index y0 * width + x0
  uint8_t fx;
  uint8_t fy;
  uint8_t right;  // 1 when x0 + 1 is inside, else the right taps repeat x0
  uint8_t down;   // likewise for y0 + 1
};

namespace {

absl::Status CheckUndistortedCameraOptions(const geometry::Camera& source,
                                           const UndistortedCameraOptions& options) {
  if (!(options.balance >= 0 && options.balance <= 1)) {
    return absl::InvalidArgumentError(
        fmt::format("balance must be in [0, 1], got {}", options.balance));
  }
  if (options.width < 0 || options.height < 0) {
    return absl::InvalidArgumentError(
        fmt::format("output size must be positive (or 0 for the source's), got {}x{}",
                    options.width, options.height));
  }
  if (source.width <= 0 || source.height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("source camera has no size ({}x{})", source.width, source.height));
  }
  return absl::OkStatus();
}

// Where the rays through the source's border cross z = 1: the rectangle that
// holds them all (outer), and the one inside every edge (inner).
struct BorderBounds {
  double outer_x0, outer_x1, outer_y0, outer_y1;
  double inner_x0, inner_x1, inner_y0, inner_y1;
};

absl::StatusOr<BorderBounds> BoundsOfBorderRays(const geometry::Camera& source) {
  // Rays through the border of the source image, edge by edge.
  const BorderSamples border = SampleBorder(source.width, source.height);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  BorderBounds bounds{kInf, -kInf, kInf, -kInf, -kInf, kInf, -kInf, kInf};
  auto unproject_edge = [&](const std::vector<std::array<double, 2>>& pixels, const char* name,
                            std::vector<Ray>* rays) -> absl::Status {
    for (const auto& pixel : pixels) {
      const auto ray = source.CamFromImg(pixel);
      if (!ray) continue;
      rays->push_back({(*ray)[0], (*ray)[1]});
      bounds.outer_x0 = std::min(bounds.outer_x0, (*ray)[0]);
      bounds.outer_x1 = std::max(bounds.outer_x1, (*ray)[0]);
      bounds.outer_y0 = std::min(bounds.outer_y0, (*ray)[1]);
      bounds.outer_y1 = std::max(bounds.outer_y1, (*ray)[1]);
    }
    if (2 * rays->size() < pixels.size()) {
      return absl::InvalidArgumentError(fmt::format(
          "the {} lens ({}x{}) cannot be inverted at {} of the {} points of its {} edge; check "
          "the distortion terms",
          geometry::ModelName(source.model), source.width, source.height,
          pixels.size() - rays->size(), pixels.size(), name));
    }
    return absl::OkStatus();
  };
  std::vector<Ray> top, bottom, left, right;
  for (auto status :
       {unproject_edge(border.top, "top", &top), unproject_edge(border.bottom, "bottom", &bottom),
        unproject_edge(border.left, "left", &left),
        unproject_edge(border.right, "right", &right)}) {
    if (!status.ok()) return status;
  }
  // The rectangle inside every edge (OpenCV's inner rectangle, from every
  // border pixel rather than a 9x9 grid).
  for (const Ray& ray : left) bounds.inner_x0 = std::max(bounds.inner_x0, ray.x);
  for (const Ray& ray : right) bounds.inner_x1 = std::min(bounds.inner_x1, ray.x);
  for (const Ray& ray : top) bounds.inner_y0 = std::max(bounds.inner_y0, ray.y);
  for (const Ray& ray : bottom) bounds.inner_y1 = std::min(bounds.inner_y1, ray.y);
  if (!(bounds.inner_x1 > bounds.inner_x0 && bounds.inner_y1 > bounds.inner_y0)) {
    return absl::InvalidArgumentError(fmt::format(
        "the undistorted {} image has no inner rectangle (x {}..{}, y {}..{} at z = 1); check "
        "the distortion terms",
        geometry::ModelName(source.model), bounds.inner_x0, bounds.inner_x1, bounds.inner_y0,
        bounds.inner_y1));
  }
  return bounds;
}

// The output's pinhole camera at focal length fx = `focal` (fy = aspect * fx),
// looking at (centre_x, centre_y) at z = 1.
struct OutputView {
  int width;
  int height;
  double aspect;
  double centre_x;
  double centre_y;

  absl::StatusOr<geometry::Camera> At(double focal) const {
    const double fy = aspect * focal;
    const std::array<double, 0> no_distortion{};
    return geometry::Camera::Create(geometry::ModelId::kPinhole, width, height, focal, fy,
                                    (width - 1) / 2.0 - focal * centre_x,
                                    (height - 1) / 2.0 - fy * centre_y, no_distortion);
  }
};

// Whether every point of `output_border` (of `camera`'s image) maps inside
// the source's image area.
bool BorderMapsInsideSource(const geometry::Camera& source, const geometry::Camera& camera,
                            const BorderSamples& output_border) {
  constexpr double kTolerancePx = 1e-6;
  for (const auto* edge :
       {&output_border.top, &output_border.bottom, &output_border.left, &output_border.right}) {
    for (const auto& pixel : *edge) {
      const std::array<double, 3> ray = {(pixel[0] - camera.params[2]) / camera.params[0],
                                         (pixel[1] - camera.params[3]) / camera.params[1], 1};
      const auto in_source = source.ImgFromCam(ray);
      if (!in_source || !((*in_source)[0] >= -0.5 - kTolerancePx) ||
          !((*in_source)[0] <= source.width - 0.5 + kTolerancePx) ||
          !((*in_source)[1] >= -0.5 - kTolerancePx) ||
          !((*in_source)[1] <= source.height - 0.5 + kTolerancePx)) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace

absl::StatusOr<geometry::Camera> UndistortedCamera(const geometry::Camera& source,
                                                   const UndistortedCameraOptions& options) {
  if (absl::Status status = CheckUndistortedCameraOptions(source, options); !status.ok()) {
    return status;
  }
  const int width = options.width > 0 ? options.width : source.width;
  const int height = options.height > 0 ? options.height : source.height;
  const absl::StatusOr<BorderBounds> bounds = BoundsOfBorderRays(source);
  if (!bounds.ok()) return bounds.status();
  const BorderBounds& r = *bounds;

  // Focal length fx of the output (fy = aspect * fx): the smallest view that
  // still fits inside the inner rectangle, the largest that holds the outer.
  const double aspect = source.params[1] / source.params[0];
  const double f_inner =
      std::max(width / (r.inner_x1 - r.inner_x0), height / (aspect * (r.inner_y1 - r.inner_y0)));
  const double f_outer =
      std::min(width / (r.outer_x1 - r.outer_x0), height / (aspect * (r.outer_y1 - r.outer_y0)));
  const double b = options.balance;
  double f = 1 / ((1 - b) / f_inner + b / f_outer);
  const OutputView view{
      width, height, aspect,
      (1 - b) * (r.inner_x0 + r.inner_x1) / 2 + b * (r.outer_x0 + r.outer_x1) / 2,
      (1 - b) * (r.inner_y0 + r.inner_y1) / 2 + b * (r.outer_y0 + r.outer_y1) / 2};
  if (b > 0) return view.At(f);

  // Balance 0 promises no black pixel: the whole output area must map inside
  // the source's. Where the edges' innermost points do not bound the
  // inscribed rectangle (tangential or uneven distortion), zoom in until it
  // does.
  const BorderSamples output_border = SampleBorder(width, height);
  for (int attempt = 0; attempt < 1000; ++attempt, f *= 1.001) {
    auto camera = view.At(f);
    if (!camera.ok()) return camera.status();
    if (BorderMapsInsideSource(source, *camera, output_border)) return camera;
  }
  return absl::InvalidArgumentError(fmt::format(
      "found no undistorted {} view of {}x{} without black pixels; check the distortion terms",
      geometry::ModelName(source.model), source.width, source.height));
}

UndistortMap::UndistortMap() : helpers_(std::make_unique<drivers::WorkerPool>()) {}
UndistortMap::UndistortMap(UndistortMap&&) noexcept = default;
UndistortMap& UndistortMap::operator=(UndistortMap&&) noexcept = default;
UndistortMap::~UndistortMap() = default;

absl::StatusOr<UndistortMap> UndistortMap::Create(const geometry::Camera& source,
                                                  const UndistortedCameraOptions& options) {
  auto output = UndistortedCamera(source, options);
  if (!output.ok()) return output.status();
  return Create(source, *output);
}

namespace {

absl::Status CheckMapCameras(const geometry::Camera& source, const geometry::Camera& output) {
  if (output.model != geometry::ModelId::kPinhole) {
    return absl::InvalidArgumentError(fmt::format("the undistorted camera must be pinhole, got {}",
                                                  geometry::ModelName(output.model)));
  }
  if (output.width <= 0 || output.height <= 0 || source.width <= 0 || source.height <= 0) {
    return absl::InvalidArgumentError(
        fmt::format("cameras must have a size, got source {}x{} and output {}x{}", source.width,
                    source.height, output.width, output.height));
  }
  if (!(output.params[0] > 0) || !(output.params[1] > 0)) {
    return absl::InvalidArgumentError(fmt::format(
        "output focal lengths must be positive, got {} {}", output.params[0], output.params[1]));
  }
  const int64_t source_pixels = int64_t(source.width) * source.height;
  if (source_pixels * 3 + internal::kReadSlackPixels * 3 >
      int64_t(std::numeric_limits<int32_t>::max())) {
    return absl::InvalidArgumentError(
        fmt::format("a {}x{} source is too large to undistort", source.width, source.height));
  }
  return absl::OkStatus();
}

// The fold radius of `source` within the rays the output's corners ask for:
// rays beyond the corners are never asked for; beyond the fold radius they
// would alias pixels nearer the centre.
double FoldRadiusForOutput(const geometry::Camera& source, const geometry::Camera& output,
                           const std::array<double, 9>& r) {
  const double ofx = output.params[0], ofy = output.params[1];
  const double ocx = output.params[2], ocy = output.params[3];
  double max_radius = 0;
  for (double u : {-0.5, output.width - 0.5}) {
    for (double v : {-0.5, output.height - 0.5}) {
      // The corner's ray in the source frame: R^T (x, y, 1).
      const double x = (u - ocx) / ofx, y = (v - ocy) / ofy;
      const double sx = r[0] * x + r[3] * y + r[6], sy = r[1] * x + r[4] * y + r[7];
      const double sz = r[2] * x + r[5] * y + r[8];
      if (!(sz > 0)) {  // turned beyond 90 degrees: search as far as a ray can go
        max_radius = std::max(max_radius, 100.0);
        continue;
      }
      max_radius = std::max(max_radius, std::hypot(sx / sz, sy / sz));
    }
  }
  return geometry::VisitModel(source.model, [&](auto model) {
    return FoldRadius<decltype(model)>(source.params.data(), 1.01 * max_radius);
  });
}

}  // namespace

// Appends a map's runs row by row, output pixel by output pixel, merging
// neighbours handled alike into one run.
class UndistortMap::Builder {
 public:
  explicit Builder(UndistortMap& map) : map_(map) {
    map_.row_runs_.reserve(size_t(map_.output_.height) + 1);
    map_.row_cost_.reserve(size_t(map_.output_.height) + 1);
    map_.row_runs_.push_back(0);
    map_.row_cost_.push_back(0);
  }

  // Every output row, through the source's model.
  template <typename Model>
  void AddRows(double fold_radius) {
    const geometry::Camera& source = map_.source_;
    const geometry::Camera& output = map_.output_;
    const int width = source.width;
    const int height = source.height;
    const int64_t source_pixels = int64_t(width) * height;
    const double ofx = output.params[0], ofy = output.params[1];
    const double ocx = output.params[2], ocy = output.params[3];
    const double fold_radius2 = fold_radius * fold_radius;
    const std::array<double, 9>& r = map_.output_from_source_;
    for (int y = 0; y < output.height; ++y) {
      BeginRow();
      for (int x = 0; x < output.width; ++x) {
        const double out_x = (x - ocx) / ofx, out_y = (y - ocy) / ofy;
        // The output ray in the source frame: R^T (x, y, 1), at z = 1.
        const double point[3] = {r[0] * out_x + r[3] * out_y + r[6],
                                 r[1] * out_x + r[4] * out_y + r[7],
                                 r[2] * out_x + r[5] * out_y + r[8]};
        const double ray_x = point[0] / point[2], ray_y = point[1] / point[2];
        double pixel[2] = {-1e9, -1e9};
        const bool seen = point[2] > 0 && ray_x * ray_x + ray_y * ray_y <= fold_radius2 &&
                          Model::ImgFromCam(source.params.data(), point, pixel) &&
                          pixel[0] >= -0.5 && pixel[0] <= width - 0.5 && pixel[1] >= -0.5 &&
                          pixel[1] <= height - 0.5;
        if (!seen) {
          AddBlack(x);
          continue;
        }
        // Round to 1/32 px as cv::convertMaps does (nearest, ties to even).
        const int64_t ix = std::llrint(pixel[0] * kOne), iy = std::llrint(pixel[1] * kOne);
        const int64_t x0 = ix >> internal::kFractionBits, y0 = iy >> internal::kFractionBits;
        const int64_t bottom_right_tap = (y0 + 1) * width + x0;
        if (x0 >= 0 && x0 + 1 < width && y0 >= 0 && y0 + 1 < height &&
            bottom_right_tap + internal::kReadSlackPixels <= source_pixels) {
          AddInterior(x, int32_t(y0 * width + x0), int(ix & (kOne - 1)), int(iy & (kOne - 1)));
          continue;
        }
        // Within the last half pixel of the border: repeat the outermost pixels.
        const int64_t cx = std::clamp<int64_t>(ix, 0, int64_t(width - 1) * kOne);
        const int64_t cy = std::clamp<int64_t>(iy, 0, int64_t(height - 1) * kOne);
        const int64_t cx0 = cx >> internal::kFractionBits, cy0 = cy >> internal::kFractionBits;
        AddBorder(x, EdgeTap{int32_t(cy0 * width + cx0), uint8_t(cx & (kOne - 1)),
                             uint8_t(cy & (kOne - 1)), uint8_t(cx0 + 1 < width),
                             uint8_t(cy0 + 1 < height)});
      }
      EndRow();
    }
  }

 private:
  // An interior pixel of the open run, before the run's base is known.
  struct Pending {
    int32_t index;
    int fx, fy;
  };

  void BeginRow() {
    cost_ = 0;
    run_ = Run{0, 0, RunKind::kBlack, 0, 0};
    run_min_ = run_max_ = 0;
  }

  void AddBlack(int x) {
    if (run_.kind != RunKind::kBlack) OpenRun(x, RunKind::kBlack);
  }

  // Source pixel `index` (its top-left tap) with fractions fx, fy.
  void AddInterior(int x, int32_t index, int fx, int fy) {
    if (run_.kind != RunKind::kInterior ||
        std::max(run_max_, index) - std::min(run_min_, index) > int32_t(internal::kOffsetMask)) {
      OpenRun(x, RunKind::kInterior);
      run_min_ = run_max_ = index;
    }
    run_min_ = std::min(run_min_, index);
    run_max_ = std::max(run_max_, index);
    pending_.push_back({index, fx, fy});
  }

  void AddBorder(int x, const EdgeTap& tap) {
    if (run_.kind != RunKind::kBorder) OpenRun(x, RunKind::kBorder);
    map_.edge_taps_.push_back(tap);
  }

  void EndRow() {
    CloseRun(map_.output_.width);
    map_.row_runs_.push_back(int32_t(map_.runs_.size()));
    map_.row_cost_.push_back(map_.row_cost_.back() + cost_);
  }

  void OpenRun(int x, RunKind kind) {
    CloseRun(x);
    run_ = Run{x, x, kind, int32_t(map_.edge_taps_.size()), 0};
  }

  void CloseRun(int x_end) {
    run_.x_end = x_end;
    if (run_.x_end == run_.x_begin) return;
    const int64_t n = run_.x_end - run_.x_begin;
    if (run_.kind == RunKind::kInterior) {
      run_.base = run_min_;
      run_.data = int32_t(map_.entries_.size());
      for (const Pending& p : pending_) {
        map_.entries_.push_back(internal::PackEntry(uint32_t(p.index - run_min_), p.fx, p.fy));
      }
      pending_.clear();
      cost_ += n * kInteriorCost;
    } else {
      cost_ += n * (run_.kind == RunKind::kBorder ? kBorderCost : kBlackCost);
    }
    map_.runs_.push_back(run_);
  }

  UndistortMap& map_;
  std::vector<Pending> pending_;
  Run run_{0, 0, RunKind::kBlack, 0, 0};
  int32_t run_min_ = 0;
  int32_t run_max_ = 0;
  int64_t cost_ = 0;  // of the row so far
};

absl::StatusOr<UndistortMap> UndistortMap::Create(const geometry::Camera& source,
                                                  const geometry::Camera& output) {
  return Create(source, output, {1, 0, 0, 0, 1, 0, 0, 0, 1});
}

absl::StatusOr<UndistortMap> UndistortMap::Create(const geometry::Camera& source,
                                                  const geometry::Camera& output,
                                                  const std::array<double, 9>& output_from_source) {
  if (absl::Status status = CheckMapCameras(source, output); !status.ok()) return status;
  // R R^T = I and det R = 1, to rounding.
  const std::array<double, 9>& r = output_from_source;
  double off = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double dot = r[size_t(3 * i)] * r[size_t(3 * j)] +
                         r[size_t(3 * i + 1)] * r[size_t(3 * j + 1)] +
                         r[size_t(3 * i + 2)] * r[size_t(3 * j + 2)];
      off = std::max(off, std::abs(dot - (i == j ? 1 : 0)));
    }
  }
  const double det = r[0] * (r[4] * r[8] - r[5] * r[7]) - r[1] * (r[3] * r[8] - r[5] * r[6]) +
                     r[2] * (r[3] * r[7] - r[4] * r[6]);
  if (!(off < 1e-6) || !(std::abs(det - 1) < 1e-6)) {
    return absl::InvalidArgumentError(
        fmt::format("output_from_source must be a rotation (R R^T = I, det R = 1); it is off by "
                    "{:.3g}, det {:.6g}",
                    off, det));
  }
  UndistortMap map;
  map.source_ = source;
  map.output_ = output;
  map.output_from_source_ = output_from_source;
  const double fold_radius = FoldRadiusForOutput(source, output, output_from_source);
  Builder builder(map);
  geometry::VisitModel(source.model,
                       [&](auto model) { builder.AddRows<decltype(model)>(fold_radius); });
  map.runs_.shrink_to_fit();
  map.entries_.shrink_to_fit();
  map.edge_taps_.shrink_to_fit();
  return map;
}

std::optional<std::array<double, 2>> UndistortMap::SourcePixel(int x, int y) const {
  if (x < 0 || y < 0 || x >= output_.width || y >= output_.height) return std::nullopt;
  const auto first = runs_.begin() + row_runs_[size_t(y)];
  const auto last = runs_.begin() + row_runs_[size_t(y) + 1];
  const auto run =
      std::upper_bound(first, last, x, [](int value, const Run& r) { return value < r.x_begin; }) -
      1;
  const int k = x - run->x_begin;
  int64_t index = 0;
  int fx = 0, fy = 0;
  switch (run->kind) {
    case RunKind::kBlack:
      return std::nullopt;
    case RunKind::kInterior: {
      const uint32_t entry = entries_[size_t(run->data + k)];
      index = run->base + int64_t(entry & internal::kOffsetMask);
      fx = int(entry >> internal::kOffsetBits) & (kOne - 1);
      fy = int(entry >> (internal::kOffsetBits + internal::kFractionBits));
      break;
    }
    case RunKind::kBorder: {
      const EdgeTap& tap = edge_taps_[size_t(run->data + k)];
      index = tap.top_left;
      fx = tap.fx;
      fy = tap.fy;
      break;
    }
  }
  return std::array<double, 2>{double(index % source_.width) + double(fx) / kOne,
                               double(index / source_.width) + double(fy) / kOne};
}

void UndistortMap::ApplyRows(const uint8_t* src, int bytes_per_pixel, bool use_simd, int row_begin,
                             int row_end, uint8_t* out) const {
  const internal::RemapKernels kernels =
      use_simd ? internal::BestKernels() : internal::ScalarKernels();
  const internal::RemapRunFn interior = bytes_per_pixel == 1 ? kernels.mono8 : kernels.bgr8;
  const size_t src_stride = size_t(source_.width) * size_t(bytes_per_pixel);
  const size_t out_stride = size_t(output_.width) * size_t(bytes_per_pixel);
  const size_t bpp = size_t(bytes_per_pixel);
  for (int y = row_begin; y < row_end; ++y) {
    uint8_t* row = out + size_t(y) * out_stride;
    for (int32_t r = row_runs_[size_t(y)]; r < row_runs_[size_t(y) + 1]; ++r) {
      const Run& run = runs_[size_t(r)];
      const int count = run.x_end - run.x_begin;
      uint8_t* dst = row + size_t(run.x_begin) * bpp;
      switch (run.kind) {
        case RunKind::kBlack:
          std::memset(dst, 0, size_t(count) * bpp);
          break;
        case RunKind::kInterior:
          interior(src + size_t(run.base) * bpp, src_stride, entries_.data() + run.data, count,
                   dst);
          break;
        case RunKind::kBorder:
          for (int i = 0; i < count; ++i) {
            const EdgeTap& tap = edge_taps_[size_t(run.data + i)];
            const uint8_t* top = src + size_t(tap.top_left) * bpp;
            const uint8_t* bottom = top + (tap.down ? src_stride : 0);
            const size_t right = tap.right ? bpp : 0;
            for (size_t c = 0; c < bpp; ++c) {
              const int h0 = top[c] * kOne + (top[c + right] - top[c]) * tap.fx;
              const int h1 = bottom[c] * kOne + (bottom[c + right] - bottom[c]) * tap.fx;
              dst[c] = uint8_t((h0 * kOne + (h1 - h0) * tap.fy + kOne * kOne / 2) >>
                               (2 * internal::kFractionBits));
            }
            dst += bpp;
          }
          break;
      }
    }
  }
}

absl::StatusOr<drivers::Frame> UndistortMap::Apply(const drivers::Frame& in,
                                                   const UndistortApplyOptions& options) const {
  if (in.format != drivers::PixelFormat::kMono8 && in.format != drivers::PixelFormat::kBgr8) {
    return absl::InvalidArgumentError(fmt::format("can undistort mono8 or bgr8 frames, got {}",
                                                  drivers::PixelFormatName(in.format)));
  }
  if (in.width != source_.width || in.height != source_.height) {
    return absl::InvalidArgumentError(fmt::format("the map is for {}x{} frames, got {}x{}",
                                                  source_.width, source_.height, in.width,
                                                  in.height));
  }
  const int bytes_per_pixel = drivers::BytesPerPixel(in.format);
  const size_t packed_stride = size_t(in.width) * size_t(bytes_per_pixel);
  if (in.data == nullptr || size_t(in.stride) < packed_stride ||
      in.size_bytes < size_t(in.stride) * size_t(in.height)) {
    return absl::InvalidArgumentError(
        fmt::format("a {}x{} {} frame with stride {} needs {} bytes, got {}", in.width, in.height,
                    drivers::PixelFormatName(in.format), in.stride,
                    size_t(in.stride) * size_t(in.height), in.data == nullptr ? 0 : in.size_bytes));
  }
  if (options.threads < 1 || options.threads > kMaxThreads) {
    return absl::InvalidArgumentError(
        fmt::format("threads must be 1 to {}, got {}", kMaxThreads, options.threads));
  }

  const uint8_t* src = in.data.get();
  std::vector<uint8_t> packed;
  if (size_t(in.stride) != packed_stride) {
    packed.resize(packed_stride * size_t(in.height));
    for (int y = 0; y < in.height; ++y) {
      std::memcpy(packed.data() + size_t(y) * packed_stride, in.Row(y), packed_stride);
    }
    src = packed.data();
  }

  const size_t out_stride = size_t(output_.width) * size_t(bytes_per_pixel);
  const size_t out_bytes = out_stride * size_t(output_.height);
  std::shared_ptr<uint8_t> buffer =
      options.pool != nullptr
          ? options.pool->Acquire(out_bytes)
          : std::shared_ptr<uint8_t>(new uint8_t[out_bytes], std::default_delete<uint8_t[]>());
  uint8_t* out = buffer.get();

  if (options.threads <= 1 || helpers_ == nullptr) {
    ApplyRows(src, bytes_per_pixel, options.use_simd, 0, output_.height, out);
  } else {
    // Bands of rows of equal work (the black bands of a wide view cost
    // little), a few per thread so that a late thread costs no time.
    const int chunks = std::min(output_.height, kChunksPerThread * options.threads);
    std::vector<int> bounds(size_t(chunks) + 1, output_.height);
    bounds[0] = 0;
    for (int c = 1; c < chunks; ++c) {
      const int64_t share = row_cost_.back() * c / chunks;
      const int row =
          int(std::lower_bound(row_cost_.begin(), row_cost_.end(), share) - row_cost_.begin());
      bounds[size_t(c)] = std::clamp(row, bounds[size_t(c) - 1], output_.height);
    }
    const std::function<void(int)> chunk = [&](int c) {
      ApplyRows(src, bytes_per_pixel, options.use_simd, bounds[size_t(c)], bounds[size_t(c) + 1],
                out);
    };
    helpers_->Run(options.threads - 1, chunks, chunk);
  }

  drivers::Frame frame;
  frame.width = output_.width;
  frame.height = output_.height;
  frame.stride = int(out_stride);
  frame.format = in.format;
  frame.size_bytes = out_bytes;
  frame.data = std::move(buffer);
  frame.sequence = in.sequence;
  frame.device_timestamp_ns = in.device_timestamp_ns;
  frame.host_timestamp_ns = in.host_timestamp_ns;
  return frame;
}

}  // namespace iris::calib
