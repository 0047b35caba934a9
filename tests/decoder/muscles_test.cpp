#include "mbasic/decoder/muscles.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "default_head.hpp"

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

const FaceModel& face() { return testing::default_face(); }

// The points the camera sees; with lips, profile 1's lip contour too.
FeaturePointSet image_of(const FaceModel& f, const PinholeCamera& cam, const HeadPose& pose, const SynthesisParams& p,
                         bool lips = false) {
  FeaturePointSet s;
  const auto pts = f.all_points(p);
  for (std::size_t i = 0; i < (lips ? kShapePointCount : kFeaturePointCount); ++i)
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

// The lip contour's rows: with exact places the solve is exact as with the 23; with noise
// on every point they halve the error on the mouth's muscles and the jaw (the places say
// what the 6 mouth points cannot); and a place slid along the contour (where the tracker's
// and the head's places disagree) moves the solution far less than one moved across it.
TEST(JointInversion, TheLipContourPaysOnTheMouthAndSlidingAlongItCostsLittle) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  JointOptions opt;
  opt.refine_pose = false;
  const HeadPose pose = HeadPose::from_euler_deg(8, -4, 2, Vec3(0, 0, 600));
  double err23 = 0, err39 = 0;
  const std::array<Param, 7> mouth = {Param::zygomaticus_major_r,
                                      Param::zygomaticus_major_l,
                                      Param::depressor_anguli_oris_r,
                                      Param::depressor_anguli_oris_l,
                                      Param::levator_labii_superioris_r,
                                      Param::orbicularis_oris,
                                      Param::jaw};
  for (unsigned seed = 1; seed <= 12; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::normal_distribution<double> noise(0.0, 0.5);
    SynthesisParams truth;
    for (auto m : mouth) truth[m] = u(rng) < 0.5 ? u(rng) : 0.0;
    const FeaturePointSet exact = image_of(face(), cam, pose, truth, true);
    auto r = invert_joint(face(), cam, pose, exact, {}, opt);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_LT(r->rms_reprojection_px, 0.05) << seed;
    FeaturePointSet noisy = exact;
    for (std::size_t i = 0; i < kMaxPointCount; ++i) noisy.position[i] += Vec2(noise(rng), noise(rng));
    const auto with = invert_joint(face(), cam, pose, noisy, {}, opt);
    const auto without = invert_joint(face(), cam, pose, noisy.restricted_to(PointProfile::paper), {}, opt);
    ASSERT_TRUE(with.ok() && without.ok());
    for (auto m : mouth) {
      err39 += std::pow(with->params[m] - truth[m], 2);
      err23 += std::pow(without->params[m] - truth[m], 2);
    }
  }
  EXPECT_LT(err39, 0.5 * err23) << "mouth RMSE with the contour " << std::sqrt(err39 / 84) << ", without "
                                << std::sqrt(err23 / 84);

  SynthesisParams smile;
  smile[Param::zygomaticus_major_r] = smile[Param::zygomaticus_major_l] = 0.6;
  const FeaturePointSet exact = image_of(face(), cam, pose, smile, true);
  const auto base = invert_joint(face(), cam, pose, exact, {}, opt).value();
  FeaturePointSet along = exact, across = exact;
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const auto id = lip_contour_id(k);
    const Vec2 r = exact.at(FeaturePointId::mouth_r), l = exact.at(FeaturePointId::mouth_l);
    const Vec2 t = glm::normalize(l - r), n(-t.y, t.x);
    along.position[index(id)] += 2.0 * t;   // 2 px along the lips (about the tangent at the middle places)
    across.position[index(id)] += 2.0 * n;  // 2 px across them
  }
  const auto a = invert_joint(face(), cam, pose, along, {}, opt).value();
  const auto c = invert_joint(face(), cam, pose, across, {}, opt).value();
  EXPECT_LT(rmse(a.params, base.params), 0.5 * rmse(c.params, base.params))
      << "along " << rmse(a.params, base.params) << ", across " << rmse(c.params, base.params);
}

// The pose prior: with a given pose 3 degrees off (as the rigid points give it when an
// expression moves the inner brows), the free joint fit moves the rotation well away from
// it; anchored, the rotation stays within a tenth of a degree of it.
TEST(JointInversion, ThePosePriorHoldsTheRotationNearTheGivenPose) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose truth_pose = HeadPose::from_euler_deg(8, -4, 2, Vec3(0, 0, 600));
  const HeadPose given = HeadPose::from_euler_deg(8, -1, 2, Vec3(0, 0, 600));
  SynthesisParams truth;
  truth[Param::frontalis_l] = truth[Param::frontalis_r] = 0.6;
  const auto image = image_of(face(), cam, truth_pose, truth);
  const auto moved = [&](const JointResult& r) {
    return rotation_angle_between(r.pose.head_to_camera.rotation, given.head_to_camera.rotation) * 180 / kPi;
  };
  JointOptions free_fit;
  free_fit.rest_l1 = 4.0;  // the decoder's rest prior (TemporalOptions)
  JointOptions anchored = free_fit;
  anchored.pose_prior = 1000;
  const auto a = invert_joint(face(), cam, given, image, {}, free_fit);
  const auto b = invert_joint(face(), cam, given, image, {}, anchored);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(moved(*a), 1.0);
  EXPECT_LT(moved(*b), 0.1);
  EXPECT_GT(b->params[Param::frontalis_l], 0.1);  // the brows still rise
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
