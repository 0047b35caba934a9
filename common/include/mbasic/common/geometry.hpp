#pragma once
// Geometry on GLM, in double precision: vectors, rotations and rigid transforms.
// Frames and units are fixed once in docs/conventions.md: millimetres, the head frame
// (X = subject's left, Y = up, Z = out of the face) and the camera frame of OpenCV
// (x right, y down, z forward, into the scene).

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

namespace mbasic {

using Vec2 = glm::dvec2;
using Vec3 = glm::dvec3;
using Mat3 = glm::dmat3;  // column-major, as GLM: m[col][row]

inline constexpr double kPi = 3.14159265358979323846;
constexpr double deg_to_rad(double deg) noexcept { return deg * kPi / 180.0; }
constexpr double rad_to_deg(double rad) noexcept { return rad * 180.0 / kPi; }

bool is_finite(const Vec2& v) noexcept;
bool is_finite(const Vec3& v) noexcept;
bool is_finite(const Mat3& m) noexcept;

// Elementary rotations (right-handed, counter-clockwise looking down the axis).
Mat3 rotation_x(double rad) noexcept;
Mat3 rotation_y(double rad) noexcept;
Mat3 rotation_z(double rad) noexcept;

// Rodrigues: rotation vector (axis * angle, radians) <-> matrix.
Mat3 rotation_from_vector(const Vec3& rvec) noexcept;
Vec3 rotation_to_vector(const Mat3& r) noexcept;

// The angle (radians, in [0, pi]) of the rotation a^T b: the usual pose error metric.
double rotation_angle_between(const Mat3& a, const Mat3& b) noexcept;

// The nearest rotation (polar decomposition, via SVD-free Newton iterations) to a
// near-orthonormal matrix; used after numeric updates.
Mat3 orthonormalize(const Mat3& m) noexcept;
bool is_rotation(const Mat3& m, double tol = 1e-6) noexcept;

// p' = rotation * p + translation.
struct RigidTransform {
  Mat3 rotation{1.0};
  Vec3 translation{0.0};

  Vec3 apply(const Vec3& p) const noexcept { return rotation * p + translation; }
  RigidTransform inverse() const noexcept;
  // (a * b).apply(p) == a.apply(b.apply(p))
  friend RigidTransform operator*(const RigidTransform& a, const RigidTransform& b) noexcept;
};

}  // namespace mbasic
