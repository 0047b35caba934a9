#include "mbasic/common/params.hpp"

#include <cmath>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

namespace mbasic {
namespace {

TEST(Params, TableHasNineteenMusclesTheJawAndTwoLids) {
  const auto& t = param_table();
  std::size_t linear = 0, sphincter = 0, jaw = 0, lid = 0;
  std::set<std::string_view> names;
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(index(t[i].id), i);
    EXPECT_EQ(param_from_name(t[i].name), t[i].id);
    names.insert(t[i].name);
    linear += t[i].kind == MuscleKind::linear;
    sphincter += t[i].kind == MuscleKind::sphincter;
    jaw += t[i].kind == MuscleKind::jaw;
    lid += t[i].kind == MuscleKind::lid;
    EXPECT_EQ(t[i].min, 0.0);
    EXPECT_EQ(t[i].max, 1.0);
  }
  EXPECT_EQ(names.size(), kParamCount);
  EXPECT_EQ(linear, 16u);
  EXPECT_EQ(sphincter, 3u);
  EXPECT_EQ(jaw, 1u);
  EXPECT_EQ(lid, 2u);
  EXPECT_EQ(index(Param::lid_r), kPaperParamCount);  // after the paper's 20
  EXPECT_EQ(linear + sphincter, kMuscleCount);
  EXPECT_FALSE(param_from_name("risorius").has_value());
}

TEST(Params, ValidationAndClamping) {
  SynthesisParams p;
  EXPECT_TRUE(validate(p).ok());
  p[Param::zygomaticus_major_l] = 1.2;
  auto r = validate(p);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("zygomaticus_major_l"), std::string::npos);
  p[Param::jaw] = std::nan("");
  const SynthesisParams c = p.clamped();
  EXPECT_EQ(c[Param::zygomaticus_major_l], 1.0);
  EXPECT_EQ(c[Param::jaw], 0.0);
  EXPECT_TRUE(validate(c).ok());
  p = {};
  p[Param::frontalis_r] = -0.01;
  EXPECT_FALSE(validate(p).ok());
}

TEST(Params, RmseOverThePapersTwentyValuesAndTheLidsApart) {
  SynthesisParams a, b;
  b[Param::jaw] = 1.0;
  EXPECT_NEAR(rmse(a, b), std::sqrt(1.0 / 20.0), 1e-15);
  EXPECT_EQ(rmse(b, b), 0.0);
  b[Param::lid_l] = 1.0;
  EXPECT_NEAR(rmse(a, b), std::sqrt(1.0 / 20.0), 1e-15);  // the lids are not the paper's
  EXPECT_NEAR(lid_rmse(a, b), std::sqrt(1.0 / 2.0), 1e-15);
  a[Param::lid_r] = -0.1;
  EXPECT_FALSE(validate(a).ok());  // not wider than at rest
}

TEST(HeadPose, FacingTheCameraMapsHeadAxesToCameraAxes) {
  const HeadPose p = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  // The subject's left (head +X) is the image's right (camera +x); up is -y; the face looks
  // at the camera (-z).
  const Vec3 left = p.head_to_camera.apply(Vec3(10, 0, 0));
  const Vec3 up = p.head_to_camera.apply(Vec3(0, 10, 0));
  const Vec3 nose = p.head_to_camera.apply(Vec3(0, 0, 10));
  EXPECT_NEAR(left.x, 10.0, 1e-12);
  EXPECT_NEAR(up.y, -10.0, 1e-12);
  EXPECT_NEAR(nose.z, 590.0, 1e-12);
  EXPECT_TRUE(validate(p).ok());
}

TEST(HeadPose, PositiveYawTurnsTheFaceToTheSubjectsLeft) {
  const HeadPose p = HeadPose::from_euler_deg(30, 0, 0, Vec3(0, 0, 600));
  const Vec3 nose = p.head_to_camera.apply(Vec3(0, 0, 50)) - p.head_to_camera.translation;
  EXPECT_GT(nose.x, 0.0);  // towards the image's right, the subject's left
  const HeadPose down = HeadPose::from_euler_deg(0, 20, 0, Vec3(0, 0, 600));
  const Vec3 nose_down = down.head_to_camera.apply(Vec3(0, 0, 50)) - down.head_to_camera.translation;
  EXPECT_GT(nose_down.y, 0.0);  // chin down: the nose points lower in the image
}

TEST(HeadPose, EulerAnglesRoundTrip) {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> yaw(-60, 60), pitch(-45, 45), roll(-40, 40);
  for (int i = 0; i < 500; ++i) {
    const double a = yaw(rng), b = pitch(rng), c = roll(rng);
    const HeadPose p = HeadPose::from_euler_deg(a, b, c, Vec3(1, 2, 700));
    double a2, b2, c2;
    p.to_euler_deg(a2, b2, c2);
    EXPECT_NEAR(a, a2, 1e-9);
    EXPECT_NEAR(b, b2, 1e-9);
    EXPECT_NEAR(c, c2, 1e-9);
  }
}

TEST(HeadPose, ValidationRejectsBadRotationsAndPlacements) {
  HeadPose p = HeadPose::from_euler_deg(10, 5, 0, Vec3(0, 0, 600));
  p.head_to_camera.rotation[0][0] *= 2.0;
  EXPECT_FALSE(validate(p).ok());
  p = HeadPose::from_euler_deg(10, 5, 0, Vec3(0, 0, -600));
  EXPECT_FALSE(validate(p).ok());
  p = HeadPose::from_euler_deg(10, 5, 0, Vec3(std::nan(""), 0, 600));
  EXPECT_FALSE(validate(p).ok());
}

}  // namespace
}  // namespace mbasic
