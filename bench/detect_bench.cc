// Target detection accuracy and speed, Iris beside OpenCV and the AprilTag
// library on the same rendered images, against the simulator's exact corners.
//
// Each section prints a table; a summary of ratios (Iris / baseline) ends
// the run:
//   1. checkerboard corners at blur 0.7 px, noise 2: calib::DetectTarget
//      against cv::findChessboardCorners + cv::cornerSubPix and
//      cv::findChessboardCornersSB;
//   2. the same across optical blur;
//   3. AprilTag grids (Kalibr's layout and print, and without the crossing
//      squares): calib::DetectTarget against the AprilTag 3 library.
//
// Checkerboard corners are compared with the nearest true corner, so that a
// detector's ordering does not matter (Iris's ids are checked against it);
// tag corners with the truth of their id. All pixels are in OpenCV's
// convention, as the simulator's truth (docs/CONVENTIONS.md); the AprilTag
// library's are shifted by -0.5 to it.
//
//   iris_detect_bench [--quick]
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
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
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "bench_support.h"
#include "iris/calib/detect.h"

namespace iris::bench {
namespace {

constexpr char kLens[] = "model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0";
constexpr double kOutlierPx = 1.0;  // a corner further than this from the truth is a gross error

// Corner errors against the truth, views found, and time per view.
struct Stats {
  int views = 0;
  int views_found = 0;
  int corners = 0;
  double sum_sq = 0;
  double sum_dx = 0, sum_dy = 0;  // the mean error: a convention slip shows here
  double max = 0;
  int outliers = 0;   // beyond kOutlierPx
  int wrong_ids = 0;  // the detector's id is not the nearest truth's
  double inlier_sum_sq = 0;
  int inliers = 0;
  std::vector<double> ms;

  void Add(double dx, double dy) {
    const double e = std::hypot(dx, dy);
    sum_sq += e * e;
    sum_dx += dx;
    sum_dy += dy;
    max = std::max(max, e);
    ++corners;
    if (e > kOutlierPx) {
      ++outliers;
    } else {
      inlier_sum_sq += e * e;
      ++inliers;
    }
  }
  double Rms() const { return corners == 0 ? NAN : std::sqrt(sum_sq / corners); }
  double InlierRms() const { return inliers == 0 ? NAN : std::sqrt(inlier_sum_sq / inliers); }
  double BiasX() const { return corners == 0 ? NAN : sum_dx / corners; }
  double BiasY() const { return corners == 0 ? NAN : sum_dy / corners; }
};

// Tags of an aprilgrid: how many wholly in view were found, and what else
// came back.
struct TagStats {
  int in_view = 0;
  int found = 0;     // of those in view, with at least one corner reported
  int off_grid = 0;  // ids beyond the grid (misread tags)
};

// One timed call into `stats`; `found` is left empty when the view is
// rejected.
void TimedDetect(const Detector& detector, const cv::Mat& image, std::vector<Found>* found,
                 Stats* stats) {
  found->clear();
  const auto start = std::chrono::steady_clock::now();
  const bool ok = detector.detect(image, found);
  stats->ms.push_back(MillisecondsSince(start));
  ++stats->views;
  stats->views_found += ok;
  if (!ok) found->clear();
}

// Checkerboards: every frame through `detector` (after one untimed call that
// builds its tables and warms the caches), each corner against the nearest
// true corner, so that the detector's ordering does not matter.
Stats Run(const Detector& detector, const Frames& frames) {
  Stats stats;
  std::vector<Found> found;
  detector.detect(frames.images.front(), &found);
  for (size_t i = 0; i < frames.images.size(); ++i) {
    TimedDetect(detector, frames.images[i], &found, &stats);
    for (const Found& f : found) {
      const sim::CornerTruth* nearest = NearestTruth(frames.truth[i], f.x, f.y);
      if (nearest == nullptr) continue;
      stats.Add(f.x - nearest->pixel[0], f.y - nearest->pixel[1]);
      if (f.id >= 0 && f.id != nearest->id) ++stats.wrong_ids;
    }
  }
  return stats;
}

// As Run, but corners matched to the truth by id (tag t's are 4t..4t+3, in
// the library's order); tags read with ids off the grid are counted apart.
Stats RunAprilGrid(const Detector& detector, const Frames& frames, int num_tags, TagStats* tags) {
  Stats stats;
  std::vector<Found> found;
  detector.detect(frames.images.front(), &found);
  for (size_t i = 0; i < frames.images.size(); ++i) {
    TimedDetect(detector, frames.images[i], &found, &stats);
    const std::map<int, std::array<double, 2>> truth = TruthById(frames.truth[i]);
    std::set<int> found_tags;
    for (const Found& f : found) {
      if (f.id >= 4 * num_tags) {
        tags->off_grid += f.id % 4 == 0;
        continue;
      }
      const auto it = truth.find(f.id);
      if (it == truth.end()) continue;  // out of view: no truth to compare with
      found_tags.insert(f.id / 4);
      stats.Add(f.x - it->second[0], f.y - it->second[1]);
    }
    CountTagsFound(truth, found_tags, num_tags, &tags->in_view, &tags->found);
  }
  return stats;
}

// ---- Checkerboard detectors ----

Detector IrisCheckerboard(const geometry::TargetSpec& target, bool sector_based_fallback) {
  calib::DetectOptions options;
  options.sector_based_fallback = sector_based_fallback;
  return {
      sector_based_fallback ? "Iris DetectTarget (defaults)" : "Iris DetectTarget (no SB fallback)",
      [target, options](const cv::Mat& image, std::vector<Found>* found) {
        return DetectWithIris(target, options, image, found);
      }};
}

// The usual OpenCV recipe (the calibration tutorial's): classic detector at
// full resolution, then cornerSubPix with winSize (half, half), a window of
// (2 half + 1)^2 pixels.
Detector OpenCvClassic(cv::Size pattern, int half_window) {
  return {fmt::format("OpenCV classic + cornerSubPix {0}x{0}", half_window),
          [pattern, half_window](const cv::Mat& image, std::vector<Found>* found) {
            std::vector<cv::Point2f> corners;
            if (!cv::findChessboardCorners(
                    image, pattern, corners,
                    cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
              return false;
            }
            cv::cornerSubPix(
                image, corners, cv::Size(half_window, half_window), cv::Size(-1, -1),
                cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.001));
            AppendPoints(corners, found);
            return true;
          }};
}

Detector OpenCvSectorBased(cv::Size pattern, int flags, const std::string& label) {
  return {label, [pattern, flags](const cv::Mat& image, std::vector<Found>* found) {
            std::vector<cv::Point2f> corners;
            if (!cv::findChessboardCornersSB(image, pattern, corners, flags)) return false;
            AppendPoints(corners, found);
            return true;
          }};
}

// ---- AprilTag detectors ----

// The stock library as its README calls it: tag36h11, 1-bit border.
class StockAprilTag {
 public:
  StockAprilTag() : family_(tag36h11_create()), detector_(apriltag_detector_create()) {
    apriltag_detector_add_family(detector_, family_);
    detector_->quad_decimate = 2;
    detector_->nthreads = 1;  // as Iris (DetectOptions::apriltag_threads)
  }
  ~StockAprilTag() {
    apriltag_detector_destroy(detector_);
    tag36h11_destroy(family_);
  }
  StockAprilTag(const StockAprilTag&) = delete;
  StockAprilTag& operator=(const StockAprilTag&) = delete;

  // Tag t's corners as ids 4t + k, in the library's order (that of the grid's ids).
  void Detect(const cv::Mat& image, std::vector<Found>* found) {
    image_u8_t im{.width = image.cols,
                  .height = image.rows,
                  .stride = int(image.step),
                  .buf = const_cast<uint8_t*>(image.ptr<uint8_t>())};
    zarray_t* detections = apriltag_detector_detect(detector_, &im);
    for (int i = 0; i < zarray_size(detections); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(detections, i, &det);
      for (int k = 0; k < 4; ++k) {
        // The library's pixel centres are at +0.5.
        found->push_back({4 * det->id + k, det->p[k][0] - 0.5, det->p[k][1] - 0.5});
      }
    }
    apriltag_detections_destroy(detections);
  }

 private:
  apriltag_family_t* family_;
  apriltag_detector_t* detector_;
};

Detector IrisAprilGrid(const geometry::TargetSpec& target) {
  return {"Iris DetectTarget", [target](const cv::Mat& image, std::vector<Found>* found) {
            return DetectWithIris(target, {}, image, found);
          }};
}

Detector StockAprilTagDetector(StockAprilTag* library) {
  return {"AprilTag 3 stock tag36h11", [library](const cv::Mat& image, std::vector<Found>* found) {
            library->Detect(image, found);
            return true;
          }};
}

// The same library with tag36h11 widened to the board's border (what Iris
// passes it), nothing else: no parting of the crossing squares, no recovery
// passes, no refinement.
Detector WidenedAprilTagDetector(int border_bits) {
  return {fmt::format("AprilTag 3, {}-bit tag36h11", border_bits),
          [border_bits](const cv::Mat& image, std::vector<Found>* found) {
            return DetectWithWidenedLibrary(border_bits, -1, image, found) >= 0;
          }};
}

// ---- Output ----

struct Summary {
  std::vector<std::string> lines;
};

std::string Ratio(double ours, double theirs) {
  return std::isfinite(ours) && std::isfinite(theirs) && theirs > 0
             ? fmt::format("{:.3f}", ours / theirs)
             : "-";
}

void PrintCheckerboardHeader() {
  fmt::print("{:<38} {:>6} {:>7} {:>8} {:>7} {:>8} {:>8} {:>6} {:>9}\n", "detector", "views",
             "corners", "RMS px", "max px", "bias x", "bias y", ">1px", "median ms");
}

void PrintCheckerboardRow(const std::string& name, const Stats& s) {
  fmt::print("{:<38} {:>6} {:>7} {:>8} {:>7} {:>8} {:>8} {:>6} {:>9.1f}\n", name,
             fmt::format("{}/{}", s.views_found, s.views), s.corners, Num(s.Rms()),
             Num(s.max, "{:.3f}"), Num(s.BiasX()), Num(s.BiasY()), s.outliers, Median(s.ms));
  if (s.wrong_ids > 0) {
    fmt::print("  {} corners carry an id that is not the nearest truth's\n", s.wrong_ids);
  }
}

Frames First(const Frames& frames, int count) {
  const size_t n = std::min(frames.images.size(), size_t(count));
  return {{frames.images.begin(), frames.images.begin() + long(n)},
          {frames.truth.begin(), frames.truth.begin() + long(n)}};
}

// Views per section: --quick for the smoke run, the default for stable figures.
struct Plan {
  int checkerboard = 40;
  int accuracy = 12;  // CALIB_CB_ACCURACY costs seconds a frame: it sees fewer
  int per_blur = 10;
  int aprilgrid = 20;
};

void Checkerboard(const Plan& plan, Summary* summary) {
  const int views = plan.checkerboard;
  const int accuracy_views = plan.accuracy;
  fmt::print("\n== 1. Checkerboard 9x6, {} views, blur 0.7 px, noise 2: corners vs truth ==\n",
             views);
  const sim::SimScene scene =
      SceneOrExit(fmt::format("sim:checkerboard?motion=jump&{}&blur=0.7&noise=2&seed=41", kLens));
  const Frames frames = RenderOrExit(scene, views);
  const cv::Size pattern(9, 6);
  const std::vector<Detector> detectors = {
      IrisCheckerboard(scene.target, false),
      IrisCheckerboard(scene.target, true),
      OpenCvClassic(pattern, 11),
      OpenCvClassic(pattern, 5),
      OpenCvSectorBased(pattern, 0, "OpenCV findChessboardCornersSB"),
  };
  PrintCheckerboardHeader();
  std::vector<Stats> stats;
  for (const Detector& d : detectors) {
    stats.push_back(Run(d, frames));
    PrintCheckerboardRow(d.name, stats.back());
  }
  fmt::print("on the first {} views only:\n", accuracy_views);
  const Frames few = First(frames, accuracy_views);
  const Stats iris_few = Run(detectors[0], few);
  const Stats sb_accurate =
      Run(OpenCvSectorBased(pattern, cv::CALIB_CB_ACCURACY, "SB + ACCURACY"), few);
  PrintCheckerboardRow(detectors[0].name, iris_few);
  PrintCheckerboardRow("OpenCV SB + CALIB_CB_ACCURACY", sb_accurate);
  fmt::print(
      "Iris: its classic pass runs on the image halved (calib/detect/checkerboard.cc); OpenCV "
      "classic: flags ADAPTIVE_THRESH|NORMALIZE_IMAGE at full resolution, cornerSubPix zeroZone "
      "-1, EPS+COUNT 30, 0.001 (winSize 11x11, the calibration tutorial's, is a 23x23 px window); "
      "SB: flags 0, then ACCURACY\n");
  const Stats& iris = stats[0];
  const Stats& classic = stats[2];
  const Stats& sb = stats[4];
  summary->lines.push_back(fmt::format(
      "checkerboard RMS   Iris / classic+subpix 11x11 {}, / SB {}, / SB+ACCURACY {} ({} views)",
      Ratio(iris.Rms(), classic.Rms()), Ratio(iris.Rms(), sb.Rms()),
      Ratio(iris_few.Rms(), sb_accurate.Rms()), accuracy_views));
  summary->lines.push_back(fmt::format(
      "checkerboard time  Iris / classic+subpix 11x11 {}, / SB {}, / SB+ACCURACY {} ({} views)",
      Ratio(Median(iris.ms), Median(classic.ms)), Ratio(Median(iris.ms), Median(sb.ms)),
      Ratio(Median(iris_few.ms), Median(sb_accurate.ms)), accuracy_views));
  summary->lines.push_back(fmt::format(
      "checkerboard views found: Iris {}/{}, classic {}/{}, SB {}/{}, SB+ACCURACY {}/{}",
      iris.views_found, iris.views, classic.views_found, classic.views, sb.views_found, sb.views,
      sb_accurate.views_found, sb_accurate.views));
}

void BlurSweep(const Plan& plan, Summary* summary) {
  const int views = plan.per_blur;
  fmt::print("\n== 2. Checkerboard across blur, {} views each (same poses), noise 2 ==\n", views);
  const cv::Size pattern(9, 6);
  fmt::print("{:>6} {:>8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>10}\n", "blur", "Iris", "Iris RMS",
             "classic", "subpix11", "SB", "SB RMS", "Iris/sub11");
  std::string ratios;
  for (const double blur : {0.5, 1.0, 1.5, 2.0}) {
    const sim::SimScene scene = SceneOrExit(
        fmt::format("sim:checkerboard?motion=jump&{}&blur={}&noise=2&seed=43", kLens, blur));
    const Frames frames = RenderOrExit(scene, views);
    const Stats iris = Run(IrisCheckerboard(scene.target, false), frames);
    const Stats classic = Run(OpenCvClassic(pattern, 11), frames);
    const Stats sb = Run(OpenCvSectorBased(pattern, 0, "SB"), frames);
    fmt::print("{:>6.1f} {:>8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>10}\n", blur,
               fmt::format("{}/{}", iris.views_found, iris.views), Num(iris.Rms()),
               fmt::format("{}/{}", classic.views_found, classic.views), Num(classic.Rms()),
               fmt::format("{}/{}", sb.views_found, sb.views), Num(sb.Rms()),
               Ratio(iris.Rms(), classic.Rms()));
    ratios += fmt::format("{}{:.1f}: {}", ratios.empty() ? "" : ", ", blur,
                          Ratio(iris.Rms(), classic.Rms()));
  }
  fmt::print("blur = the simulator's Gaussian sigma, px; columns: views found, corner RMS px\n");
  summary->lines.push_back("checkerboard RMS   Iris / classic+subpix 11x11 by blur " + ratios);
}

void AprilGrids(const Plan& plan, Summary* summary) {
  const int views = plan.aprilgrid;
  fmt::print(
      "\n== 3. AprilGrid 6x6 tag36h11 (0.04 m, spacing 0.3: Kalibr's layout), {} views, blur 0.7 "
      "px, noise 2: tags and corners vs truth ==\n",
      views);
  struct Board {
    std::string label;
    std::string uri;
    int border_bits;
    bool crossing_squares;
  };
  const std::vector<Board> boards = {
      {"Kalibr print: 2-bit border, crossing squares",
       fmt::format("sim:aprilgrid?motion=jump&{}&blur=0.7&noise=2&seed=45", kLens), 2, true},
      {"2-bit border, no crossing squares (corner_squares=0)",
       fmt::format("sim:aprilgrid?motion=jump&{}&blur=0.7&noise=2&seed=45&corner_squares=0", kLens),
       2, false},
      {"1-bit border (stock tag36h11), no crossing squares",
       fmt::format("sim:aprilgrid?motion=jump&{}&blur=0.7&noise=2&seed=45&corner_squares=0", kLens),
       1, false},
  };
  StockAprilTag stock;
  for (const Board& board : boards) {
    sim::SimScene scene = SceneOrExit(board.uri);
    auto& grid = std::get<geometry::AprilGridSpec>(scene.target.board);
    grid.border_bits = board.border_bits;
    const int num_tags = grid.tag_cols * grid.tag_rows;
    const Frames frames = RenderOrExit(scene, views);
    fmt::print("\n{}\n", board.label);
    fmt::print("{:<28} {:>6} {:>10} {:>8} {:>7} {:>8} {:>7} {:>8} {:>8} {:>5} {:>9} {:>9}\n",
               "detector", "views", "tags found", "off-grid", "corners", "RMS px", "max px",
               "bias x", "bias y", ">1px", "RMS <=1px", "median ms");
    std::vector<Detector> detectors = {IrisAprilGrid(scene.target), StockAprilTagDetector(&stock)};
    if (board.border_bits != 1) detectors.push_back(WidenedAprilTagDetector(board.border_bits));
    std::vector<Stats> stats;
    std::vector<TagStats> tags;
    for (const Detector& d : detectors) {
      TagStats t;
      stats.push_back(RunAprilGrid(d, frames, num_tags, &t));
      tags.push_back(t);
      const Stats& s = stats.back();
      fmt::print("{:<28} {:>6} {:>10} {:>8} {:>7} {:>8} {:>7} {:>8} {:>8} {:>5} {:>9} {:>9.1f}\n",
                 d.name, fmt::format("{}/{}", s.views_found, s.views),
                 fmt::format("{:.1f}%", t.in_view == 0 ? 0.0 : 100.0 * t.found / t.in_view),
                 t.off_grid, s.corners, Num(s.Rms()), Num(s.corners == 0 ? NAN : s.max, "{:.3f}"),
                 Num(s.BiasX()), Num(s.BiasY()), s.outliers, Num(s.InlierRms()), Median(s.ms));
    }
    auto fraction = [](const TagStats& t) {
      return t.in_view == 0 ? 0.0 : double(t.found) / t.in_view;
    };
    std::string line = fmt::format(
        "aprilgrid {}-bit{}: tags found Iris {:.1f}% vs stock {:.1f}%; time Iris / stock {}; "
        "RMS Iris / stock {}",
        board.border_bits, board.crossing_squares ? " +squares" : "", 100 * fraction(tags[0]),
        100 * fraction(tags[1]), Ratio(Median(stats[0].ms), Median(stats[1].ms)),
        Ratio(stats[0].Rms(), stats[1].Rms()));
    if (stats.size() > 2) {
      line += fmt::format("; vs {}-bit library: found {:.1f}%, RMS ratio {}, time ratio {}",
                          board.border_bits, 100 * fraction(tags[2]),
                          Ratio(stats[0].Rms(), stats[2].Rms()),
                          Ratio(Median(stats[0].ms), Median(stats[2].ms)));
    }
    summary->lines.push_back(line);
  }
  fmt::print(
      "\ntags found: of the tags wholly in view, those with a corner reported; off-grid: tags "
      "read with an id beyond the 6x6 grid; library: quad_decimate 2, 1 thread (as Iris), "
      "otherwise "
      "its defaults\n");
}

}  // namespace
}  // namespace iris::bench

int main(int argc, char** argv) {
  bool quick = false;
  for (int i = 1; i < argc; ++i) quick = quick || std::strcmp(argv[i], "--quick") == 0;
  iris::bench::Plan plan;
  if (quick) plan = {.checkerboard = 4, .accuracy = 2, .per_blur = 2, .aprilgrid = 3};
  fmt::print(
      "Setup: 1280x960 simulated mono8, radtan5 fx=fy=900 dist -0.28,0.09,0.0008,-0.0005,0, blur "
      "0.7 px, read noise 2 + shot noise, full-board random views (max tilt 40 deg): {} "
      "checkerboard (9x6; {} for SB+ACCURACY), {} per blur level, {} per aprilgrid board\n",
      plan.checkerboard, plan.accuracy, plan.per_blur, plan.aprilgrid);
  iris::bench::Summary summary;
  iris::bench::Checkerboard(plan, &summary);
  iris::bench::BlurSweep(plan, &summary);
  iris::bench::AprilGrids(plan, &summary);
  fmt::print("\n== Summary (ratios Iris / baseline; below 1 means Iris is better or faster) ==\n");
  for (const std::string& line : summary.lines) fmt::print("{}\n", line);
  return 0;
}
