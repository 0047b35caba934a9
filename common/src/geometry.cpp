#include "mbasic/common/geometry.hpp"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

namespace mbasic {

bool is_finite(const Vec2& v) noexcept { return std::isfinite(v.x) && std::isfinite(v.y); }
bool is_finite(const Vec3& v) noexcept { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
bool is_finite(const Mat3& m) noexcept { return is_finite(m[0]) && is_finite(m[1]) && is_finite(m[2]); }

Mat3 rotation_x(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 r(1.0);
  r[1][1] = c;
  r[1][2] = s;  // column 1 = R * e_y = (0, c, s)
  r[2][1] = -s;
  r[2][2] = c;  // column 2 = R * e_z = (0, -s, c)
  return r;
}

Mat3 rotation_y(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 r(1.0);
  r[0][0] = c;
  r[0][2] = -s;  // R * e_x = (c, 0, -s)
  r[2][0] = s;
  r[2][2] = c;  // R * e_z = (s, 0, c)
  return r;
}

Mat3 rotation_z(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 r(1.0);
  r[0][0] = c;
  r[0][1] = s;  // R * e_x = (c, s, 0)
  r[1][0] = -s;
  r[1][1] = c;  // R * e_y = (-s, c, 0)
  return r;
}

Mat3 rotation_from_vector(const Vec3& rvec) noexcept {
  const double theta = glm::length(rvec);
  // Below this angle the first-order form is exact to double precision.
  if (theta < 1e-12) {
    Mat3 r(1.0);
    r[1][0] = -rvec.z;
    r[2][0] = rvec.y;
    r[0][1] = rvec.z;
    r[2][1] = -rvec.x;
    r[0][2] = -rvec.y;
    r[1][2] = rvec.x;
    return r;
  }
  const Vec3 k = rvec / theta;
  const double c = std::cos(theta), s = std::sin(theta), v = 1.0 - c;
  Mat3 r;
  // Column j holds R * e_j.
  r[0] = Vec3(c + k.x * k.x * v, k.y * k.x * v + k.z * s, k.z * k.x * v - k.y * s);
  r[1] = Vec3(k.x * k.y * v - k.z * s, c + k.y * k.y * v, k.z * k.y * v + k.x * s);
  r[2] = Vec3(k.x * k.z * v + k.y * s, k.y * k.z * v - k.x * s, c + k.z * k.z * v);
  return r;
}

Vec3 rotation_to_vector(const Mat3& r) noexcept {
  // r[c][r]: element (row, col) = r[col][row].
  const double trace = r[0][0] + r[1][1] + r[2][2];
  const double cos_theta = std::clamp((trace - 1.0) * 0.5, -1.0, 1.0);
  const double theta = std::acos(cos_theta);
  const Vec3 w(r[1][2] - r[2][1], r[2][0] - r[0][2], r[0][1] - r[1][0]);  // 2 sin(theta) k
  if (theta < 1e-6) return 0.5 * w;
  if (kPi - theta > 1e-4) return w * (theta / (2.0 * std::sin(theta)));
  // Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
  Vec3 k(std::sqrt(std::max(0.0, (r[0][0] + 1.0) * 0.5)), std::sqrt(std::max(0.0, (r[1][1] + 1.0) * 0.5)),
         std::sqrt(std::max(0.0, (r[2][2] + 1.0) * 0.5)));
  // Fix signs relative to the largest component using the off-diagonal terms.
  if (k.x >= k.y && k.x >= k.z) {
    k.y = std::copysign(k.y, r[0][1] + r[1][0]);
    k.z = std::copysign(k.z, r[0][2] + r[2][0]);
  } else if (k.y >= k.z) {
    k.x = std::copysign(k.x, r[0][1] + r[1][0]);
    k.z = std::copysign(k.z, r[1][2] + r[2][1]);
  } else {
    k.x = std::copysign(k.x, r[0][2] + r[2][0]);
    k.y = std::copysign(k.y, r[1][2] + r[2][1]);
  }
  k = glm::normalize(k);
  // Choose the sign that agrees with the (small) antisymmetric part, if any.
  if (glm::dot(k, w) < 0.0) k = -k;
  return k * theta;
}

double rotation_angle_between(const Mat3& a, const Mat3& b) noexcept {
  const Mat3 d = glm::transpose(a) * b;
  const double trace = d[0][0] + d[1][1] + d[2][2];
  return std::acos(std::clamp((trace - 1.0) * 0.5, -1.0, 1.0));
}

Mat3 orthonormalize(const Mat3& m) noexcept {
  // Newton iteration for the orthogonal polar factor: X <- (X + X^-T) / 2. Converges
  // quadratically from any non-singular start; a few steps suffice for near-rotations.
  Mat3 x = m;
  for (int i = 0; i < 30; ++i) {
    const Mat3 next = 0.5 * (x + glm::transpose(glm::inverse(x)));
    double diff = 0.0;
    for (int c = 0; c < 3; ++c) diff += glm::length(next[c] - x[c]);
    x = next;
    if (diff < 1e-15) break;
  }
  return x;
}

bool is_rotation(const Mat3& m, double tol) noexcept {
  if (!is_finite(m)) return false;
  const Mat3 should_be_identity = glm::transpose(m) * m;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r)
      if (std::abs(should_be_identity[c][r] - (c == r ? 1.0 : 0.0)) > tol) return false;
  return std::abs(glm::determinant(m) - 1.0) <= tol;
}

RigidTransform RigidTransform::inverse() const noexcept {
  const Mat3 rt = glm::transpose(rotation);
  return RigidTransform{rt, -(rt * translation)};
}

RigidTransform operator*(const RigidTransform& a, const RigidTransform& b) noexcept {
  return RigidTransform{a.rotation * b.rotation, a.rotation * b.translation + a.translation};
}

}  // namespace mbasic
