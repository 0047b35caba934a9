#include "mbasic/decoder/reconstruction.hpp"

#include <gtest/gtest.h>

#include "default_head.hpp"
#include "mbasic/common/geometry.hpp"

namespace mbasic::decoder {
namespace {

// An analyzer with a habit: every point found a little off the model's, always the same
// way on the face: the eye corners by the nose and the mouth corners found inside the true
// ones, the lip outline inside the lips, as a threshold on a real face finds them. (A habit
// with a rigid part, say every point 2 px low, is indistinguishable from the pose in one
// neutral image; this one has none.)
FeaturePointSet biased_view(const PinholeCamera& cam, const HeadPose& pose, const SynthesisParams& p) {
  const auto& face = testing::default_face();
  const auto pts = face.feature_points(p);
  FeaturePointSet s;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    const auto id = static_cast<FeaturePointId>(k);
    Vec3 bias(0.0);
    if (id == FeaturePointId::eye_r_inner) bias = Vec3(-3.0, 0, 0);
    if (id == FeaturePointId::eye_l_inner) bias = Vec3(3.0, 0, 0);
    if (id == FeaturePointId::mouth_r) bias = Vec3(2.0, 0, 0);
    if (id == FeaturePointId::mouth_l) bias = Vec3(-2.0, 0, 0);
    if (id == FeaturePointId::lip_upper_r || id == FeaturePointId::lip_upper_l) bias = Vec3(0, -1.5, 0);
    if (id == FeaturePointId::lip_lower_r || id == FeaturePointId::lip_lower_l) bias = Vec3(0, 1.5, 0);
    s.set(id, *cam.project(pose.head_to_camera.apply(pts[k] + bias)));
  }
  return s;
}

struct Errors {
  double neutral_rmse = 0;     // worst parameter RMSE on neutral frames
  double expression_rmse = 0;  // mean parameter RMSE on the expressions
  double rotation_deg = 0;     // worst rotation error
};

Errors run(ReconstructionPipeline& pipe, const PinholeCamera& cam) {
  Errors e;
  const SynthesisParams expressions[] = {SynthesisParams{}, expression_params(Expression::smile),
                                         expression_params(Expression::surprise), expression_params(Expression::sad)};
  int n = 0;
  for (const auto& truth : expressions)
    for (double yaw : {-12.0, 0.0, 12.0}) {
      const HeadPose pose = HeadPose::from_euler_deg(yaw, 4, -2, Vec3(10, -5, 620));
      pipe.reset();
      auto r = pipe.update(biased_view(cam, pose, truth));
      EXPECT_TRUE(r.ok()) << r.error().message;
      if (!r) continue;
      const double err = rmse(r->params, truth);
      if (&truth == &expressions[0]) e.neutral_rmse = std::max(e.neutral_rmse, err);
      else e.expression_rmse += err / 9;
      e.rotation_deg =
          std::max(e.rotation_deg,
                   rotation_angle_between(r->pose.head_to_camera.rotation, pose.head_to_camera.rotation) * 180 / kPi);
      ++n;
    }
  EXPECT_EQ(n, 12);
  return e;
}

TEST(ReconstructionPipeline, CalibrationCancelsTheAnalyzersConstantHabit) {
  const auto cam = PinholeCamera::create(640.0, 640, 480).value();
  const auto& face = testing::default_face();
  ReconstructionPipeline plain(face, cam), calibrated(face, cam);
  ASSERT_TRUE(calibrated.calibrate(biased_view(cam, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), {})).ok());
  EXPECT_TRUE(calibrated.calibrated());
  const Errors without = run(plain, cam), with = run(calibrated, cam);
  // Uncalibrated, the habit reads as an expression on a neutral face; calibrated it does not,
  // from any of the poses, and the expressions come out closer to the truth.
  EXPECT_GT(without.neutral_rmse, 0.1);
  EXPECT_LT(with.neutral_rmse, 0.02);
  EXPECT_LT(with.expression_rmse, 0.6 * without.expression_rmse);
  // The pose: with the joint fit free to turn the head, calibrated it lands at half the
  // rotation error. (With the default pose prior both stay near the rigid points' pose,
  // which the surprise's inner brows move by about a degree either way.)
  TemporalOptions free_pose;
  free_pose.pose_prior = 0;
  ReconstructionPipeline plain_free(face, cam, free_pose), calibrated_free(face, cam, free_pose);
  ASSERT_TRUE(calibrated_free.calibrate(biased_view(cam, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), {})).ok());
  EXPECT_LT(run(calibrated_free, cam).rotation_deg, 0.5 * run(plain_free, cam).rotation_deg);
}

TEST(ReconstructionPipeline, CalibrationNeedsAWholeNeutralFace) {
  const auto cam = PinholeCamera::create(640.0, 640, 480).value();
  ReconstructionPipeline pipe(testing::default_face(), cam);
  FeaturePointSet partial = biased_view(cam, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), {});
  partial.valid_mask &= ~(1u << index(FeaturePointId::mouth_l));
  auto r = pipe.calibrate(partial);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::invalid_argument);
  EXPECT_FALSE(pipe.calibrated());
}

// The gaze from the irises: relative to where the neutral frame looked (a speaker looks at
// their screen, below the camera: that is "ahead" on the display), through a turned head.
TEST(ReconstructionPipeline, TheGazeIsReadFromTheIrisesRelativeToTheNeutralFrames) {
  const auto cam = PinholeCamera::create(640.0, 640, 480).value();
  const auto& face = testing::default_face();
  const auto with_irises = [&](const HeadPose& pose, const Gaze& g) {
    FeaturePointSet s = biased_view(cam, pose, {});
    const auto irises = iris_centres(face.head(), g);
    s.set(FeaturePointId::iris_r, *cam.project(pose.head_to_camera.apply(irises[0])));
    s.set(FeaturePointId::iris_l, *cam.project(pose.head_to_camera.apply(irises[1])));
    return s;
  };
  ReconstructionPipeline pipe(face, cam);
  const Gaze at_screen{0, 6};
  ASSERT_TRUE(pipe.calibrate(with_irises(HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), at_screen)).ok());
  const HeadPose turned = HeadPose::from_euler_deg(12, -5, 3, Vec3(10, 5, 620));
  for (const Gaze g : {Gaze{0, 6}, Gaze{20, 6}, Gaze{-15, -4}, Gaze{5, 20}}) {
    auto r = pipe.update(with_irises(turned, g));
    ASSERT_TRUE(r.ok() && r->gaze.has_value());
    EXPECT_NEAR(r->gaze->yaw_deg, g.yaw_deg - at_screen.yaw_deg, 1.5) << g.yaw_deg << " " << g.pitch_deg;
    EXPECT_NEAR(r->gaze->pitch_deg, g.pitch_deg - at_screen.pitch_deg, 1.5) << g.yaw_deg << " " << g.pitch_deg;
  }
  // A glance past a human eye's range is shown at its edge; without irises there is no gaze.
  const auto far = pipe.update(with_irises(HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), Gaze{45, 6}));
  ASSERT_TRUE(far.ok() && far->gaze);
  EXPECT_EQ(far->gaze->yaw_deg, kGazeMaxSideDeg);
  const auto none = pipe.update(biased_view(cam, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), {}));
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->gaze.has_value());
}

// The state across frames, on scripted inputs (the model's own points, no noise, 30 fps).
FeaturePointSet view(const PinholeCamera& cam, const SynthesisParams& p,
                     const FaceModel& face = testing::default_face()) {
  const auto pts = face.feature_points(p);
  const HeadPose pose = HeadPose::from_euler_deg(5, -3, 0, Vec3(0, 10, 600));
  FeaturePointSet s;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k)
    s.set(static_cast<FeaturePointId>(k), *cam.project(pose.head_to_camera.apply(pts[k])));
  return s;
}

// A step in a muscle (a smile's zygomaticus from rest to 0.8 between two frames) and a blink
// (on CGAL's head, which has no lids, orbicularis oculi to 1 and back in two frames) are
// followed at once: the state is a
// prediction the points override, not a low-pass.
TEST(ReconstructionState, AStepAndABlinkAreFollowedWithinAFrame) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  ReconstructionPipeline pipe(testing::default_face(), cam);
  ASSERT_TRUE(pipe.calibrate(view(cam, {})).ok());
  SynthesisParams smile, blink;
  smile[Param::zygomaticus_major_r] = 0.8;
  blink[Param::orbicularis_oculi_r] = blink[Param::orbicularis_oculi_l] = 1.0;
  int frame = 0;
  const auto step = [&](const SynthesisParams& p) {
    auto r = pipe.update(view(cam, p), frame++ / 30.0);
    EXPECT_TRUE(r.ok());
    return r ? r->params : SynthesisParams{};
  };
  for (int i = 0; i < 10; ++i) EXPECT_LT(step({})[Param::zygomaticus_major_r], 0.02);
  EXPECT_GT(step(smile)[Param::zygomaticus_major_r], 0.7) << "the step's first frame";
  for (int i = 0; i < 5; ++i) step({});
  EXPECT_GT(step(blink)[Param::orbicularis_oculi_r], 0.9) << "the blink's closed frame";
  EXPECT_LT(step({})[Param::orbicularis_oculi_r], 0.1) << "open again the next frame";
}

// On a head with lids (MakeHuman's) a blink is the lids' parameters, not orbicularis oculi, and a
// smile (whose orbicularis oculi narrows the eyes a little) leaves the lids open.
TEST(ReconstructionState, OnAHeadWithLidsABlinkIsTheLidsAndASmileLeavesThemOpen) {
  static const HeadModel head = load_built_in_head("makehuman").value();
  static const FaceModel face(head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  ReconstructionPipeline pipe(face, cam);
  ASSERT_TRUE(pipe.calibrate(view(cam, {}, face)).ok());
  SynthesisParams blink;
  blink[Param::lid_r] = blink[Param::lid_l] = 1.0;
  SynthesisParams smile;  // the corners up, orbicularis oculi narrowing the eyes by the skin alone
  smile[Param::zygomaticus_major_r] = smile[Param::zygomaticus_major_l] = 0.8;
  smile[Param::orbicularis_oculi_r] = smile[Param::orbicularis_oculi_l] = 0.15;
  int frame = 0;
  const auto step = [&](const SynthesisParams& p) {
    auto r = pipe.update(view(cam, p, face), frame++ / 30.0);
    EXPECT_TRUE(r.ok());
    return r ? r->params : SynthesisParams{};
  };
  for (int i = 0; i < 5; ++i) step({});
  const auto shut = step(blink);
  EXPECT_GT(shut[Param::lid_r], 0.9) << "the blink's closed frame";
  EXPECT_GT(shut[Param::lid_l], 0.9);
  EXPECT_LT(shut[Param::orbicularis_oculi_r], 0.1) << "a blink, not a squint";
  EXPECT_LT(step({})[Param::lid_r], 0.1) << "open again the next frame";
  for (int i = 0; i < 5; ++i) step({});
  SynthesisParams seen;
  for (int i = 0; i < 5; ++i) seen = step(smile);
  EXPECT_GT(seen[Param::zygomaticus_major_r], 0.6) << "the smile";
  EXPECT_LT(seen[Param::lid_r], 0.1) << "the eyes stay open";
  EXPECT_LT(seen[Param::lid_l], 0.1);
}

// A gap longer than max_gap_s (lost frames, an outage's key frame) and time running backward
// start the state again: the frame after them is solved as a fresh pipeline solves it.
// With the lids shut the eyes stay where they looked (the eye model's iris wanders behind a
// closed lid); open, they follow again.
TEST(ReconstructionState, OnAHeadWithLidsTheGazeHoldsThroughABlink) {
  static const HeadModel head = load_built_in_head("makehuman").value();
  static const FaceModel face(head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(5, -3, 0, Vec3(0, 10, 600));  // view()'s
  const auto with_irises = [&](const SynthesisParams& p, const Gaze& g) {
    FeaturePointSet s = view(cam, p, face);
    const auto irises = iris_centres(head, g);
    s.set(FeaturePointId::iris_r, *cam.project(pose.head_to_camera.apply(irises[0])));
    s.set(FeaturePointId::iris_l, *cam.project(pose.head_to_camera.apply(irises[1])));
    return s;
  };
  ReconstructionPipeline pipe(face, cam);
  ASSERT_TRUE(pipe.calibrate(with_irises({}, {})).ok());
  int frame = 0;
  const auto step = [&](const SynthesisParams& p, const Gaze& g) {
    auto r = pipe.update(with_irises(p, g), frame++ / 30.0);
    EXPECT_TRUE(r.ok() && r->gaze);
    return r.ok() && r->gaze ? *r->gaze : Gaze{};
  };
  Gaze shown;
  for (int i = 0; i < 10; ++i) shown = step({}, {15, 0});
  EXPECT_NEAR(shown.yaw_deg, 15.0, 1.5);
  SynthesisParams blink;
  blink[Param::lid_r] = blink[Param::lid_l] = 1.0;
  const Gaze during = step(blink, {-25, 10});
  EXPECT_GT(pipe.last()->params[Param::lid_r], 0.5);
  EXPECT_EQ(during.yaw_deg, shown.yaw_deg);
  EXPECT_EQ(during.pitch_deg, shown.pitch_deg);
  for (int i = 0; i < 10; ++i) shown = step({}, {-10, 0});
  EXPECT_NEAR(shown.yaw_deg, -10.0, 1.5);
}

TEST(ReconstructionState, AGapOrTimeRunningBackwardStartsTheStateAgain) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  TemporalOptions sticky;
  sticky.prior_weight = 50.0;  // a strong pull toward the prediction, so the state shows
  SynthesisParams laugh = expression_params(Expression::laugh), sad = expression_params(Expression::sad);
  const auto fresh_answer = [&](const SynthesisParams& p) {
    ReconstructionPipeline fresh(testing::default_face(), cam, sticky);
    EXPECT_TRUE(fresh.calibrate(view(cam, {})).ok());
    return fresh.update(view(cam, p), 0.0).value().params;
  };
  const SynthesisParams fresh_sad = fresh_answer(sad);
  for (double next_time : {0.1 + sticky.max_gap_s + 0.5, 0.05}) {
    ReconstructionPipeline pipe(testing::default_face(), cam, sticky);
    ASSERT_TRUE(pipe.calibrate(view(cam, {})).ok());
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(pipe.update(view(cam, laugh), 0.1 + i / 30.0).ok());
    // Within the gap the laugh's state holds the sad face back ...
    ReconstructionPipeline held(testing::default_face(), cam, sticky);
    ASSERT_TRUE(held.calibrate(view(cam, {})).ok());
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(held.update(view(cam, laugh), 0.1 + i / 30.0).ok());
    const SynthesisParams held_sad = held.update(view(cam, sad), 0.1 + 4 / 30.0).value().params;
    EXPECT_GT(rmse(held_sad, fresh_sad), 0.01) << "the state shows within the gap (or this test shows nothing)";
    // ... after it, or with time running backward, the sad face is solved afresh.
    const SynthesisParams after = pipe.update(view(cam, sad), next_time).value().params;
    EXPECT_LT(rmse(after, fresh_sad), 1e-9) << "at t = " << next_time;
  }
}

}  // namespace
}  // namespace mbasic::decoder
