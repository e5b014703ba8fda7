#include "bench_support.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <utility>

#include "iris/drivers/camera_uri.h"
#include "iris/drivers/convert.h"

namespace iris::bench {
namespace {

template <typename T>
T ValueOrExit(absl::StatusOr<T> value, std::string_view what) {
  if (!value.ok()) {
    fmt::print(stderr, "{}: {}\n", what, std::string(value.status().message()));
    std::exit(1);
  }
  return *std::move(value);
}

}  // namespace

double Median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

double MillisecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

sim::SimScene SceneOrExit(const std::string& uri) {
  const drivers::CameraUri parsed =
      ValueOrExit(drivers::ParseCameraUri(uri), fmt::format("bad URI {}", uri));
  return ValueOrExit(sim::SceneFromUri(parsed), fmt::format("bad scene {}", uri));
}

Frames RenderOrExit(const sim::SimScene& scene, int count) {
  const std::unique_ptr<sim::Renderer> renderer =
      ValueOrExit(sim::Renderer::Create(scene), "renderer");
  Frames frames;
  for (int i = 0; i < count; ++i) {
    drivers::Frame frame = renderer->Render(uint64_t(i), {});
    if (frame.format != scene.format) {
      frame = ValueOrExit(drivers::EncodeAs(frame, scene.format), "encode");
    }
    const drivers::Frame grey = ValueOrExit(drivers::ToMono8(frame), "ToMono8");
    frames.images.push_back(cv::Mat(grey.height, grey.width, CV_8U,
                                    const_cast<uint8_t*>(grey.data.get()), size_t(grey.stride))
                                .clone());
    frames.truth.push_back(sim::TruthForFrame(scene, uint64_t(i)));
  }
  return frames;
}

calib::GreyImage Grey(const cv::Mat& image) {
  return calib::GreyImage{image.cols, image.rows, int(image.step), image.ptr<uint8_t>()};
}

bool DetectWithIris(const geometry::TargetSpec& target, const calib::DetectOptions& options,
                    const cv::Mat& image, std::vector<Found>* found) {
  const auto detection = calib::DetectTarget(target, Grey(image), options);
  if (!detection.ok()) return false;
  for (const calib::CornerObservation& c : detection->corners) {
    found->push_back({c.corner_id, c.pixel.x(), c.pixel.y()});
  }
  return true;
}

void AppendPoints(const std::vector<cv::Point2f>& points, std::vector<Found>* found) {
  for (const cv::Point2f& p : points) found->push_back({-1, p.x, p.y});
}

int DetectWithWidenedLibrary(int border_bits, int max_tags, const cv::Mat& image,
                             std::vector<Found>* found) {
  calib::AprilTagOptions options;
  options.border_bits = border_bits;
  options.quad_decimate = 2;
  options.nthreads = 1;  // as Iris (DetectOptions::apriltag_threads)
  const auto tags = calib::DetectAprilTags(Grey(image), options);
  if (!tags.ok()) return -1;
  int kept = 0;
  for (const calib::AprilTagDetection& tag : *tags) {
    if (max_tags >= 0 && tag.id >= max_tags) continue;
    ++kept;
    for (int k = 0; k < 4; ++k) {
      found->push_back({4 * tag.id + k, tag.corners[size_t(k)].x(), tag.corners[size_t(k)].y()});
    }
  }
  return kept;
}

const sim::CornerTruth* NearestTruth(const sim::FrameTruth& truth, double x, double y) {
  const sim::CornerTruth* best = nullptr;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (const sim::CornerTruth& c : truth.corners) {
    const double d2 = (c.pixel[0] - x) * (c.pixel[0] - x) + (c.pixel[1] - y) * (c.pixel[1] - y);
    if (d2 < best_d2) {
      best_d2 = d2;
      best = &c;
    }
  }
  return best;
}

std::map<int, std::array<double, 2>> TruthById(const sim::FrameTruth& truth) {
  std::map<int, std::array<double, 2>> by_id;
  for (const sim::CornerTruth& c : truth.corners) by_id[c.id] = c.pixel;
  return by_id;
}

void CountTagsFound(const std::map<int, std::array<double, 2>>& truth,
                    const std::set<int>& found_tags, int num_tags, int* in_view, int* found) {
  for (int tag = 0; tag < num_tags; ++tag) {
    bool whole = true;
    for (int k = 0; k < 4; ++k) whole = whole && truth.count(4 * tag + k) > 0;
    if (!whole) continue;
    ++*in_view;
    *found += found_tags.count(tag) > 0;
  }
}

std::string Num(double value, const char* format) {
  return std::isfinite(value) ? fmt::format(fmt::runtime(format), value) : "-";
}

BenchArgs ParseBenchArgs(int argc, char** argv, int sections) {
  BenchArgs args;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      args.quick = true;
    } else if (std::strcmp(argv[i], "--section") == 0 && i + 1 < argc) {
      args.section = std::atoi(argv[++i]);
    } else {
      args.section = -1;
    }
    if (args.section < 0 || args.section > sections) {
      fmt::print(stderr, "usage: {} [--quick] [--section 1..{}]\n", argv[0], sections);
      std::exit(2);
    }
  }
  return args;
}

}  // namespace iris::bench
