// The rig session on framesets of a simulated stereo pair, rendered as a
// hardware trigger would deliver them.
#include "iris/session/rig_session.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "iris/drivers/camera_uri.h"
#include "iris/drivers/frame_set.h"
#include "iris/sim/renderer.h"
#include "iris/sim/scene.h"

namespace iris::session {
namespace {

// Each random view held `hold` frames: the first of each is seen moving.
struct RenderedRig {
  sim::SimRig rig;
  std::vector<std::unique_ptr<sim::Renderer>> renderers;

  explicit RenderedRig(const std::string& keys) {
    auto uri = drivers::ParseCameraUri("sim:rig?width=640&height=480&fx=500&fy=500&" + keys);
    EXPECT_TRUE(uri.ok()) << uri.status();
    auto made = sim::RigFromUri(*uri);
    EXPECT_TRUE(made.ok()) << made.status();
    rig = *std::move(made);
    for (const sim::SimScene& scene : rig.cameras) {
      renderers.push_back(*sim::Renderer::Create(scene));
    }
  }
  drivers::FrameSet At(uint64_t sequence) const {
    drivers::FrameSet set;
    for (const auto& renderer : renderers) set.frames.push_back(renderer->Render(sequence, {}));
    return set;
  }
  RigSessionOptions Options() const {
    RigSessionOptions options;
    options.target = rig.cameras[0].target;
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      const geometry::Camera& lens = rig.cameras[c].camera;
      options.cameras.push_back({"cam" + std::to_string(c), lens.model, lens.width, lens.height});
    }
    options.target_views = 12;
    return options;
  }
};

TEST(RigCalibrationSession, CollectsStillViewsOfAStereoPairAndSolvesItsBaseline) {
  const RenderedRig rendered("baseline=0.1&motion=jump&hold=3&seed=4");
  auto session = RigCalibrationSession::Create(rendered.Options());
  ASSERT_TRUE(session.ok()) << session.status();
  uint64_t sequence = 0;
  for (; sequence < 200 && !(*session)->Progress().enough_views; ++sequence) {
    (*session)->OfferFrameSet(rendered.At(sequence));
  }
  const RigSessionProgress progress = (*session)->Progress();
  ASSERT_TRUE(progress.enough_views) << "after " << sequence << " framesets";
  EXPECT_EQ(progress.views_accepted, 12);
  // The first frame of each held view shows the board jumping there.
  EXPECT_GT(progress.rejections.at("moving"), 0);
  // Camera 1, 10 cm to the side, misses some boards camera 0 sees.
  EXPECT_EQ(progress.views_seen[0], 12);
  EXPECT_GE(progress.views_seen[1], 4);
  EXPECT_EQ(progress.shared_views[0][1], progress.views_seen[1]);
  // Full: the session takes no more.
  EXPECT_FALSE((*session)->OfferFrameSet(rendered.At(sequence)).has_value());

  absl::StatusOr<calib::RigCalibrationResult> rig = (*session)->Solve();
  ASSERT_TRUE(rig.ok()) << rig.status();
  EXPECT_NEAR(rig->cameras[1].baseline_m, 0.1, 1e-3);
  EXPECT_LT(rig->rms_px, 0.1);
  EXPECT_GT(rig->cameras[1].baseline_std_mm, 0);
}

TEST(RigCalibrationSession, RejectsFramesetsOfAMovingBoardAndNamesTheCamera) {
  const RenderedRig rendered("motion=jump&hold=1&seed=2");
  auto session = RigCalibrationSession::Create(rendered.Options());
  ASSERT_TRUE(session.ok()) << session.status();
  for (uint64_t sequence = 0; sequence < 8; ++sequence) {
    (*session)->OfferFrameSet(rendered.At(sequence));
  }
  const RigSessionProgress progress = (*session)->Progress();
  EXPECT_EQ(progress.views_accepted, 0);
  EXPECT_EQ(progress.rejections.at("moving"), 8 - progress.rejections.count("not_found"));
  ASSERT_TRUE(progress.last_event.has_value());
  EXPECT_NE(progress.last_event->message.find("cam0: "), std::string::npos)
      << progress.last_event->message;
  EXPECT_EQ((*session)->Solve().status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(RigCalibrationSession, RefusesFramesetsOfTheWrongShape) {
  const RenderedRig rendered("motion=jump&hold=3");
  auto session = RigCalibrationSession::Create(rendered.Options());
  ASSERT_TRUE(session.ok()) << session.status();
  drivers::FrameSet one = rendered.At(0);
  one.frames.pop_back();
  std::optional<RigViewEvent> event = (*session)->OfferFrameSet(one);
  ASSERT_TRUE(event.has_value());
  EXPECT_EQ(event->code, "wrong_size");
  EXPECT_NE(event->message.find("a frameset of 1 frames for a rig of 2 cameras"),
            std::string::npos);
  drivers::FrameSet swapped = rendered.At(0);
  swapped.frames[1] =
      *drivers::Frame::FromBytes(4, 4, drivers::PixelFormat::kMono8, std::vector<uint8_t>(16, 0));
  event = (*session)->OfferFrameSet(swapped);
  ASSERT_TRUE(event.has_value());
  EXPECT_EQ(event->code, "wrong_size");
  EXPECT_NE(event->message.find("camera cam1's frame is 4x4"), std::string::npos) << event->message;
}

TEST(RigCalibrationSession, RefusesOptionsThatCannotMakeARigSession) {
  const RenderedRig rendered("motion=jump&hold=3");
  RigSessionOptions options = rendered.Options();
  options.cameras.pop_back();
  EXPECT_EQ(RigCalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options = rendered.Options();
  options.cameras[1].name = "cam0";
  EXPECT_EQ(RigCalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options = rendered.Options();
  options.cameras[1].width = 0;
  EXPECT_EQ(RigCalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options = rendered.Options();
  options.min_views = 50;
  EXPECT_EQ(RigCalibrationSession::Create(options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace iris::session
