#include "mbasic/common/gaze.hpp"

#include <algorithm>
#include <cmath>

namespace mbasic {

Gaze clamped(const Gaze& g) noexcept {
  const auto finite_or_zero = [](double v) { return std::isfinite(v) ? v : 0.0; };
  return {std::clamp(finite_or_zero(g.yaw_deg), -kGazeMaxSideDeg, kGazeMaxSideDeg),
          std::clamp(finite_or_zero(g.pitch_deg), -kGazeMaxUpDeg, kGazeMaxDownDeg)};
}

Mat3 gaze_rotation(const Gaze& g) noexcept {
  return rotation_y(deg_to_rad(g.yaw_deg)) * rotation_x(deg_to_rad(g.pitch_deg));
}

namespace {
// q scaled onto the ellipsoid of semi-axes r (q != 0).
Vec3 onto_ellipsoid(const Vec3& q, const Vec3& r) {
  if (!(r.x > 0 && r.y > 0 && r.z > 0)) return q;
  const Vec3 u = q / r;
  const double len = std::sqrt(glm::dot(u, u));
  return len > 0 ? q / len : q;
}
}  // namespace

void turn_eyes(const HeadModel& head, const Gaze& gaze, std::vector<glm::vec3>& positions) {
  if (gaze.yaw_deg == 0 && gaze.pitch_deg == 0) return;
  const Mat3 rotation = gaze_rotation(gaze);
  const std::size_t n = std::min(positions.size(), head.part.size());
  for (std::size_t v = 0; v < n; ++v) {
    const MeshPart part = head.part[v];
    if (part != MeshPart::eyeball_r && part != MeshPart::eyeball_l) continue;
    const int e = part == MeshPart::eyeball_r ? 0 : 1;
    const Vec3 c = head.annotation.eyes[e].centre;
    const Vec3 q = rotation * (Vec3(head.positions[v]) - c);
    positions[v] = glm::vec3(c + onto_ellipsoid(q, head.eyeball_semi_axes[e]));
  }
}

std::array<Vec3, 2> iris_centres(const HeadModel& head, const Gaze& gaze) {
  const Mat3 r = gaze_rotation(gaze);
  std::array<Vec3, 2> out;
  for (int e = 0; e < 2; ++e) {
    const auto& eye = head.annotation.eyes[e];
    const Vec3 q = r * Vec3(0.0, 0.0, eye.radius_mm);
    out[e] = eye.centre + onto_ellipsoid(q, head.eyeball_semi_axes[e]);
  }
  return out;
}

std::optional<Gaze> gaze_from_iris(const PinholeCamera& camera, const Mat3& head_to_camera, const Vec3& c,
                                   double radius_mm, const Vec2& iris_px) {
  if (!(radius_mm > 0) || !std::isfinite(iris_px.x) || !std::isfinite(iris_px.y) || !(c.z > 0)) return std::nullopt;
  const Vec3 d = glm::normalize(camera.ray(iris_px));
  // |t d - c| = r: t^2 - 2 t (d.c) + |c|^2 - r^2 = 0; the near root is the eyeball's front.
  const double b = glm::dot(d, c);
  const double disc = b * b - (glm::dot(c, c) - radius_mm * radius_mm);
  const Vec3 met = disc >= 0 ? (b - std::sqrt(disc)) * d : c + radius_mm * glm::normalize(b * d - c);
  const Vec3 dir = glm::transpose(head_to_camera) * ((met - c) / radius_mm);
  if (!std::isfinite(dir.x) || !std::isfinite(dir.y) || !std::isfinite(dir.z)) return std::nullopt;
  // dir = Ry(yaw) Rx(pitch) (0, 0, 1) = (cos p sin y, -sin p, cos p cos y).
  return Gaze{std::atan2(dir.x, dir.z) * 180.0 / kPi, std::asin(std::clamp(-dir.y, -1.0, 1.0)) * 180.0 / kPi};
}

}  // namespace mbasic
