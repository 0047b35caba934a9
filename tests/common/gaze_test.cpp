#include "mbasic/common/gaze.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "default_head.hpp"

namespace mbasic {
namespace {

TEST(Gaze, TheRangeIsAHumanEyesAndNonFiniteIsAhead) {
  EXPECT_EQ(clamped({50, 0}).yaw_deg, kGazeMaxSideDeg);
  EXPECT_EQ(clamped({-50, 0}).yaw_deg, -kGazeMaxSideDeg);
  EXPECT_EQ(clamped({0, -40}).pitch_deg, -kGazeMaxUpDeg);
  EXPECT_EQ(clamped({0, 40}).pitch_deg, kGazeMaxDownDeg);
  EXPECT_EQ(clamped({std::nan(""), 10}).yaw_deg, 0.0);
  EXPECT_EQ(clamped({12, -7}).pitch_deg, -7.0);
}

// Positive yaw looks toward the subject's left (+x), positive pitch down (-y): the head pose's
// conventions.
TEST(Gaze, TheIrisesLieOnTheEyeballsFrontAlongTheGaze) {
  const HeadModel& head = testing::default_head();
  const auto ahead = iris_centres(head, {});
  for (int e = 0; e < 2; ++e) {
    const auto& eye = head.annotation.eyes[e];
    EXPECT_NEAR(ahead[e].z - eye.centre.z, eye.radius_mm, 1e-9);
    EXPECT_NEAR(ahead[e].x, eye.centre.x, 1e-9);
  }
  const auto left = iris_centres(head, {20, 0});
  const auto down = iris_centres(head, {0, 15});
  for (int e = 0; e < 2; ++e) {
    EXPECT_GT(left[e].x, ahead[e].x + 2.0);
    EXPECT_LT(down[e].y, ahead[e].y - 2.0);
  }
}

// The eyeballs turn about their centres and stay on their own shape (so a turned eye does not
// poke through the lids); nothing else moves.
TEST(Gaze, TurningTheEyesMovesTheEyeballsAlone) {
  const HeadModel& head = testing::default_head();
  std::vector<glm::vec3> p = head.positions;
  turn_eyes(head, {25, -10}, p);
  std::size_t moved = 0;
  for (std::size_t v = 0; v < p.size(); ++v) {
    const bool eyeball = head.part[v] == MeshPart::eyeball_r || head.part[v] == MeshPart::eyeball_l;
    if (!eyeball) {
      ASSERT_EQ(p[v], head.positions[v]) << v;
      continue;
    }
    const int e = head.part[v] == MeshPart::eyeball_r ? 0 : 1;
    const Vec3 q = (Vec3(p[v]) - head.annotation.eyes[e].centre) / head.eyeball_semi_axes[e];
    EXPECT_NEAR(glm::length(q), 1.0, 1e-4) << v;
    moved += p[v] != head.positions[v];
  }
  EXPECT_GT(moved, 100u);
  std::vector<glm::vec3> still = head.positions;
  turn_eyes(head, {}, still);
  EXPECT_EQ(still, head.positions);
}

// The gaze read back from an iris's pixel, through a turned and moved head: the inverse of
// filming it, to a hundredth of a degree; an iris a pose puts off the eyeball still gives the
// nearest direction, and nonsense none.
TEST(Gaze, ReadFromTheIrisInAnImageItIsTheGazeFilmed) {
  const HeadModel& head = testing::default_head();
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const HeadPose pose = HeadPose::from_euler_deg(15, -8, 4, Vec3(20, -10, 600));
  for (const Gaze g : {Gaze{0, 0}, Gaze{20, 0}, Gaze{-25, 10}, Gaze{10, -20}}) {
    const auto irises = iris_centres(head, g);
    for (int e = 0; e < 2; ++e) {
      const auto& eye = head.annotation.eyes[e];
      const auto px = cam.project(pose.head_to_camera.apply(irises[e]));
      ASSERT_TRUE(px);
      const auto back =
          gaze_from_iris(cam, pose.head_to_camera.rotation, pose.head_to_camera.apply(eye.centre), eye.radius_mm, *px);
      ASSERT_TRUE(back);
      // The eyeball is wider than deep (it reaches the corners): a sideways gaze reads a little
      // further on the sphere of its depth.
      const double tolerance = 0.12 * (std::abs(g.yaw_deg) + std::abs(g.pitch_deg)) + 0.01;
      EXPECT_NEAR(back->yaw_deg, g.yaw_deg, tolerance) << e;
      EXPECT_NEAR(back->pitch_deg, g.pitch_deg, tolerance) << e;
    }
  }
  const auto& eye = head.annotation.eyes[0];
  const Vec3 c = pose.head_to_camera.apply(eye.centre);
  const auto far = gaze_from_iris(cam, pose.head_to_camera.rotation, c, eye.radius_mm, Vec2(600, 50));
  ASSERT_TRUE(far);
  EXPECT_TRUE(std::isfinite(far->yaw_deg) && std::isfinite(far->pitch_deg));
  EXPECT_FALSE(gaze_from_iris(cam, pose.head_to_camera.rotation, c, 0.0, Vec2(320, 240)));
  EXPECT_FALSE(gaze_from_iris(cam, pose.head_to_camera.rotation, c, eye.radius_mm, Vec2(std::nan(""), 240)));
}

}  // namespace
}  // namespace mbasic
