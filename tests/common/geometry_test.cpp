#include "mbasic/common/geometry.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

namespace mbasic {
namespace {

void expect_mat_near(const Mat3& a, const Mat3& b, double tol) {
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(a[c][r], b[c][r], tol) << "element row " << r << " col " << c;
}

TEST(Geometry, ElementaryRotationsTurnCounterClockwise) {
  const Vec3 y = rotation_z(kPi / 2) * Vec3(1, 0, 0);
  EXPECT_NEAR(y.x, 0.0, 1e-12);
  EXPECT_NEAR(y.y, 1.0, 1e-12);
  const Vec3 z = rotation_x(kPi / 2) * Vec3(0, 1, 0);
  EXPECT_NEAR(z.z, 1.0, 1e-12);
  const Vec3 x = rotation_y(kPi / 2) * Vec3(0, 0, 1);
  EXPECT_NEAR(x.x, 1.0, 1e-12);
  EXPECT_TRUE(is_rotation(rotation_x(0.3) * rotation_y(-1.2) * rotation_z(2.0)));
}

TEST(Geometry, RodriguesRoundTripsOverRandomRotations) {
  const unsigned seed = 12345;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 2000; ++i) {
    Vec3 axis(u(rng), u(rng), u(rng));
    if (glm::length(axis) < 1e-3) continue;
    axis = glm::normalize(axis);
    // Angles across the whole range, including very small and nearly pi.
    const double angle = (i % 4 == 0) ? 1e-9 * (i + 1) : (i % 4 == 1) ? kPi - 1e-7 : (u(rng) + 1.0) * 0.5 * kPi;
    const Vec3 rvec = axis * angle;
    const Mat3 r = rotation_from_vector(rvec);
    ASSERT_TRUE(is_rotation(r, 1e-9)) << "seed " << seed << " i " << i;
    const Mat3 back = rotation_from_vector(rotation_to_vector(r));
    expect_mat_near(back, r, 1e-6);
    EXPECT_NEAR(rotation_angle_between(Mat3(1.0), r), angle, 1e-6) << "i " << i;
  }
}

TEST(Geometry, RotationVectorOfExactHalfTurn) {
  const Mat3 r = rotation_from_vector(Vec3(0, kPi, 0));
  const Vec3 v = rotation_to_vector(r);
  EXPECT_NEAR(glm::length(v), kPi, 1e-9);
  EXPECT_NEAR(std::abs(v.y), kPi, 1e-9);
}

TEST(Geometry, RigidTransformInverseAndComposition) {
  const RigidTransform a{rotation_x(0.4) * rotation_z(-0.7), Vec3(10, -20, 500)};
  const RigidTransform b{rotation_y(1.1), Vec3(-3, 4, 5)};
  const Vec3 p(12.5, -7.0, 33.0);
  const Vec3 via_compose = (a * b).apply(p);
  const Vec3 step_by_step = a.apply(b.apply(p));
  EXPECT_NEAR(glm::length(via_compose - step_by_step), 0.0, 1e-9);
  const Vec3 round_trip = a.inverse().apply(a.apply(p));
  EXPECT_NEAR(glm::length(round_trip - p), 0.0, 1e-9);
  const RigidTransform identity = a * a.inverse();
  expect_mat_near(identity.rotation, Mat3(1.0), 1e-12);
  EXPECT_NEAR(glm::length(identity.translation), 0.0, 1e-9);
}

TEST(Geometry, OrthonormalizeRepairsANoisyRotation) {
  Mat3 r = rotation_x(0.3) * rotation_y(0.2);
  r[0][1] += 1e-3;
  r[2][2] -= 2e-3;
  EXPECT_FALSE(is_rotation(r));
  const Mat3 fixed = orthonormalize(r);
  EXPECT_TRUE(is_rotation(fixed, 1e-10));
  EXPECT_LT(rotation_angle_between(fixed, rotation_x(0.3) * rotation_y(0.2)), 3e-3);
}

TEST(Geometry, IsRotationRejectsReflectionsAndNaN) {
  Mat3 reflection(1.0);
  reflection[0][0] = -1.0;
  EXPECT_FALSE(is_rotation(reflection));
  Mat3 nan_matrix(1.0);
  nan_matrix[1][1] = std::nan("");
  EXPECT_FALSE(is_rotation(nan_matrix));
  EXPECT_FALSE(is_finite(nan_matrix));
}

}  // namespace
}  // namespace mbasic
