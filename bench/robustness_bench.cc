// Detection on the boards people bring, Iris beside OpenCV (and the AprilTag
// library) on the same rendered images, in one process, against the
// simulator's exact corners.
//
// A matrix of variations (the simulator's print, lighting and format keys,
// each at several strengths) x the detectors of the variation's target type:
//   checkerboard  calib::DetectTarget (defaults: sector-based fallback on);
//                 cv::findChessboardCorners + cv::cornerSubPix as OpenCV's
//                 calibration sample calls them (ADAPTIVE_THRESH | FAST_CHECK
//                 | NORMALIZE_IMAGE; an 11x11 winSize, EPS + COUNT 30,
//                 0.0001); cv::findChessboardCornersSB (flags 0).
//   aprilgrid     calib::DetectTarget; the AprilTag 3 library with tag36h11
//                 widened to the board's 2-bit border (what Iris hands it,
//                 without its recovery passes and refinement).
//   (charuco      to come: its detectors go in DetectorsFor, its variations
//                 in Matrix.)
// Per cell: boards found, corner RMS against the truth (each detector on the
// boards it found; and Iris / OpenCV classic on the frames both found), the
// corners over 1 px, and the median time per frame (conversion to Mono8
// excluded: every detector gets the same grey image, made by
// drivers::ToMono8 from the delivered format). Checks per row, against the
// targets Iris holds itself to:
//   found  Iris found every board that any baseline found (frame by frame);
//   rms    Iris's RMS <= 0.5 x OpenCV classic + cornerSubPix's, on the
//          frames both found;
//   time   Iris's median time <= OpenCV classic + cornerSubPix's
//          (checkerboards).
//
//   iris_robustness_bench [--quick] [--frames N] [--only SUBSTRING]
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "bench_support.h"
#include "iris/calib/detect.h"

namespace iris::bench {
namespace {

// 640x480, a webcam's field of view, mild barrel distortion, blur and noise
// as in iris_detect_bench; a new still view every frame (motion=jump).
constexpr char kCamera[] =
    "width=640&height=480&fx=500&fy=500&model=radtan5&dist=-0.12,0.03,0,0,0&blur=0.7&noise=2"
    "&motion=jump";
constexpr double kOutlierPx = 1.0;  // a corner further than this from the truth is a gross error

// One detector on one variation: per frame, whether it found the board and
// the squared corner errors.
struct Cell {
  std::vector<bool> found;
  std::vector<double> frame_sum_sq;
  std::vector<int> frame_corners;
  int outliers = 0;
  int wrong_ids = 0;
  int tags_in_view = 0, tags_found = 0;  // aprilgrid
  std::vector<double> ms;

  int Found() const { return int(std::count(found.begin(), found.end(), true)); }
  // Over the frames `use` selects (all found ones when null).
  double Rms(const std::vector<bool>* use = nullptr) const {
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < found.size(); ++i) {
      if (!found[i] || (use != nullptr && !(*use)[i])) continue;
      sum += frame_sum_sq[i];
      n += frame_corners[i];
    }
    return n == 0 ? std::numeric_limits<double>::quiet_NaN() : std::sqrt(sum / n);
  }
};

// One frame's detection into `cell`.
void Score(const Detector& detector, const std::vector<Found>& found, bool ok,
           const sim::FrameTruth& frame_truth, int num_tags, Cell* cell) {
  cell->found.push_back(ok);
  double sum_sq = 0;
  int corners = 0;
  const std::map<int, std::array<double, 2>> truth = TruthById(frame_truth);
  std::set<int> tags;
  for (const Found& f : ok ? found : std::vector<Found>{}) {
    std::array<double, 2> pixel;
    if (detector.matched_by_id) {
      const auto it = truth.find(f.id);
      if (it == truth.end()) continue;  // out of view or off the grid
      pixel = it->second;
      tags.insert(f.id / 4);
    } else {
      const sim::CornerTruth* nearest = NearestTruth(frame_truth, f.x, f.y);
      if (nearest == nullptr) continue;
      pixel = nearest->pixel;
      if (f.id >= 0 && f.id != nearest->id) ++cell->wrong_ids;
    }
    const double e2 = (f.x - pixel[0]) * (f.x - pixel[0]) + (f.y - pixel[1]) * (f.y - pixel[1]);
    sum_sq += e2;
    ++corners;
    cell->outliers += e2 > kOutlierPx * kOutlierPx;
  }
  CountTagsFound(truth, tags, num_tags, &cell->tags_in_view, &cell->tags_found);
  cell->frame_sum_sq.push_back(sum_sq);
  cell->frame_corners.push_back(corners);
}

// Every frame through every detector, frame by frame so that a change in the
// machine's load falls on all of them alike (after one untimed call each,
// which builds their tables and warms the caches).
std::vector<Cell> Run(const std::vector<Detector>& detectors, const Frames& frames, int num_tags) {
  std::vector<Cell> cells(detectors.size());
  std::vector<Found> found;
  for (const Detector& detector : detectors) detector.detect(frames.images.front(), &found);
  for (size_t i = 0; i < frames.images.size(); ++i) {
    for (size_t d = 0; d < detectors.size(); ++d) {
      found.clear();
      const auto start = std::chrono::steady_clock::now();
      const bool ok = detectors[d].detect(frames.images[i], &found);
      cells[d].ms.push_back(MillisecondsSince(start));
      Score(detectors[d], found, ok, frames.truth[i], num_tags, &cells[d]);
    }
  }
  return cells;
}

// ---- Detectors, per target type ----

Detector IrisDetector(const geometry::TargetSpec& target) {
  return {"Iris DetectTarget",
          [target](const cv::Mat& image, std::vector<Found>* found) {
            return DetectWithIris(target, {}, image, found);
          },
          target.IsAprilGrid()};
}

// As OpenCV's calibration sample (samples/cpp/calibration.cpp) finds and
// refines a chessboard.
Detector OpenCvClassic(cv::Size pattern) {
  return {"OpenCV classic + cornerSubPix",
          [pattern](const cv::Mat& image, std::vector<Found>* found) {
            std::vector<cv::Point2f> corners;
            if (!cv::findChessboardCorners(image, pattern, corners,
                                           cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_FAST_CHECK |
                                               cv::CALIB_CB_NORMALIZE_IMAGE)) {
              return false;
            }
            cv::cornerSubPix(
                image, corners, cv::Size(11, 11), cv::Size(-1, -1),
                cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.0001));
            AppendPoints(corners, found);
            return true;
          }};
}

Detector OpenCvSectorBased(cv::Size pattern) {
  return {"OpenCV findChessboardCornersSB",
          [pattern](const cv::Mat& image, std::vector<Found>* found) {
            std::vector<cv::Point2f> corners;
            if (!cv::findChessboardCornersSB(image, pattern, corners, 0)) return false;
            AppendPoints(corners, found);
            return true;
          }};
}

// The library as Iris calls it, family widened to the border, and nothing
// else; a board is found with `min_tags` of its tags, as Iris requires.
Detector AprilTagLibrary(const geometry::AprilGridSpec& grid) {
  const calib::DetectOptions defaults;
  return {fmt::format("AprilTag 3, {}-bit tag36h11", grid.border_bits),
          [grid, min_tags = defaults.min_tags](const cv::Mat& image, std::vector<Found>* found) {
            return DetectWithWidenedLibrary(grid.border_bits, grid.tag_cols * grid.tag_rows, image,
                                            found) >= min_tags;
          },
          true};
}

// Iris first, then the baselines; the first baseline is the one the RMS and
// time targets compare with.
std::vector<Detector> DetectorsFor(const geometry::TargetSpec& target) {
  if (const auto* cb = std::get_if<geometry::CheckerboardSpec>(&target.board)) {
    const cv::Size pattern(cb->cols, cb->rows);
    return {IrisDetector(target), OpenCvClassic(pattern), OpenCvSectorBased(pattern)};
  }
  return {IrisDetector(target), AprilTagLibrary(std::get<geometry::AprilGridSpec>(target.board))};
}

// ---- The matrix ----

struct Variation {
  std::string group;                                          // what users bring
  std::string label;                                          // its strength
  std::string uri;                                            // the whole scene
  std::optional<geometry::TargetSpec> target = std::nullopt;  // instead of the URI's
};

// The distance at which the target's pattern spans `fraction` of the image
// width face-on (scene.h: min_distance, max_distance).
double DistanceForFraction(const std::string& base, double fraction) {
  const sim::SimScene scene = SceneOrExit(base);
  const auto extent = scene.target.PatternExtent();
  return scene.camera.params[0] * (extent[2] - extent[0]) / (fraction * scene.camera.width);
}

std::vector<Variation> Matrix() {
  const std::string board = fmt::format("sim:checkerboard?{}", kCamera);
  const std::string grid = fmt::format("sim:aprilgrid?{}", kCamera);
  std::vector<Variation> matrix;
  const auto add = [&](const std::string& group, const std::string& label, const std::string& base,
                       const std::string& keys) {
    matrix.push_back({group, label, keys.empty() ? base : base + "&" + keys});
  };
  const geometry::TargetSpec even{geometry::CheckerboardSpec{8, 6, 0.03, 0.03}};
  add("plain", "9x6, 205 levels", board, "");
  for (const auto& [white, black] :
       std::vector<std::pair<int, int>>{{180, 80}, {155, 105}, {140, 115}}) {
    add("contrast", fmt::format("{} levels", white - black), board,
        fmt::format("white={}&black={}", white, black));
  }
  for (const char* glare : {"0.5", "1", "2"})
    add("glare", glare, board, fmt::format("glare={}", glare));
  for (const char* gradient : {"0.3", "0.6", "0.9"}) {
    add("gradient", gradient, board, fmt::format("gradient={}", gradient));
  }
  for (const double fraction : {0.3, 0.15, 0.1}) {
    const double d = DistanceForFraction(board, fraction);
    add("small board", fmt::format("{:.0f}% of width", 100 * fraction), board,
        fmt::format("min_distance={:.4f}&max_distance={:.4f}", d, d));
  }
  for (const char* quality : {"90", "70", "50"}) {
    add("jpeg", fmt::format("quality {}", quality), board, fmt::format("jpeg_quality={}", quality));
  }
  for (const char* format : {"rgb8", "bayer_rggb8", "mono16"}) {
    add("format", format, board, fmt::format("format={}", format));
  }
  add("format", "mono16, 25 levels", board, "format=mono16&white=140&black=115");
  // cols + rows even: the inverted board is no turn of the usual one.
  add("colouring", "8x6 usual", board, "");
  matrix.back().target = even;
  add("colouring", "8x6 inverted", board, "invert=1");
  matrix.back().target = even;
  add("aprilgrid", "whole board", grid, "");
  add("aprilgrid", "partial boards", grid, "full_board=0");
  add("aprilgrid", "partial, 50 levels", grid, "full_board=0&white=155&black=105");
  add("aprilgrid", "partial, gradient 0.6", grid, "full_board=0&gradient=0.6");
  return matrix;
}

// ---- Output ----

std::string Ratio(double ours, double theirs) {
  return std::isfinite(ours) && std::isfinite(theirs) && theirs > 0
             ? fmt::format("{:.2f}", ours / theirs)
             : "-";
}

struct Plan {
  int frames = 20;
  std::string only;
};

struct Tally {
  int rows = 0, found_ok = 0, rms_ok = 0, rms_rows = 0, time_ok = 0, time_rows = 0;
};

void RunVariation(const Variation& v, const Plan& plan, Tally* tally) {
  sim::SimScene scene = SceneOrExit(v.uri);
  if (v.target) scene.target = *v.target;
  const Frames frames = RenderOrExit(scene, plan.frames);
  const std::vector<Detector> detectors = DetectorsFor(scene.target);
  const int num_tags = scene.target.IsAprilGrid()
                           ? std::get<geometry::AprilGridSpec>(scene.target.board).tag_cols *
                                 std::get<geometry::AprilGridSpec>(scene.target.board).tag_rows
                           : 0;
  const std::vector<Cell> cells = Run(detectors, frames, num_tags);
  const Cell& iris = cells[0];
  const Cell& reference = cells[1];

  // Frames a baseline found that Iris missed; frames Iris and the reference found.
  int missed = 0;
  std::vector<bool> common(frames.images.size());
  for (size_t i = 0; i < frames.images.size(); ++i) {
    bool any = false;
    for (size_t d = 1; d < cells.size(); ++d) any = any || cells[d].found[i];
    missed += any && !iris.found[i];
    common[i] = iris.found[i] && reference.found[i];
  }
  const double rms_ratio = iris.Rms(&common) / reference.Rms(&common);
  const double time_ratio = Median(iris.ms) / Median(reference.ms);
  const bool checkerboard = scene.target.IsCheckerboard();

  std::string cells_text;
  for (size_t d = 0; d < cells.size(); ++d) {
    const Cell& c = cells[d];
    cells_text +=
        fmt::format(" | {:>5} {:>7} {:>3} {:>7}", fmt::format("{}/{}", c.Found(), c.found.size()),
                    Num(c.Rms()), c.outliers, Num(Median(c.ms), "{:.2f}"));
  }
  if (!checkerboard) {
    cells_text += fmt::format(
        " | tags {:.1f}% / {:.1f}%",
        iris.tags_in_view ? 100.0 * iris.tags_found / iris.tags_in_view : 0.0,
        reference.tags_in_view ? 100.0 * reference.tags_found / reference.tags_in_view : 0.0);
  }
  const bool found_ok = missed == 0;
  const bool rms_applies = std::isfinite(rms_ratio);
  const bool rms_ok = rms_applies && rms_ratio <= 0.5;
  const bool time_ok = time_ratio <= 1.0;
  fmt::print("{:<12} {:<18}{} | {:>5} {:>5} {:>5} |{}{}{}{}\n", v.group, v.label, cells_text,
             Ratio(iris.Rms(&common), reference.Rms(&common)), Num(time_ratio, "{:.2f}"), missed,
             found_ok ? "" : " FOUND", rms_applies && !rms_ok ? " RMS" : "",
             checkerboard && !time_ok ? " TIME" : "",
             iris.wrong_ids > 0 ? fmt::format(" ({} wrong ids)", iris.wrong_ids) : "");
  ++tally->rows;
  tally->found_ok += found_ok;
  tally->rms_rows += rms_applies;
  tally->rms_ok += rms_ok;
  if (checkerboard) {
    ++tally->time_rows;
    tally->time_ok += time_ok;
  }
}

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  iris::bench::Plan plan;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      plan.frames = 1;
    } else if (std::strcmp(argv[i], "--frames") == 0 && i + 1 < argc) {
      plan.frames = std::max(1, std::atoi(argv[++i]));
    } else if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) {
      plan.only = argv[++i];
    } else {
      fmt::print(stderr, "usage: {} [--quick] [--frames N] [--only SUBSTRING]\n", argv[0]);
      return 2;
    }
  }
  fmt::print(
      "Setup: 640x480 simulated frames, radtan5 fx=fy=500 dist -0.12,0.03, blur 0.7 px, read "
      "noise 2 + shot noise, random views (max tilt 40 deg, roll 20), {} frames per row, the same "
      "frames for every detector; 9x6 checkerboard of 30 mm squares unless said, 6x6 Kalibr "
      "aprilgrid\n\n",
      plan.frames);
  fmt::print(
      "per detector: found/frames, corner RMS px (on the boards it found), corners > 1 px, median "
      "ms per frame\n");
  fmt::print("{:<12} {:<18} | {:<25} | {:<25} | {:<25} | {:>5} {:>5} {:>5} |\n", "variation",
             "strength", "Iris", "OpenCV classic+subpix", "OpenCV SB (aprilgrid: -)", "RMS/c",
             "t/c", "miss");
  iris::bench::Tally tally;
  for (const iris::bench::Variation& v : iris::bench::Matrix()) {
    if (!plan.only.empty() && (v.group + " " + v.label).find(plan.only) == std::string::npos) {
      continue;
    }
    iris::bench::RunVariation(v, plan, &tally);
    std::fflush(stdout);
  }
  fmt::print(
      "\nRMS/c: Iris / OpenCV classic + cornerSubPix (aprilgrid: / the AprilTag library) on the "
      "frames both found; t/c: median time Iris / the same; miss: frames a baseline found and "
      "Iris did not. Flags: FOUND, RMS (ratio > 0.5), TIME (checkerboards, ratio > 1)\n");
  fmt::print("targets met: found {}/{}, RMS {}/{}, time {}/{}\n", tally.found_ok, tally.rows,
             tally.rms_ok, tally.rms_rows, tally.time_ok, tally.time_rows);
  return 0;
}
