#include "mbasic/decoder/muscles.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "default_head.hpp"

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

const FaceModel& face() { return testing::default_face(); }

FeaturePointSet image_of(const FaceModel& f, const PinholeCamera& cam, const HeadPose& pose, const SynthesisParams& p) {
  FeaturePointSet s;
  const auto pts = f.feature_points(p);
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    s.set(static_cast<FeaturePointId>(i), *cam.project(pose.head_to_camera.apply(pts[i])));
  return s;
}

TEST(JointInversion, RoundTripsSparseExpressionsExactly) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  JointOptions opt;
  opt.refine_pose = false;
  opt.prior_weight = 0.001;
  for (unsigned seed = 1; seed <= 40; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    SynthesisParams truth;
    // Two or three muscles and the jaw: a face a person makes.
    for (int k = 0; k < 3; ++k) truth.value[rng() % kMuscleCount] = u(rng);
    truth[Param::jaw] = 0.6 * u(rng);
    const HeadPose pose = HeadPose::from_euler_deg(20 * (u(rng) - 0.5), 10 * (u(rng) - 0.5), 0, Vec3(0, 0, 600));
    const auto r = invert_joint(face(), cam, pose, image_of(face(), cam, pose, truth), {}, opt);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_LT(r->rms_reprojection_px, 0.05) << "seed " << seed;
    EXPECT_LT(rmse(r->params, truth), 0.05) << "seed " << seed;
    EXPECT_TRUE(validate(r->params).ok());
  }
}

TEST(JointInversion, RecoversEachPresetAndKeepsBounds) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(10, -5, 3, Vec3(15, -10, 650));
  for (auto e : kExpressions) {
    const auto truth = expression_params(e);
    auto r = invert_joint(face(), cam, pose, image_of(face(), cam, pose, truth));
    ASSERT_TRUE(r.ok()) << to_string(e);
    EXPECT_LT(rmse(r->params, truth), 0.08) << to_string(e);
    for (double v : r->params.value) {
      EXPECT_GE(v, 0.0);
      EXPECT_LE(v, 1.0);
    }
  }
}

TEST(JointInversion, JawFromTheChinOrElseFromTheLowerLip) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  SynthesisParams truth;
  truth[Param::jaw] = 0.5;
  auto image = image_of(face(), cam, pose, truth);
  auto with_chin = invert_joint(face(), cam, pose, image);
  ASSERT_TRUE(with_chin.ok());
  EXPECT_NEAR(with_chin->params[Param::jaw], 0.5, 0.03);
  image.clear(FeaturePointId::chin);
  auto without = invert_joint(face(), cam, pose, image);
  ASSERT_TRUE(without.ok());
  EXPECT_NEAR(without->params[Param::jaw], 0.5, 0.08);
}

TEST(PaperInversion, FollowsTheTableOnSingleMuscles) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  for (Param m : {Param::frontalis_l, Param::corrugator_r, Param::zygomaticus_major_l, Param::jaw}) {
    SynthesisParams truth;
    truth[m] = 0.6;
    auto r = invert_paper(face(), image_of(face(), cam, pose, truth));
    ASSERT_TRUE(r.ok()) << info(m).name;
    EXPECT_GT(r->value[index(m)], 0.25) << info(m).name;  // it finds the muscle, roughly
    EXPECT_TRUE(validate(*r).ok());
  }
}

TEST(Inversion, BadInputIsRefused) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  auto image = image_of(face(), cam, pose, {});
  FeaturePointSet nan = image;
  nan.set(FeaturePointId::mouth_l, Vec2(std::nan(""), 1));
  EXPECT_FALSE(invert_joint(face(), cam, pose, nan).ok());
  EXPECT_FALSE(invert_paper(face(), nan).ok());
  FeaturePointSet few;
  for (int i = 0; i < 4; ++i) few.set(static_cast<FeaturePointId>(i), image.position[i]);
  EXPECT_EQ(invert_joint(face(), cam, pose, few).error().code, ErrorCode::degenerate);
  EXPECT_EQ(invert_paper(face(), few).error().code, ErrorCode::degenerate);
  HeadPose behind = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, -600));
  EXPECT_FALSE(invert_joint(face(), cam, behind, image).ok());
  SynthesisParams bad_prior;
  bad_prior[Param::jaw] = 3.0;
  EXPECT_FALSE(invert_joint(face(), cam, pose, image, bad_prior).ok());
}

}  // namespace
}  // namespace mbasic::decoder
