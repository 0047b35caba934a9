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
  double neutral_rmse = 0;    // worst parameter RMSE on neutral frames
  double expression_rmse = 0; // mean parameter RMSE on the expressions
  double rotation_deg = 0;    // worst rotation error
};

Errors run(ReconstructionPipeline& pipe, const PinholeCamera& cam) {
  Errors e;
  const SynthesisParams expressions[] = {SynthesisParams{}, expression_params(Expression::smile), expression_params(Expression::surprise),
                                         expression_params(Expression::sad)};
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
      e.rotation_deg = std::max(e.rotation_deg,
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
  EXPECT_LT(with.rotation_deg, 0.5 * without.rotation_deg);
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

}  // namespace
}  // namespace mbasic::decoder
