#include "mbasic/decoder/neutral.hpp"

#include <gtest/gtest.h>

#include "default_head.hpp"
#include "mbasic/decoder/reconstruction.hpp"

namespace mbasic::decoder {
namespace {

std::size_t at(FeaturePointId id) { return static_cast<std::size_t>(id); }

TEST(Neutral, AnAxisIsOneWayWhenTheMusclesHardlyMoveItBack) {
  std::array<double, kParamCount> along{};
  EXPECT_EQ(axis_motion(along, 0.15), AxisMotion::none);
  along[0] = 2.0;
  along[1] = -0.2;
  EXPECT_EQ(axis_motion(along, 0.15), AxisMotion::up_only);
  along[1] = -1.0;
  EXPECT_EQ(axis_motion(along, 0.15), AxisMotion::both);
  along[0] = 0.1;
  EXPECT_EQ(axis_motion(along, 0.15), AxisMotion::down_only);
}

TEST(Neutral, TheValueIsTheMedianOrTheEndTheMusclesStartFrom) {
  std::vector<double> v;
  for (int i = 100; i >= 0; --i) v.push_back(i);  // 0..100, shuffled by the order
  auto w = v;
  EXPECT_EQ(neutral_value(w, AxisMotion::both, 0.1), 50);
  w = v;
  EXPECT_EQ(neutral_value(w, AxisMotion::none, 0.1), 50);
  w = v;
  EXPECT_EQ(neutral_value(w, AxisMotion::up_only, 0.1), 10);
  w = v;
  EXPECT_EQ(neutral_value(w, AxisMotion::down_only, 0.1), 90);
  std::vector<double> one = {3.5};
  EXPECT_EQ(neutral_value(one, AxisMotion::up_only, 0.2), 3.5);
}

TEST(Neutral, OptionsOutsideTheirRangesAreRejected) {
  EXPECT_TRUE(validate(NeutralOptions{}).ok());
  NeutralOptions o;
  o.percentile = 0.6;
  EXPECT_FALSE(validate(o).ok());
  o = {};
  o.min_frames = o.window + 1;
  EXPECT_FALSE(validate(o).ok());
  o = {};
  o.refresh = 0;
  EXPECT_FALSE(validate(o).ok());
  o = {};
  o.one_way_share = 1.0;
  EXPECT_FALSE(validate(o).ok());
}

TEST(Neutral, TheHeadsMusclesMoveTheLowerLipDownOnlyAndTheMouthCornersBothWays) {
  const NeutralEstimator n(testing::default_face(), {0.15});
  // The head frame's y points up (docs/conventions.md): the jaw and the lower lip's
  // depressors pull the lower lip down, nothing pulls it up; the corners go out
  // (zygomaticus, buccinator) and in (orbicularis oris).
  EXPECT_EQ(n.motion(at(FeaturePointId::lip_lower_r), 1), AxisMotion::down_only);
  EXPECT_EQ(n.motion(at(FeaturePointId::chin), 1), AxisMotion::down_only);
  EXPECT_EQ(n.motion(at(FeaturePointId::mouth_r), 0), AxisMotion::both);
  EXPECT_FALSE(n.adapts(at(FeaturePointId::eye_r_outer)));
  EXPECT_FALSE(n.adapts(at(FeaturePointId::nostril_l)));
  EXPECT_TRUE(n.adapts(at(FeaturePointId::lip_lower_r)));
}

TEST(Neutral, TheEstimateFollowsTheHistoryAndLeavesTheRigidPoints) {
  NeutralOptions o{0.1};
  o.min_frames = 20;
  o.refresh = 1;
  NeutralEstimator n(testing::default_face(), o);
  std::array<Vec3, kShapePointCount> calibrated{};
  calibrated.fill(Vec3(0.0, -4.0, 0.0));  // the first frame: the lower lip 4 mm low (the mouth open)
  n.reset(calibrated);
  const std::size_t lip = at(FeaturePointId::lip_lower_r), eye = at(FeaturePointId::eye_r_outer);
  bool changed = false;
  for (int f = 0; f < 100; ++f) {
    std::array<std::optional<Vec3>, kShapePointCount> c{};
    // The lip between its rest (0) and 5 mm low; the eye corner seen 1 mm off, always.
    c[lip] = Vec3(0.0, -0.05 * f, 0.0);
    c[eye] = Vec3(1.0, 0.0, 0.0);
    const bool now = n.add(c);
    if (f < 19) {
      EXPECT_FALSE(now) << f;  // too few candidates yet
    }
    changed = changed || now;
  }
  EXPECT_TRUE(changed);
  // Down only: the neutral is the high end (the 90th percentile of 0..-4.95: -0.5).
  EXPECT_NEAR(n.offsets()[lip].y, -0.5, 0.06);
  EXPECT_EQ(n.offsets()[eye], calibrated[eye]);
  // A new calibration starts again from its own offsets.
  n.reset({});
  EXPECT_EQ(n.offsets()[lip], Vec3(0.0));
}

// The path that runs: the decoder's reconstruction, calibrated on a frame whose mouth is
// open, then the speaker at rest most of the time. Without the estimate the rest reads as
// a neutral the display cannot close below, and an open mouth later as almost nothing;
// with it the neutral comes back to the closed mouth and the opening is read again.
TEST(Neutral, TheReconstructionReadsTheMouthAgainAfterAnOpenFirstFrame) {
  const auto cam = PinholeCamera::create(640.0, 640, 480).value();
  const auto& face = testing::default_face();
  const HeadPose pose = HeadPose::from_euler_deg(3, 2, 0, Vec3(0, 0, 600));
  auto view = [&](double jaw) {
    SynthesisParams p;
    p[Param::jaw] = jaw;
    const auto pts = face.feature_points(p);
    FeaturePointSet s;
    for (std::size_t k = 0; k < kFeaturePointCount; ++k)
      s.set(static_cast<FeaturePointId>(k), *cam.project(pose.head_to_camera.apply(pts[k])));
    return s;
  };
  TemporalOptions adapting;
  adapting.neutral.percentile = 0.15;
  ReconstructionPipeline plain(face, cam), adapted(face, cam, adapting);
  for (auto* pipe : {&plain, &adapted}) ASSERT_TRUE(pipe->calibrate(view(0.35)).ok());
  double plain_jaw = 0, adapted_jaw = 0;
  for (int f = 0; f < 300; ++f) {
    const double jaw = f % 10 == 9 ? 0.35 : 0.0;  // at rest nine frames in ten
    const double t = f / 25.0;
    auto a = plain.update(view(jaw), t);
    auto b = adapted.update(view(jaw), t);
    ASSERT_TRUE(a.ok() && b.ok());
    if (f == 299) plain_jaw = a->params[Param::jaw], adapted_jaw = b->params[Param::jaw];
  }
  EXPECT_LT(plain_jaw, 0.05);  // the open first frame is its neutral: the open mouth reads as rest
  EXPECT_GT(adapted_jaw, 0.25);
}

}  // namespace
}  // namespace mbasic::decoder
