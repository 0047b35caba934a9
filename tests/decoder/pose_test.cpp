#include "mbasic/decoder/pose.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "default_head.hpp"

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/muscles.hpp"

namespace mbasic::decoder {
namespace {

const FaceModel& face() { return testing::default_face(); }

PinholeCamera camera() { return PinholeCamera::create(800.0, 640, 480).value(); }

FeaturePointSet project_all(const PinholeCamera& cam, const HeadPose& pose, const ModelPoints& pts, double noise,
                            std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, noise > 0 ? noise : 1.0);
  FeaturePointSet s;
  for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
    const auto p = cam.project(pose.head_to_camera.apply(pts[i]));
    if (!p) continue;
    s.set(static_cast<FeaturePointId>(i), *p + (noise > 0 ? Vec2(n(rng), n(rng)) : Vec2(0.0)));
  }
  return s;
}

HeadPose random_pose(std::mt19937& rng) {
  std::uniform_real_distribution<double> yaw(-30, 30), pitch(-20, 20), roll(-15, 15), z(400, 900), xy(-0.1, 0.1);
  const double depth = z(rng);
  return HeadPose::from_euler_deg(yaw(rng), pitch(rng), roll(rng), Vec3(xy(rng) * depth, xy(rng) * depth, depth));
}

using P3PSolver = std::vector<RigidTransform> (*)(const std::array<Vec3, 3>&, const std::array<Vec3, 3>&);

class P3PSolvers : public ::testing::TestWithParam<P3PSolver> {};

TEST_P(P3PSolvers, EveryKnownPoseIsAmongTheSolutions) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-60, 60);
  int total_solutions = 0, multi = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const std::array<Vec3, 3> world = {Vec3(u(rng), u(rng), u(rng)), Vec3(u(rng), u(rng), u(rng)),
                                       Vec3(u(rng), u(rng), u(rng))};
    const HeadPose pose = random_pose(rng);
    std::array<Vec3, 3> bearings;
    for (int k = 0; k < 3; ++k) bearings[k] = glm::normalize(pose.head_to_camera.apply(world[k]));
    const auto sols = GetParam()(world, bearings);
    ASSERT_FALSE(sols.empty()) << "trial " << trial;
    total_solutions += static_cast<int>(sols.size());
    multi += sols.size() > 1;
    double best = 1e9;
    for (const auto& s : sols) {
      EXPECT_TRUE(is_rotation(s.rotation, 1e-9)) << "trial " << trial;
      best = std::min(best, rotation_angle_between(s.rotation, pose.head_to_camera.rotation) +
                                glm::length(s.translation - pose.head_to_camera.translation) * 1e-3);
      // Every solution reproduces the three bearings (it is a solution, not noise).
      for (int k = 0; k < 3; ++k)
        EXPECT_GT(glm::dot(glm::normalize(s.apply(world[k])), bearings[k]), 1 - 1e-9) << "trial " << trial;
    }
    EXPECT_LT(best, 1e-6) << "trial " << trial;
  }
  // The ambiguous branches are exercised: many configurations have two or more solutions.
  EXPECT_GT(multi, 50);
  EXPECT_LE(total_solutions, 4 * 500);
}

TEST_P(P3PSolvers, DegenerateTrianglesGiveNoSolution) {
  const std::array<Vec3, 3> collinear = {Vec3(0, 0, 0), Vec3(10, 0, 0), Vec3(20, 0, 0)};
  const std::array<Vec3, 3> b = {glm::normalize(Vec3(0, 0, 1)), glm::normalize(Vec3(0.1, 0, 1)),
                                 glm::normalize(Vec3(0.2, 0, 1))};
  EXPECT_TRUE(GetParam()(collinear, b).empty());
  const std::array<Vec3, 3> coincident = {Vec3(1, 2, 3), Vec3(1, 2, 3), Vec3(4, 5, 6)};
  EXPECT_TRUE(GetParam()(coincident, b).empty());
  // Bearings that no triangle can produce (two the same, the third elsewhere) give none
  // either, rather than a NaN pose.
  const std::array<Vec3, 3> triangle = {Vec3(0, 0, 0), Vec3(30, 0, 0), Vec3(0, 40, 0)};
  const std::array<Vec3, 3> same = {glm::normalize(Vec3(0, 0, 1)), glm::normalize(Vec3(0, 0, 1)),
                                    glm::normalize(Vec3(0.1, 0.1, 1))};
  for (const auto& s : GetParam()(triangle, same)) EXPECT_TRUE(is_finite(s.translation));
}

INSTANTIATE_TEST_SUITE_P(Grunert, P3PSolvers, ::testing::Values(&solve_p3p));
INSTANTIATE_TEST_SUITE_P(LambdaTwist, P3PSolvers, ::testing::Values(&solve_p3p_lambda_twist));

// The fast path against the reference: the same solution set, pose for pose, over random
// triangles and poses, and on the face's own triples (flat-ish, which is where P3P has its
// two-fold ambiguities). The seed is printed on failure.
TEST(P3P, LambdaTwistFindsWhatGrunertFinds) {
  const auto& model = face().neutral_feature_points();
  int compared = 0, with_four = 0;
  for (unsigned seed = 1; seed <= 40; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-60, 60);
    for (int trial = 0; trial < 50; ++trial) {
      std::array<Vec3, 3> world;
      if (trial % 2 == 0) {
        world = {Vec3(u(rng), u(rng), u(rng)), Vec3(u(rng), u(rng), u(rng)), Vec3(u(rng), u(rng), u(rng))};
      } else {
        std::uniform_int_distribution<std::size_t> pick(0, kFeaturePointCount - 1);
        world = {model[pick(rng)], model[pick(rng)], model[pick(rng)]};
      }
      const HeadPose pose = random_pose(rng);
      std::array<Vec3, 3> bearings;
      for (int k = 0; k < 3; ++k) bearings[k] = glm::normalize(pose.head_to_camera.apply(world[k]));
      const auto reference = solve_p3p(world, bearings);
      const auto fast = solve_p3p_lambda_twist(world, bearings);
      if (reference.empty()) continue;  // degenerate triple (a point picked twice)
      ++compared;
      with_four += reference.size() == 4;
      // Near a double root the two may split or merge a pair; otherwise the counts agree.
      EXPECT_NEAR(double(fast.size()), double(reference.size()), 1.0) << "seed " << seed << " trial " << trial;
      for (const auto& r : reference) {
        double best = 1e9;
        for (const auto& f : fast)
          best = std::min(
              best, rotation_angle_between(f.rotation, r.rotation) + 1e-3 * glm::length(f.translation - r.translation));
        // Every reference solution the fast path has (a double root may be merged).
        if (best > 1e-5) {
          bool near_double = false;
          for (const auto& other : reference)
            near_double |= &other != &r && rotation_angle_between(other.rotation, r.rotation) < 1e-2;
          EXPECT_TRUE(near_double) << "seed " << seed << " trial " << trial << ": a solution is missing (" << best
                                   << ")";
        }
      }
    }
  }
  EXPECT_GT(compared, 1500);
  EXPECT_GT(with_four, 0);  // the four-solution branch is exercised
}

TEST(Kabsch, RecoversARigidTransformAndRefusesCollinearPoints) {
  const RigidTransform t{rotation_x(0.3) * rotation_y(-0.5), Vec3(1, 2, 600)};
  std::vector<Vec3> a = {Vec3(0, 0, 0), Vec3(50, 0, 0), Vec3(0, 40, 10), Vec3(5, 5, 30)}, b;
  for (const auto& p : a) b.push_back(t.apply(p));
  const auto fit = fit_rigid_transform(a, b);
  ASSERT_TRUE(fit.has_value());
  EXPECT_LT(rotation_angle_between(fit->rotation, t.rotation), 1e-9);
  EXPECT_LT(glm::length(fit->translation - t.translation), 1e-6);
  EXPECT_FALSE(fit_rigid_transform({Vec3(0), Vec3(1, 0, 0), Vec3(2, 0, 0)}, {Vec3(0), Vec3(1, 0, 0), Vec3(2, 0, 0)})
                   .has_value());
}

TEST(Pose, BothSolversRecoverExactPosesOfTheNeutralHead) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  std::mt19937 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const HeadPose truth = random_pose(rng);
    const auto image = project_all(cam, truth, model, 0.0, rng);
    const auto refined = solve_pose_refined(cam, image, model);
    ASSERT_TRUE(refined.ok()) << refined.error().message;
    EXPECT_LT(rad_to_deg(rotation_angle_between(refined->pose.head_to_camera.rotation, truth.head_to_camera.rotation)),
              1e-4)
        << "trial " << trial;
    EXPECT_LT(glm::length(refined->pose.head_to_camera.translation - truth.head_to_camera.translation), 1e-3);
    EXPECT_LT(refined->rms_reprojection_px, 1e-6);
    // The paper's method is biased by its 2D midpoint M, but it lands near the truth.
    const auto paper = solve_pose_paper(cam, image, model);
    ASSERT_TRUE(paper.ok()) << paper.error().message;
    EXPECT_LT(rad_to_deg(rotation_angle_between(paper->pose.head_to_camera.rotation, truth.head_to_camera.rotation)),
              8.0)
        << "trial " << trial;
  }
}

TEST(Pose, PropertyOverManySeedsWithNoise) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  for (unsigned seed = 1; seed <= 300; ++seed) {
    std::mt19937 rng(seed);
    const HeadPose truth = random_pose(rng);
    const auto image = project_all(cam, truth, model, 0.5, rng);
    const auto r = solve_pose_refined(cam, image, model);
    ASSERT_TRUE(r.ok()) << "seed " << seed << ": " << r.error().message;
    EXPECT_LT(rad_to_deg(rotation_angle_between(r->pose.head_to_camera.rotation, truth.head_to_camera.rotation)), 6.0)
        << "seed " << seed;
    EXPECT_TRUE(validate(r->pose).ok()) << "seed " << seed;
  }
}

// The fit weighted by the default head's expression motion, on every valid point.
RefineOptions expression_weighted() {
  static const PointMotion motion = expression_motion(face());
  RefineOptions o;
  o.expression = &motion;
  o.all_points = true;
  return o;
}

// The expression-weighted fit: exact on a neutral face, and on faces with expressions
// (the points moved by the forward model, the model's neutral points given) closer to the
// truth than the unweighted fit on the rigid points, over many seeds.
TEST(Pose, ExpressionWeightingIsExactOnNeutralFacesAndHelpsOnExpressions) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  const RefineOptions weighted = expression_weighted();
  std::vector<double> plain_err, weighted_err;
  for (unsigned seed = 1; seed <= 200; ++seed) {
    std::mt19937 rng(seed);
    const HeadPose truth = random_pose(rng);
    if (seed <= 20) {  // neutral, no noise: exact
      const auto image = project_all(cam, truth, model, 0.0, rng);
      const auto r = solve_pose_refined(cam, image, model, std::nullopt, weighted);
      ASSERT_TRUE(r.ok()) << "seed " << seed;
      EXPECT_LT(rad_to_deg(rotation_angle_between(r->pose.head_to_camera.rotation, truth.head_to_camera.rotation)),
                1e-4)
          << "seed " << seed;
      continue;
    }
    std::uniform_real_distribution<double> u(0.0, 1.0);
    SynthesisParams expression;
    for (std::size_t m = 0; m < kMuscleCount; ++m) expression.value[m] = u(rng) < 0.35 ? u(rng) : 0.0;
    const auto image = project_all(cam, truth, face().feature_points(expression), 0.5, rng);
    const auto plain = solve_pose_refined(cam, image, model);
    const auto w = solve_pose_refined(cam, image, model, std::nullopt, weighted);
    ASSERT_TRUE(plain.ok() && w.ok()) << "seed " << seed;
    plain_err.push_back(rotation_angle_between(plain->pose.head_to_camera.rotation, truth.head_to_camera.rotation));
    weighted_err.push_back(rotation_angle_between(w->pose.head_to_camera.rotation, truth.head_to_camera.rotation));
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  EXPECT_LT(median(weighted_err), 0.85 * median(plain_err))
      << "weighted " << rad_to_deg(median(weighted_err)) << " deg, plain " << rad_to_deg(median(plain_err)) << " deg";
}

// The weighted fit with what a live decoder gives it: a previous pose to stay near, and
// frames where only the rigid points are valid (the rest of the face lost).
TEST(Pose, ExpressionWeightingWithAPreviousPoseAndOnlyRigidPoints) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  RefineOptions weighted = expression_weighted();
  weighted.previous_weight = 1.0;
  std::mt19937 rng(7);
  const HeadPose truth = HeadPose::from_euler_deg(-14, 6, -4, Vec3(-20, 10, 700));
  FeaturePointSet image = project_all(cam, truth, model, 0.5, rng);
  const auto r = solve_pose_refined(cam, image, model, truth, weighted);
  ASSERT_TRUE(r.ok());
  EXPECT_LT(rad_to_deg(rotation_angle_between(r->pose.head_to_camera.rotation, truth.head_to_camera.rotation)), 1.0);
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    if (!info(static_cast<FeaturePointId>(i)).rigid) image.clear(static_cast<FeaturePointId>(i));
  const auto rigid_only = solve_pose_refined(cam, image, model, std::nullopt, weighted);
  ASSERT_TRUE(rigid_only.ok()) << rigid_only.error().message;
  EXPECT_LT(rad_to_deg(rotation_angle_between(rigid_only->pose.head_to_camera.rotation, truth.head_to_camera.rotation)),
            3.0);
  EXPECT_TRUE(validate(rigid_only->pose).ok());
}

TEST(Pose, PreviousPoseKeepsContinuity) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  std::mt19937 rng(3);
  const HeadPose truth = HeadPose::from_euler_deg(12, -5, 3, Vec3(10, -5, 650));
  const auto image = project_all(cam, truth, model, 0.5, rng);
  RefineOptions opt;
  opt.previous_weight = 1.0;
  const auto r = solve_pose_refined(cam, image, model, truth, opt);
  ASSERT_TRUE(r.ok());
  EXPECT_LT(rad_to_deg(rotation_angle_between(r->pose.head_to_camera.rotation, truth.head_to_camera.rotation)), 2.0);
}

TEST(Pose, DegenerateInputIsAStatusNeverANaNPose) {
  const auto cam = camera();
  const auto& model = face().neutral_feature_points();
  std::mt19937 rng(1);
  const auto good = project_all(cam, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), model, 0.0, rng);
  auto expect_refused = [&](FeaturePointSet s, const char* why) {
    for (int method = 0; method < 2; ++method) {
      auto r = method == 0 ? solve_pose_refined(cam, s, model) : solve_pose_paper(cam, s, model);
      ASSERT_FALSE(r.ok()) << why << " (method " << method << ")";
      EXPECT_TRUE(r.error().code == ErrorCode::degenerate || r.error().code == ErrorCode::invalid_argument) << why;
    }
  };
  FeaturePointSet nan = good;
  nan.set(FeaturePointId::nostril_l, Vec2(std::nan(""), 3));
  expect_refused(nan, "NaN");
  FeaturePointSet far = good;
  far.set(FeaturePointId::eye_l_outer, Vec2(1e6, 100));
  expect_refused(far, "far outside");
  FeaturePointSet coincident = good;
  for (auto id : kRigidPoints) coincident.set(id, Vec2(300, 200));
  for (auto id : {FeaturePointId::brow_r_outer, FeaturePointId::brow_l_outer}) coincident.set(id, Vec2(300, 200));
  expect_refused(coincident, "coincident");
  FeaturePointSet collinear = good;
  int k = 0;
  for (auto id : kRigidPoints) collinear.set(id, Vec2(100 + 40 * k++, 240));
  for (auto id : {FeaturePointId::brow_r_outer, FeaturePointId::brow_l_outer})
    collinear.set(id, Vec2(100 + 40 * k++, 240));
  expect_refused(collinear, "collinear");
  FeaturePointSet missing = good;
  for (auto id : kRigidPoints) missing.clear(id);
  expect_refused(missing, "missing points");
}

}  // namespace
}  // namespace mbasic::decoder
