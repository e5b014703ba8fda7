#include "apriltag.h"

#include <apriltag/tag36h11.h>
#include <fmt/format.h>

#include <array>
#include <cmath>
#include <mutex>
#include <opencv2/imgproc.hpp>

#include "grey_image.h"

namespace iris::calib {
namespace {

constexpr int kMaxBorderBits = 4;
constexpr int kMaxThreads = 64;
constexpr int kMaxSide = 32767;  // the library packs coordinates in 16 bits

// One library detector with its own family. The decoding tables (~37 MB for
// tag36h11 with 2 bits corrected) take ~0.1 s to build, so detectors live for
// the process, one per border width; `mutex` serialises their use.
struct LibraryDetector {
  std::unique_ptr<Tag36h11Family> family;
  apriltag_detector_t* detector = nullptr;  // owned; destroyed before `family`
  std::mutex mutex;

  ~LibraryDetector() {
    if (detector != nullptr) apriltag_detector_destroy(detector);
  }
};

absl::StatusOr<LibraryDetector*> DetectorFor(int border_bits) {
  if (border_bits < 1 || border_bits > kMaxBorderBits) {
    return absl::InvalidArgumentError(
        fmt::format("tag border of {} bits: expected 1 (stock tag36h11) to {} (Kalibr prints 2)",
                    border_bits, kMaxBorderBits));
  }
  static std::mutex registry_mutex;
  // Never destroyed: detectors may be in use while statics are torn down.
  static auto* registry = new std::array<std::unique_ptr<LibraryDetector>, kMaxBorderBits + 1>();
  std::lock_guard lock(registry_mutex);
  std::unique_ptr<LibraryDetector>& slot = (*registry)[size_t(border_bits)];
  if (slot == nullptr) {
    absl::StatusOr<std::unique_ptr<Tag36h11Family>> family = Tag36h11Family::Create(border_bits);
    if (!family.ok()) return family.status();
    auto made = std::make_unique<LibraryDetector>();
    made->family = *std::move(family);
    made->detector = apriltag_detector_create();
    apriltag_detector_add_family(made->detector, made->family->get());
    slot = std::move(made);
  }
  return slot.get();
}

// The dilation below moves a straight edge whose white side lies along the
// unit normal n by -Shift(n): the maximum over the 2x2 block {-1, 0}^2 reads
// the pixel furthest into the white.
Eigen::Vector2d DilationShift(const Eigen::Vector2d& n) {
  return Eigen::Vector2d(n.x() < 0 ? -1 : 0, n.y() < 0 ? -1 : 0);
}

// Moves each edge of a quad found on the dilated image back out by its
// shift, and re-intersects neighbouring edges. Tags are black inside, so an
// edge's white side is its outward normal.
void UndoDilation(std::array<Eigen::Vector2d, 4>* quad) {
  const std::array<Eigen::Vector2d, 4> found = *quad;
  const Eigen::Vector2d centre = (found[0] + found[1] + found[2] + found[3]) / 4;
  std::array<Eigen::Vector2d, 4> normals;  // edge k runs from corner k to corner k + 1
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d along = found[(k + 1) % 4] - found[k];
    Eigen::Vector2d n(along.y(), -along.x());
    if (!(n.norm() > 0)) return;
    n.normalize();
    if (n.dot(found[k] - centre) < 0) n = -n;
    normals[k] = n;
  }
  for (int k = 0; k < 4; ++k) {
    // Corner k joins edge k - 1 and edge k; its move d satisfies
    // n . d = n . shift(n) for both.
    const Eigen::Vector2d& a = normals[(k + 3) % 4];
    const Eigen::Vector2d& b = normals[k];
    const double det = a.x() * b.y() - a.y() * b.x();
    if (std::abs(det) < 1e-3) continue;  // a degenerate quad: leave the corner
    const double ra = a.dot(DilationShift(a)), rb = b.dot(DilationShift(b));
    (*quad)[k] = found[k] + Eigen::Vector2d(b.y() * ra - a.y() * rb, a.x() * rb - b.x() * ra) / det;
  }
}

using Detections = std::unique_ptr<zarray_t, decltype(&apriltag_detections_destroy)>;

}  // namespace

absl::StatusOr<std::unique_ptr<Tag36h11Family>> Tag36h11Family::Create(int border_bits) {
  if (border_bits < 1 || border_bits > kMaxBorderBits) {
    return absl::InvalidArgumentError(
        fmt::format("tag border of {} bits: expected 1 (stock tag36h11) to {} (Kalibr prints 2)",
                    border_bits, kMaxBorderBits));
  }
  return std::unique_ptr<Tag36h11Family>(new Tag36h11Family(tag36h11_create(), border_bits));
}

Tag36h11Family::Tag36h11Family(apriltag_family_t* stock, int border_bits)
    : stock_(stock), border_bits_(border_bits), family_(*stock) {
  // The stock family's border is 1 bit: its data bits start at 1.
  const uint32_t shift = uint32_t(border_bits - 1);
  bit_x_.assign(stock->bit_x, stock->bit_x + stock->nbits);
  bit_y_.assign(stock->bit_y, stock->bit_y + stock->nbits);
  for (uint32_t& x : bit_x_) x += shift;
  for (uint32_t& y : bit_y_) y += shift;
  family_.bit_x = bit_x_.data();
  family_.bit_y = bit_y_.data();
  family_.width_at_border = stock->width_at_border + 2 * int(shift);
  family_.total_width = stock->total_width + 2 * int(shift);
  family_.impl = nullptr;  // the detector's decoding tables, built when it is added
}

Tag36h11Family::~Tag36h11Family() { tag36h11_destroy(stock_); }

absl::StatusOr<std::vector<AprilTagDetection>> DetectAprilTagsInMat(
    const cv::Mat& grey, const AprilTagOptions& options) {
  CV_Assert(grey.type() == CV_8UC1);
  if (grey.cols > kMaxSide || grey.rows > kMaxSide) {
    return absl::InvalidArgumentError(
        fmt::format("image of {}x{} pixels: the AprilTag library takes at most {} a side",
                    grey.cols, grey.rows, kMaxSide));
  }
  if (!(options.quad_decimate >= 1) || !(options.quad_sigma > -100 && options.quad_sigma < 100) ||
      options.nthreads < 1 || options.nthreads > kMaxThreads ||
      !std::isfinite(options.decode_sharpening)) {
    return absl::InvalidArgumentError(fmt::format(
        "AprilTag options: quad_decimate {} (expected >= 1), quad_sigma {} (expected |.| < "
        "100), nthreads {} (expected 1..{}), decode_sharpening {} (expected finite)",
        options.quad_decimate, options.quad_sigma, options.nthreads, kMaxThreads,
        options.decode_sharpening));
  }
  absl::StatusOr<LibraryDetector*> library = DetectorFor(options.border_bits);
  if (!library.ok()) return library.status();

  cv::Mat input;  // never the caller's pixels, which are borrowed read-only
  if (options.separate_touching_squares) {
    // Regions that touch at a corner (1 px) part; see AprilTagOptions.
    cv::dilate(grey, input, cv::Mat::ones(2, 2, CV_8U));
  } else {
    input = grey;
  }
  // The library reads the image only (it decimates and blurs copies).
  image_u8_t image{.width = input.cols,
                   .height = input.rows,
                   .stride = int(input.step),
                   .buf = const_cast<uint8_t*>(input.ptr<uint8_t>())};

  std::vector<AprilTagDetection> tags;
  std::lock_guard lock((*library)->mutex);
  apriltag_detector_t* td = (*library)->detector;
  td->quad_decimate = options.quad_decimate;
  td->quad_sigma = options.quad_sigma;
  td->refine_edges = options.refine_edges;
  td->decode_sharpening = options.decode_sharpening;
  td->nthreads = options.nthreads;
  const Detections found(apriltag_detector_detect(td, &image), &apriltag_detections_destroy);
  tags.reserve(size_t(zarray_size(found.get())));
  for (int i = 0; i < zarray_size(found.get()); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(found.get(), i, &det);
    AprilTagDetection& tag = tags.emplace_back();
    tag.id = det->id;
    tag.hamming = det->hamming;
    tag.decision_margin = det->decision_margin;
    for (int k = 0; k < 4; ++k) {
      // The library's pixel (i, j) covers [i, i+1) x [j, j+1).
      tag.corners[size_t(k)] = Eigen::Vector2d(det->p[k][0] - 0.5, det->p[k][1] - 0.5);
    }
    if (options.separate_touching_squares) UndoDilation(&tag.corners);
  }
  return tags;
}

absl::StatusOr<std::vector<AprilTagDetection>> DetectAprilTags(const GreyImage& image,
                                                               const AprilTagOptions& options) {
  absl::StatusOr<cv::Mat> grey = WrapGreyImage(image);
  if (!grey.ok()) return grey.status();
  return DetectAprilTagsInMat(*grey, options);
}

}  // namespace iris::calib
