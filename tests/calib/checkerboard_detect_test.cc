// Checkerboard detection against the simulator's exact corners, and on
// OpenCV's real sample views.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>
#include <vector>

#include "detect_test_support.h"
#include "iris/calib/detect.h"

namespace iris::calib::testing {
namespace {

// The lens: strong barrel distortion, blur 0.7 px, read noise 2.
constexpr char kRadTan5Scene[] =
    "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise=2&"
    "seed=11";
constexpr int kFrames = 6;
constexpr double kSameCornerPx = 0.5;  // a detected corner this near the truth has its id

// Every corner of `detection` where the truth puts its id; errors into `rms`.
void ExpectIdsMatchTruth(const TargetDetection& detection, const sim::FrameTruth& truth,
                         int expected_corners, RmsAccumulator* rms) {
  const auto truth_by_id = TruthById(truth);
  ASSERT_EQ(int(detection.corners.size()), expected_corners);
  std::set<int> ids;
  for (const CornerObservation& corner : detection.corners) {
    EXPECT_TRUE(ids.insert(corner.corner_id).second) << "id " << corner.corner_id << " twice";
    const auto it = truth_by_id.find(corner.corner_id);
    ASSERT_NE(it, truth_by_id.end()) << "id " << corner.corner_id << " not in view";
    const double dx = corner.pixel.x() - it->second[0], dy = corner.pixel.y() - it->second[1];
    EXPECT_LT(std::hypot(dx, dy), kSameCornerPx)
        << "corner id " << corner.corner_id << " of frame " << truth.sequence << " is at ("
        << corner.pixel.x() << ", " << corner.pixel.y() << "), its truth at (" << it->second[0]
        << ", " << it->second[1] << "): a wrong id or a bad corner";
    rms->Add(dx, dy);
  }
}

TEST(CheckerboardDetect, FindsSimulatedCornersUnderTheirIdsAndSaddleBeatsCornerSubPix) {
  const sim::SimScene scene = SceneOrDie(kRadTan5Scene);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const int n = scene.target.NumCorners();
  DetectOptions subpix_only;
  subpix_only.saddle_refinement = false;
  RmsAccumulator saddle_rms, subpix_rms;
  for (uint64_t sequence = 0; sequence < kFrames; ++sequence) {
    const cv::Mat image = ToMat(renderer->Render(sequence, {}));
    const sim::FrameTruth truth = sim::TruthForFrame(scene, sequence);
    ASSERT_EQ(int(truth.corners.size()), n) << "full_board views show every corner";

    const auto saddle = DetectTarget(scene.target, Grey(image));
    const auto subpix = DetectTarget(scene.target, Grey(image), subpix_only);
    ASSERT_TRUE(saddle.ok()) << "frame " << sequence << ": " << saddle.status();
    ASSERT_TRUE(subpix.ok()) << "frame " << sequence << ": " << subpix.status();
    EXPECT_EQ(saddle->method, "classic+saddle");
    EXPECT_EQ(subpix->method, "classic");
    EXPECT_TRUE(saddle->notes.empty()) << saddle->notes.front();
    EXPECT_GT(saddle->edge_blur_px, 0.5);
    EXPECT_LT(saddle->edge_blur_px, 1.2) << "blur 0.7 px reads ~0.85 with the pixel footprint";
    ExpectIdsMatchTruth(*saddle, truth, n, &saddle_rms);
    ExpectIdsMatchTruth(*subpix, truth, n, &subpix_rms);
    if (HasFatalFailure()) return;
  }
  std::cout << fmt::format(
      "{} frames, {} corners, 1280x960 radtan5, blur 0.7 noise 2: corner RMS vs truth: classic + "
      "cornerSubPix {:.4f} px (max {:.3f}); + saddle fit {:.4f} px (max {:.3f}); times are in "
      "bench/detect_bench\n",
      kFrames, saddle_rms.count, subpix_rms.Rms(), subpix_rms.max, saddle_rms.Rms(),
      saddle_rms.max);
  RecordProperty("corner_rms_px_cornersubpix", fmt::format("{:.4f}", subpix_rms.Rms()));
  RecordProperty("corner_rms_px_saddle", fmt::format("{:.4f}", saddle_rms.Rms()));
  EXPECT_LE(saddle_rms.Rms(), 0.02);
  EXPECT_LT(saddle_rms.Rms(), subpix_rms.Rms());
}

// cam_from_board for the 9x6 board (0.03 m squares) rolled by `roll_deg`
// about the optical axis after tilting by `tilt_deg` about the board's x
// axis, its centre 0.55 m in front of the camera.
geometry::Rigid3 RolledPose(const geometry::TargetSpec& target, double roll_deg, double tilt_deg) {
  constexpr double kDeg = std::numbers::pi / 180;
  const geometry::Rigid3 rotation =
      geometry::Rigid3::FromAngleAxis({0, 0, roll_deg * kDeg}, {0, 0, 0}) *
      geometry::Rigid3::FromAngleAxis({tilt_deg * kDeg, 0, 0}, {0, 0, 0});
  const auto extent = target.PatternExtent();
  const auto centre = rotation.Apply({(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2, 0});
  geometry::Rigid3 pose = rotation;
  pose.translation = {-centre[0], -centre[1], 0.55 - centre[2]};
  return pose;
}

TEST(CheckerboardDetect, IdsFollowTheBoardWhateverItsRollInTheImage) {
  sim::SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&blur=0.7&noise=2");
  const std::vector<std::pair<double, double>> roll_tilt = {{0, 0},     {180, 0}, {165, 25},
                                                            {200, -20}, {90, 15}, {-100, 0}};
  for (const auto& [roll, tilt] : roll_tilt) {
    scene.scripted_cam_from_board.push_back(RolledPose(scene.target, roll, tilt));
  }
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  RmsAccumulator rms;
  for (uint64_t sequence = 0; sequence < roll_tilt.size(); ++sequence) {
    SCOPED_TRACE(fmt::format("roll {} deg, tilt {} deg", roll_tilt[sequence].first,
                             roll_tilt[sequence].second));
    const cv::Mat image = ToMat(renderer->Render(sequence, {}));
    const auto found = DetectTarget(scene.target, Grey(image));
    ASSERT_TRUE(found.ok()) << found.status();
    ExpectIdsMatchTruth(*found, sim::TruthForFrame(scene, sequence), scene.target.NumCorners(),
                        &rms);
  }
  std::cout << fmt::format("rolled boards: {} corners, RMS {:.4f} px\n", rms.count, rms.Rms());
}

// An 8x6 board (cols + rows even) looks the same after half a turn: its ids
// follow the roll nearest upright, and near a quarter turn the view is
// rejected rather than given ids that may flip from one view to the next.
TEST(CheckerboardDetect, BoardThatLooksTheSameTurnedIsRejectedNearAQuarterTurn) {
  sim::SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&blur=0.7&noise=2");
  scene.target = geometry::TargetSpec{geometry::CheckerboardSpec{8, 6, 0.03, 0.03}};
  scene.scripted_cam_from_board = {RolledPose(scene.target, 20, 10),
                                   RolledPose(scene.target, 88, 10),
                                   RolledPose(scene.target, 180, 10)};
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const int n = scene.target.NumCorners();

  const auto upright = DetectTarget(scene.target, Grey(ToMat(renderer->Render(0, {}))));
  ASSERT_TRUE(upright.ok()) << upright.status();
  RmsAccumulator rms;
  ExpectIdsMatchTruth(*upright, sim::TruthForFrame(scene, 0), n, &rms);

  const auto quarter = DetectTarget(scene.target, Grey(ToMat(renderer->Render(1, {}))));
  ASSERT_FALSE(quarter.ok());
  EXPECT_EQ(quarter.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(quarter.status().message().find("ambiguous"), std::string::npos) << quarter.status();
  std::cout << "8x6 board rolled 88 deg: " << quarter.status().message() << "\n";

  // Turned by half: indistinguishable from upright, so the ids are those of
  // the board read upright: corner k sits where the truth has n - 1 - k.
  const auto half = DetectTarget(scene.target, Grey(ToMat(renderer->Render(2, {}))));
  ASSERT_TRUE(half.ok()) << half.status();
  const auto truth = TruthById(sim::TruthForFrame(scene, 2));
  ASSERT_EQ(int(half->corners.size()), n);
  for (const CornerObservation& corner : half->corners) {
    const auto& pixel = truth.at(n - 1 - corner.corner_id);
    EXPECT_LT(std::hypot(corner.pixel.x() - pixel[0], corner.pixel.y() - pixel[1]), kSameCornerPx)
        << "corner " << corner.corner_id;
  }
}

// Boards are printed with either colouring. A 7x5 board (8x6 squares, cols +
// rows even) printed with white corner squares, at low contrast (35% and 65%
// grey, as a cheap print under dim light): the colours cannot say which way
// up it is, so its ids follow the roll, exactly as for the usual colouring.
TEST(CheckerboardDetect, FindsABoardPrintedWithEitherColouringAtLowContrast) {
  sim::SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&blur=0.7&noise=2");
  scene.target = geometry::TargetSpec{geometry::CheckerboardSpec{7, 5, 0.03, 0.03}};
  const std::vector<std::pair<double, double>> roll_tilt = {{15, 10}, {-30, 25}, {170, -15}};
  for (const auto& [roll, tilt] : roll_tilt) {
    scene.scripted_cam_from_board.push_back(RolledPose(scene.target, roll, tilt));
  }
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const int n = scene.target.NumCorners();
  for (uint64_t sequence = 0; sequence < roll_tilt.size(); ++sequence) {
    SCOPED_TRACE(fmt::format("roll {} deg", roll_tilt[sequence].first));
    const cv::Mat image = ToMat(renderer->Render(sequence, {}));
    cv::Mat inverted, faint, faint_inverted;
    cv::subtract(cv::Scalar(255), image, inverted);
    image.convertTo(faint, CV_8U, 0.3, 0.35 * 255);  // black 35% grey, white 65%
    inverted.convertTo(faint_inverted, CV_8U, 0.3, 0.35 * 255);
    // The half-turned board reads upright: ids then count from the other end.
    const bool turned = std::abs(roll_tilt[sequence].first) > 90;
    const auto truth = TruthById(sim::TruthForFrame(scene, sequence));
    for (const auto& [name, print] : {std::pair{"black corners", image},
                                      {"white corners", inverted},
                                      {"black corners, low contrast", faint},
                                      {"white corners, low contrast", faint_inverted}}) {
      const auto found = DetectTarget(scene.target, Grey(print));
      ASSERT_TRUE(found.ok()) << name << ": " << found.status();
      ASSERT_EQ(int(found->corners.size()), n) << name;
      for (const CornerObservation& corner : found->corners) {
        const auto& pixel = truth.at(turned ? n - 1 - corner.corner_id : corner.corner_id);
        EXPECT_LT(std::hypot(corner.pixel.x() - pixel[0], corner.pixel.y() - pixel[1]),
                  kSameCornerPx)
            << name << ", corner " << corner.corner_id;
      }
    }
  }
}

// A 9x6 board (cols + rows odd) printed the other way round is the usual
// board turned by half: found, with the corner of the black square as id 0.
TEST(CheckerboardDetect, BoardWithOddCornerSumPrintedInvertedIsFoundHalfTurned) {
  sim::SimScene scene = SceneOrDie("sim:checkerboard?motion=jump&blur=0.7&noise=2");
  scene.scripted_cam_from_board = {RolledPose(scene.target, 10, 10)};
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  cv::Mat inverted;
  cv::subtract(cv::Scalar(255), ToMat(renderer->Render(0, {})), inverted);
  const auto found = DetectTarget(scene.target, Grey(inverted));
  ASSERT_TRUE(found.ok()) << found.status();
  const int n = scene.target.NumCorners();
  ASSERT_EQ(int(found->corners.size()), n);
  const auto truth = TruthById(sim::TruthForFrame(scene, 0));
  for (const CornerObservation& corner : found->corners) {
    const auto& pixel = truth.at(n - 1 - corner.corner_id);
    EXPECT_LT(std::hypot(corner.pixel.x() - pixel[0], corner.pixel.y() - pixel[1]), kSameCornerPx)
        << "corner " << corner.corner_id;
  }
}

TEST(CheckerboardDetect, FindsAllThirteenOpenCvSampleViews) {
  // OpenCV's left01..left14 (no left10): 640x480, 9x6 inner corners.
  const geometry::TargetSpec target{geometry::CheckerboardSpec{9, 6, 0.025, 0.025}};
  int found = 0;
  for (const int index : {1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14}) {
    const std::string path =
        fmt::format("{}/tests/data/opencv-chessboard-left/left{:02d}.jpg", IRIS_SOURCE_DIR, index);
    const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty()) << "cannot read " << path;
    const auto detection = DetectTarget(target, Grey(image));
    EXPECT_TRUE(detection.ok()) << path << ": " << detection.status();
    if (!detection.ok()) continue;
    ++found;
    EXPECT_EQ(int(detection->corners.size()), target.NumCorners());
    std::cout << fmt::format("left{:02d}: {}, edge blur {:.2f} px{}\n", index, detection->method,
                             detection->edge_blur_px,
                             detection->notes.empty() ? "" : "; " + detection->notes.front());
  }
  std::cout << fmt::format("{} of 13 OpenCV sample views found\n", found);
  EXPECT_EQ(found, 13);
}

// RMS distance of each row's and column's corners from a quadratic curve
// through them: lens distortion bends the lines of a board smoothly, so
// corner noise is what remains. `grid` is row-major, cols x rows.
double RmsOffSmoothLines(const std::vector<Eigen::Vector2d>& grid, int cols, int rows) {
  double sum_sq = 0;
  int count = 0;
  const auto fit = [&](const std::vector<Eigen::Vector2d>& line) {
    // In the frame of the chord from first to last point: offsets across it
    // as a quadratic of the position along it.
    const Eigen::Vector2d origin = line.front();
    const Eigen::Vector2d along = (line.back() - origin).normalized();
    const Eigen::Vector2d across(-along.y(), along.x());
    Eigen::MatrixXd a(line.size(), 3);
    Eigen::VectorXd b(line.size());
    for (size_t i = 0; i < line.size(); ++i) {
      const double t = (line[i] - origin).dot(along);
      a.row(Eigen::Index(i)) << 1, t, t * t;
      b(Eigen::Index(i)) = (line[i] - origin).dot(across);
    }
    const Eigen::VectorXd residual = a * a.colPivHouseholderQr().solve(b) - b;
    sum_sq += residual.squaredNorm();
    count += int(line.size()) - 3;  // degrees of freedom left
  };
  for (int r = 0; r < rows; ++r) {
    std::vector<Eigen::Vector2d> line;
    for (int c = 0; c < cols; ++c) line.push_back(grid[size_t(r * cols + c)]);
    fit(line);
  }
  for (int c = 0; c < cols; ++c) {
    std::vector<Eigen::Vector2d> line;
    for (int r = 0; r < rows; ++r) line.push_back(grid[size_t(r * cols + c)]);
    fit(line);
  }
  return std::sqrt(sum_sq / count);
}

// Kalibr's own detector test image (1280x960, 8x9 inner corners): a real
// photo with lens distortion whose printed squares do not quite touch (a
// gap of ~4 px at each crossing, so a corner is the centre of the gap). The
// ids must follow the board, and the corners must lie on smooth lines at
// least as well as OpenCV's classic detector + cornerSubPix (11x11) puts
// them on the same image.
TEST(CheckerboardDetect, FindsKalibrsTestBoardInOrderAndOnSmootherLinesThanCornerSubPix) {
  const std::string path =
      std::string(IRIS_SOURCE_DIR) + "/tests/data/kalibr-test-images/testImageCheckerboard.jpg";
  const cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << "cannot read " << path;
  constexpr int kCols = 8, kRows = 9;
  const geometry::TargetSpec target{geometry::CheckerboardSpec{kCols, kRows, 0.05, 0.05}};
  const auto found = DetectTarget(target, Grey(image));
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(int(found->corners.size()), kCols * kRows);
  std::vector<Eigen::Vector2d> ours(size_t(kCols * kRows), Eigen::Vector2d::Constant(NAN));
  for (const CornerObservation& corner : found->corners) {
    ASSERT_GE(corner.corner_id, 0);
    ASSERT_LT(corner.corner_id, kCols * kRows);
    ours[size_t(corner.corner_id)] = corner.pixel;
  }

  // Ids in the board's row-major order: one homography maps the board onto
  // them to within a fraction of a square (~50 px here; a wrong id is off
  // by a square or more, lens distortion by a few pixels).
  std::vector<cv::Point2f> board, pixels;
  for (int id = 0; id < kCols * kRows; ++id) {
    board.emplace_back(float(id % kCols), float(id / kCols));
    pixels.emplace_back(float(ours[size_t(id)].x()), float(ours[size_t(id)].y()));
  }
  const cv::Mat homography = cv::findHomography(board, pixels);
  ASSERT_FALSE(homography.empty());
  std::vector<cv::Point2f> mapped;
  cv::perspectiveTransform(board, mapped, homography);
  double worst = 0;
  for (size_t i = 0; i < mapped.size(); ++i)
    worst = std::max(worst, cv::norm(mapped[i] - pixels[i]));
  EXPECT_LT(worst, 12.0) << "corner ids do not follow the board";

  std::vector<cv::Point2f> opencv;
  ASSERT_TRUE(cv::findChessboardCorners(
      image, {kCols, kRows}, opencv, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE));
  cv::cornerSubPix(image, opencv, {5, 5}, {-1, -1},
                   {cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.001});
  // OpenCV's order may start at another corner of the board; its lines are
  // the same either way.
  std::vector<Eigen::Vector2d> theirs;
  for (const cv::Point2f& p : opencv) theirs.emplace_back(p.x, p.y);
  RmsAccumulator difference;
  for (const Eigen::Vector2d& p : theirs) {
    const auto nearest =
        std::min_element(ours.begin(), ours.end(), [&](const auto& a, const auto& b) {
          return (a - p).squaredNorm() < (b - p).squaredNorm();
        });
    difference.Add(nearest->x() - p.x(), nearest->y() - p.y());
  }
  const double ours_off = RmsOffSmoothLines(ours, kCols, kRows);
  const double theirs_off = RmsOffSmoothLines(theirs, kCols, kRows);
  std::cout << fmt::format(
      "Kalibr test board: {}, edge blur {:.2f} px; RMS off smooth lines: Iris {:.3f} px, "
      "OpenCV classic + cornerSubPix {:.3f} px; the two differ by {:.3f} px RMS (max {:.3f})\n",
      found->method, found->edge_blur_px, ours_off, theirs_off, difference.Rms(), difference.max);
  // cornerSubPix settles anywhere in the ~4 px gap, the saddle fit at its
  // centre of symmetry: 0.06 px RMS off smooth lines (0.41 px while the six
  // corners the fit missed from cornerSubPix's start kept that start, before
  // they were retried from where the grid puts them).
  EXPECT_LT(difference.max, 3.0) << "both find the centre of each crossing's gap";
  EXPECT_LE(ours_off, 0.5 * theirs_off);
}

TEST(CheckerboardDetect, RejectsABlurredBoardAndSaysWhy) {
  const sim::SimScene scene = SceneOrDie(
      "sim:checkerboard?motion=jump&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&blur=4&noise=2&"
      "seed=11");
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  for (uint64_t sequence = 0; sequence < 2; ++sequence) {
    const auto detection = DetectTarget(scene.target, Grey(ToMat(renderer->Render(sequence, {}))));
    ASSERT_FALSE(detection.ok()) << "frame " << sequence << " blurred by 4 px was accepted";
    EXPECT_EQ(detection.status().code(), absl::StatusCode::kNotFound);
    EXPECT_NE(detection.status().message().find("blurred"), std::string::npos)
        << detection.status();
    std::cout << "blur 4 px, frame " << sequence << ": " << detection.status().message() << "\n";
  }
}

TEST(CheckerboardDetect, ImageWithoutABoardIsNotFoundWithAReason) {
  const geometry::TargetSpec target{geometry::CheckerboardSpec{9, 6, 0.03, 0.03}};
  const cv::Mat blank(480, 640, CV_8U, cv::Scalar(128));
  const auto detection = DetectTarget(target, Grey(blank));
  ASSERT_FALSE(detection.ok());
  EXPECT_EQ(detection.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(detection.status().message().find("no checkerboard of 9x6"), std::string::npos)
      << detection.status();

  const auto no_pixels = DetectTarget(target, GreyImage{640, 480, 640, nullptr});
  EXPECT_EQ(no_pixels.status().code(), absl::StatusCode::kInvalidArgument) << no_pixels.status();
}

TEST(CheckerboardDetect, BoardPartlyOutOfViewIsNotFound) {
  const sim::SimScene scene =
      SceneOrDie("sim:checkerboard?motion=jump&full_board=0&blur=0.7&noise=2&seed=9");
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const int n = scene.target.NumCorners();
  int partial_views = 0;
  for (uint64_t sequence = 0; sequence < 200 && partial_views < 3; ++sequence) {
    const int in_view = int(sim::TruthForFrame(scene, sequence).corners.size());
    if (in_view < n / 3 || in_view == n) continue;  // wanted: most, but not all, in view
    ++partial_views;
    const auto detection = DetectTarget(scene.target, Grey(ToMat(renderer->Render(sequence, {}))));
    ASSERT_FALSE(detection.ok()) << "frame " << sequence << " shows " << in_view << " of " << n
                                 << " corners but was accepted";
    EXPECT_EQ(detection.status().code(), absl::StatusCode::kNotFound);
    EXPECT_NE(detection.status().message().find("only part of it"), std::string::npos)
        << detection.status();
  }
  EXPECT_EQ(partial_views, 3) << "the scene gave too few partial views";
}

// bench/calib_bench.cc's fisheye lens (section 4), and views of it whose
// board is so foreshortened near the image's edge that the classic detector
// misses it and the sector-based one finds it with corners 2-11 px off.
constexpr char kFisheyeScene[] =
    "sim:checkerboard?motion=jump&model=kb4&fx=500&fy=500&dist=0.05,-0.02,0.004,-0.001&max_tilt=50&"
    "blur=0.7&"
    "noise=2";
struct SeedView {
  uint64_t seed, view;
};
constexpr SeedView kForeshortenedFisheyeViews[] = {{64, 3}, {64, 14}, {54, 3}, {94, 4}};

sim::SimScene FisheyeScene(uint64_t seed) {
  return SceneOrDie(fmt::format("{}&seed={}", kFisheyeScene, seed));
}

TEST(CheckerboardDetect, StronglyForeshortenedFisheyeViewsHaveEveryCornerWithinHalfAPixel) {
  RmsAccumulator rms;
  for (const auto& [seed, view] : kForeshortenedFisheyeViews) {
    const sim::SimScene scene = FisheyeScene(seed);
    auto renderer = RendererOrDie(scene);
    ASSERT_NE(renderer, nullptr);
    const cv::Mat image = ToMat(renderer->Render(view, {scene.exposure_us, scene.gain_db}));
    const auto found = DetectTarget(scene.target, Grey(image));
    ASSERT_TRUE(found.ok()) << "seed " << seed << " view " << view << ": " << found.status();
    EXPECT_EQ(found->method, "sector-based+saddle") << "the view no longer tests the fallback";
    EXPECT_TRUE(found->notes.empty()) << found->notes.front();
    ExpectIdsMatchTruth(*found, sim::TruthForFrame(scene, view), scene.target.NumCorners(), &rms);
    if (HasFatalFailure()) return;
  }
  std::cout << fmt::format(
      "{} strongly foreshortened kb4 views, sector-based + saddle: {} corners, RMS {:.4f} px (max "
      "{:.3f})\n",
      std::size(kForeshortenedFisheyeViews), rms.count, rms.Rms(), rms.max);
}

TEST(CheckerboardDetect, SectorBasedCornerWithoutAJunctionIsDroppedWithANote) {
  const auto [seed, view] = kForeshortenedFisheyeViews[0];
  const sim::SimScene scene = FisheyeScene(seed);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  cv::Mat image = ToMat(renderer->Render(view, {scene.exposure_us, scene.gain_db}));
  const sim::FrameTruth truth = sim::TruthForFrame(scene, view);
  // A black stroke from corner 20 (row 2, column 2) into the white square
  // towards corner 12 (row 1, column 3): no longer point-symmetric, the
  // junction cannot be confirmed, and the sector-based estimate is not kept.
  constexpr int kSpoiled = 20, kTowards = 12;
  const auto truth_by_id = TruthById(truth);
  const cv::Point2d corner(truth_by_id.at(kSpoiled)[0], truth_by_id.at(kSpoiled)[1]);
  const cv::Point2d towards(truth_by_id.at(kTowards)[0], truth_by_id.at(kTowards)[1]);
  const cv::Point2d along = (towards - corner) / cv::norm(towards - corner);
  cv::line(image, cv::Point(corner + 2 * along), cv::Point(corner + 14 * along), cv::Scalar(25), 3);

  const auto found = DetectTarget(scene.target, Grey(image));
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(found->method, "sector-based+saddle");
  ASSERT_EQ(found->notes.size(), 1u);
  EXPECT_NE(found->notes[0].find("1 of 54 corners dropped"), std::string::npos) << found->notes[0];
  RmsAccumulator rms;
  ExpectIdsMatchTruth(*found, truth, scene.target.NumCorners() - 1, &rms);
  for (const CornerObservation& c : found->corners) EXPECT_NE(c.corner_id, kSpoiled);
}

// A lens bends the edges through each corner, and a point-symmetry fit that
// takes them for straight lands off the corner towards their centres of
// curvature: towards the image centre on this fisheye, by 0.01-0.02 px at
// 200-500 px from it. Corrected for the bend its neighbours show, no bias
// is left.
TEST(CheckerboardDetect, FisheyeCornersAreNotPulledTowardsTheImageCentre) {
  const sim::SimScene scene = FisheyeScene(44);
  auto renderer = RendererOrDie(scene);
  ASSERT_NE(renderer, nullptr);
  const cv::Point2d centre(scene.camera.params[2], scene.camera.params[3]);
  constexpr double kFromCentrePx = 200;
  double radial_sum = 0;
  int radial_count = 0;
  RmsAccumulator rms;
  for (uint64_t view = 0; view < 20; ++view) {
    const cv::Mat image = ToMat(renderer->Render(view, {scene.exposure_us, scene.gain_db}));
    const auto found = DetectTarget(scene.target, Grey(image));
    if (!found.ok()) continue;
    const auto truth = TruthById(sim::TruthForFrame(scene, view));
    for (const CornerObservation& corner : found->corners) {
      const cv::Point2d true_pixel(truth.at(corner.corner_id)[0], truth.at(corner.corner_id)[1]);
      const cv::Point2d error = cv::Point2d(corner.pixel.x(), corner.pixel.y()) - true_pixel;
      rms.Add(error.x, error.y);
      const cv::Point2d outwards = true_pixel - centre;
      if (cv::norm(outwards) < kFromCentrePx) continue;
      radial_sum += error.dot(outwards) / cv::norm(outwards);
      ++radial_count;
    }
  }
  ASSERT_GT(radial_count, 500);
  const double radial_mean = radial_sum / radial_count;
  std::cout << fmt::format(
      "kb4, 20 views: {} corners, RMS {:.4f} px; {} corners beyond {} px from the centre, mean "
      "outward offset {:+.4f} px\n",
      rms.count, rms.Rms(), radial_count, kFromCentrePx, radial_mean);
  EXPECT_LT(std::abs(radial_mean), 0.004);
  EXPECT_LT(rms.Rms(), 0.02);
}

}  // namespace
}  // namespace iris::calib::testing
