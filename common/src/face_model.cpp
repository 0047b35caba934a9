#include "mbasic/common/face_model.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <glm/geometric.hpp>

namespace mbasic {
namespace {

Vec3 to_vec3(const glm::vec3& v) { return Vec3(v.x, v.y, v.z); }

// Rotation about a unit axis by an angle (Rodrigues), double precision. The cosine and sine
// once: a feature point's vertex turns its position and 19 displacements by the same angle.
struct AxisRotation {
  AxisRotation(const Vec3& unit_axis, double angle) : axis(unit_axis), c(std::cos(angle)), s(std::sin(angle)) {}
  Vec3 operator()(const Vec3& v) const { return v * c + glm::cross(axis, v) * s + axis * glm::dot(axis, v) * (1 - c); }
  Vec3 axis;
  double c, s;
};

// Full-contraction displacement of a skin point p for muscle index m (0..18).
Vec3 muscle_displacement(const HeadAnnotation& a, std::size_t m, const Vec3& p) {
  if (m < a.linear_muscles.size()) {
    const auto& lm = a.linear_muscles[m];
    const double w = linear_muscle_weight(lm, p);
    if (w == 0.0) return Vec3(0.0);
    const Vec3 to_attachment = lm.attachment - p;
    const double len = glm::length(to_attachment);
    return len > 0 ? to_attachment * (a.full_contraction_mm * w / len) : Vec3(0.0);
  }
  const auto& sm = a.sphincters[m - a.linear_muscles.size()];
  const double w = sphincter_weight(sm, p);
  if (w == 0.0) return Vec3(0.0);
  const double share = std::min(1.0, sm.k / 2.0) * w;
  return Vec3((sm.centre.x - p.x) * share * sm.squeeze_x, (sm.centre.y - p.y) * share * sm.squeeze_y, 0.0);
}

// The lids close with their own parameters (LidSpec); orbicularis oculi narrows the eye
// through the skin's squeeze alone.
Param lid_param(std::uint8_t eye) { return eye == 0 ? Param::lid_r : Param::lid_l; }
double lid_closure(const SynthesisParams& p, std::uint8_t eye) { return p[lid_param(eye)]; }

}  // namespace

double linear_muscle_weight(const LinearMuscle& m, const Vec3& p) noexcept {
  const Vec3 to_p = p - m.attachment;
  const double d = glm::length(to_p);
  if (d >= m.rf_mm || d <= 0.0) return 0.0;
  const Vec3 axis = m.insertion - m.attachment;
  const double cos_alpha = glm::dot(to_p, axis) / (d * glm::length(axis));
  const double alpha = std::acos(std::clamp(cos_alpha, -1.0, 1.0));
  if (alpha >= m.zone_rad) return 0.0;
  const double angular = std::pow(std::cos(alpha / m.zone_rad * kPi / 2), m.ca);
  const double radial = d < m.rs_mm ? std::pow(std::cos((1.0 - d / m.rs_mm) * kPi / 2), m.cr)
                                    : std::pow(std::cos((d - m.rs_mm) / (m.rf_mm - m.rs_mm) * kPi / 2), m.cr);
  return m.k * angular * radial;
}

double sphincter_weight(const SphincterMuscle& m, const Vec3& p) noexcept {
  const double dx = (p.x - m.centre.x) / m.semi_axis_x_mm, dy = (p.y - m.centre.y) / m.semi_axis_y_mm;
  const double r = std::sqrt(dx * dx + dy * dy);
  if (r >= 1.0) return 0.0;
  // Only the front of the face: a sphincter lies in the skin around an opening.
  if (p.z < m.centre.z - 25.0) return 0.0;
  return std::pow(std::cos(r * kPi / 2), m.cr);
}

void deform_reference(const HeadModel& head, const SynthesisParams& params, std::vector<glm::vec3>& out) {
  const SynthesisParams p = params.clamped();
  const auto& a = head.annotation;
  out = head.positions;
  for (std::size_t v = 0; v < head.positions.size(); ++v) {
    const Vec3 neutral = to_vec3(head.positions[v]);
    Vec3 moved = neutral;
    // Muscles move the skin; the jaw also carries the lower teeth and the tongue.
    if (v < head.skin_vertices)
      for (std::size_t m = 0; m < kMuscleCount; ++m) moved += p.value[m] * muscle_displacement(a, m, neutral);
    if (head.lid_angle[v] != 0.0f) {
      const Vec3& c = a.eyes[head.lid_eye[v]].centre;
      moved = c + AxisRotation(Vec3(1, 0, 0), lid_closure(p, head.lid_eye[v]) * head.lid_angle[v])(moved - c);
    }
    const double angle = p[Param::jaw] * a.jaw.max_angle_rad * head.jaw_weight[v];
    if (angle != 0.0) moved = a.jaw.pivot + AxisRotation(a.jaw.axis, angle)(moved - a.jaw.pivot);
    out[v] = glm::vec3(moved.x, moved.y, moved.z);
  }
}

FaceModel::FaceModel(const HeadModel& head) : head_(head) {
  const auto& a = head.annotation;
  for (std::size_t m = 0; m < kMuscleCount; ++m)
    for (std::size_t v = 0; v < head.skin_vertices; ++v) {
      const Vec3 d = muscle_displacement(a, m, to_vec3(head.positions[v]));
      if (d != Vec3(0.0)) influence_[m].push_back({static_cast<std::uint32_t>(v), glm::vec3(d.x, d.y, d.z)});
    }
  for (std::size_t v = 0; v < head.positions.size(); ++v) {
    if (head.jaw_weight[v] > 0.0f) jaw_vertices_.push_back(static_cast<std::uint32_t>(v));
    if (head.lid_angle[v] != 0.0f) lid_vertices_.push_back(static_cast<std::uint32_t>(v));
  }
  for (std::size_t i = 0; i < kShapePointCount; ++i) {
    const auto& sp = head.feature_points[i];
    const auto& tri = head.triangles[sp.triangle];
    neutral_all_[i] = Vec3(0.0);
    for (int k = 0; k < 3; ++k) {
      PointVertex& pv = point_vertices_[i][k];
      pv.vertex = tri[k];
      pv.weight = sp.weights[k];
      pv.neutral = to_vec3(head.positions[tri[k]]);
      for (std::size_t m = 0; m < kMuscleCount; ++m) pv.displacement[m] = muscle_displacement(a, m, pv.neutral);
      pv.jaw = head.jaw_weight[tri[k]];
      pv.lid_angle = head.lid_angle[tri[k]];
      pv.lid_eye = head.lid_eye[tri[k]];
      neutral_all_[i] += pv.weight * pv.neutral;
    }
  }
  std::copy_n(neutral_all_.begin(), kFeaturePointCount, neutral_points_.begin());
}

std::size_t FaceModel::influence_count() const noexcept {
  std::size_t n = 0;
  for (const auto& v : influence_) n += v.size();
  return n;
}

void FaceModel::deform(const SynthesisParams& params, std::vector<glm::vec3>& out) const {
  const SynthesisParams p = params.clamped();
  out.assign(head_.positions.begin(), head_.positions.end());
  for (std::size_t m = 0; m < kMuscleCount; ++m) {
    const auto c = static_cast<float>(p.value[m]);
    if (c == 0.0f) continue;
    for (const auto& inf : influence_[m]) out[inf.vertex] += c * inf.displacement;
  }
  const auto& eyes = head_.annotation.eyes;
  for (std::uint32_t v : lid_vertices_) {
    const std::uint8_t e = head_.lid_eye[v];
    const float angle = static_cast<float>(lid_closure(p, e)) * head_.lid_angle[v];
    if (angle == 0.0f) continue;
    const glm::vec3 c(eyes[e].centre.x, eyes[e].centre.y, eyes[e].centre.z);
    const float cs = std::cos(angle), sn = std::sin(angle);
    const glm::vec3 r = out[v] - c;
    out[v] = c + glm::vec3(r.x, r.y * cs - r.z * sn, r.y * sn + r.z * cs);
  }
  const double max_angle = p[Param::jaw] * head_.annotation.jaw.max_angle_rad;
  if (max_angle == 0.0) return;
  const auto& jaw = head_.annotation.jaw;
  const glm::vec3 pivot(jaw.pivot.x, jaw.pivot.y, jaw.pivot.z), axis(jaw.axis.x, jaw.axis.y, jaw.axis.z);
  for (std::uint32_t v : jaw_vertices_) {
    const float angle = static_cast<float>(max_angle) * head_.jaw_weight[v];
    const float c = std::cos(angle), s = std::sin(angle);
    const glm::vec3 r = out[v] - pivot;
    out[v] = pivot + r * c + glm::cross(axis, r) * s + axis * glm::dot(axis, r) * (1 - c);
  }
}

std::array<Vec3, kFeaturePointCount> FaceModel::feature_points(const SynthesisParams& params) const {
  std::array<Vec3, kFeaturePointCount> out;
  points_and_jacobian<std::tuple_size_v<decltype(out)>>(params, out, nullptr);
  return out;
}

std::array<Vec3, kFeaturePointCount> FaceModel::feature_points(const SynthesisParams& params,
                                                               PointJacobian<kFeaturePointCount>& jacobian) const {
  std::array<Vec3, kFeaturePointCount> out;
  points_and_jacobian(params, out, &jacobian);
  return out;
}

std::array<Vec3, kShapePointCount> FaceModel::all_points(const SynthesisParams& params) const {
  std::array<Vec3, kShapePointCount> out;
  points_and_jacobian<std::tuple_size_v<decltype(out)>>(params, out, nullptr);
  return out;
}

std::array<Vec3, kShapePointCount> FaceModel::all_points(const SynthesisParams& params,
                                                         PointJacobian<kShapePointCount>& jacobian) const {
  std::array<Vec3, kShapePointCount> out;
  points_and_jacobian(params, out, &jacobian);
  return out;
}

template <std::size_t N>
void FaceModel::points_and_jacobian(const SynthesisParams& params, std::array<Vec3, N>& out,
                                    PointJacobian<N>* jacobian) const {
  static_assert(N <= kShapePointCount);
  const SynthesisParams p = params.clamped();
  const auto& jaw = head_.annotation.jaw;
  for (std::size_t i = 0; i < N; ++i) {
    out[i] = Vec3(0.0);
    if (jacobian)
      for (auto& col : (*jacobian)[i]) col = Vec3(0.0);
    for (const PointVertex& pv : point_vertices_[i]) {
      Vec3 moved = pv.neutral;
      for (std::size_t m = 0; m < kMuscleCount; ++m) moved += p.value[m] * pv.displacement[m];
      // The lid, then the jaw, each a rotation by angle = param * max * w, whose derivative
      // d/d(param) of R(angle) r is (max * w) axis x R r.
      const Param lid_p = lid_param(pv.lid_eye);
      const Vec3 lid_centre = head_.annotation.eyes[pv.lid_eye].centre, x_axis(1, 0, 0);
      const AxisRotation lid(x_axis, p[lid_p] * pv.lid_angle);
      const Vec3 lid_rotated = lid(moved - lid_centre);
      moved = lid_centre + lid_rotated;
      const AxisRotation turn(jaw.axis, p[Param::jaw] * jaw.max_angle_rad * pv.jaw);
      const Vec3 rotated = turn(moved - jaw.pivot);
      out[i] += pv.weight * (jaw.pivot + rotated);
      if (!jacobian) continue;
      auto& row = (*jacobian)[i];
      for (std::size_t m = 0; m < kMuscleCount; ++m) row[m] += pv.weight * turn(lid(pv.displacement[m]));
      row[index(lid_p)] += pv.weight * pv.lid_angle * turn(glm::cross(x_axis, lid_rotated));
      row[index(Param::jaw)] += pv.weight * jaw.max_angle_rad * pv.jaw * glm::cross(jaw.axis, rotated);
    }
  }
}

// ---- Expressions ------------------------------------------------------------------------

std::string_view to_string(Expression e) noexcept {
  switch (e) {
    case Expression::neutral:
      return "neutral";
    case Expression::smile:
      return "smile";
    case Expression::laugh:
      return "laugh";
    case Expression::fear:
      return "fear";
    case Expression::sad:
      return "sad";
    case Expression::anger:
      return "anger";
    case Expression::disgust:
      return "disgust";
    case Expression::surprise:
      return "surprise";
  }
  return "unknown";
}

Result<Expression> expression_from_name(std::string_view name) {
  for (auto e : kExpressions)
    if (to_string(e) == name) return e;
  std::string known;
  for (auto e : kExpressions) known += (known.empty() ? "" : ", ") + std::string(to_string(e));
  return make_error(ErrorCode::not_found, "unknown expression \"" + std::string(name) + "\" (known: " + known + ")");
}

SynthesisParams expression_params(Expression e) noexcept {
  SynthesisParams p;
  auto both = [&p](Param right, double v) {
    p[right] = v;
    p[static_cast<Param>(index(right) + 1)] = v;
  };
  switch (e) {
    case Expression::neutral:
      break;
    case Expression::smile:  // zygomaticus lifts the corners, the eyes narrow a little
      both(Param::zygomaticus_major_r, 0.8);
      both(Param::orbicularis_oculi_r, 0.15);
      both(Param::lid_r, 0.15);
      p[Param::jaw] = 0.05;
      break;
    case Expression::laugh:  // a broad smile with the mouth open and the eyes squeezed
      both(Param::zygomaticus_major_r, 1.0);
      both(Param::levator_labii_superioris_r, 0.4);
      both(Param::orbicularis_oculi_r, 0.45);
      both(Param::lid_r, 0.45);
      p[Param::jaw] = 0.6;
      break;
    case Expression::fear:  // brows up and drawn together, lips stretched back, jaw dropped
      both(Param::frontalis_r, 0.8);
      both(Param::corrugator_r, 0.5);
      both(Param::buccinator_r, 0.6);
      both(Param::depressor_labii_inferioris_r, 0.4);
      p[Param::jaw] = 0.35;
      break;
    case Expression::sad:  // inner brows together, mouth corners down
      both(Param::corrugator_r, 0.6);
      both(Param::depressor_anguli_oris_r, 0.8);
      both(Param::frontalis_r, 0.2);
      break;
    case Expression::anger:  // brows down and together, eyes narrowed, lips pressed
      both(Param::corrugator_r, 1.0);
      both(Param::orbicularis_oculi_r, 0.35);
      both(Param::lid_r, 0.35);
      p[Param::orbicularis_oris] = 0.5;
      both(Param::levator_labii_alaeque_nasi_r, 0.3);
      break;
    case Expression::disgust:  // the nose wrinkled and the upper lip raised
      both(Param::levator_labii_alaeque_nasi_r, 0.9);
      both(Param::levator_labii_superioris_r, 0.7);
      both(Param::corrugator_r, 0.4);
      both(Param::depressor_anguli_oris_r, 0.3);
      break;
    case Expression::surprise:  // brows high, eyes wide, jaw dropped
      both(Param::frontalis_r, 1.0);
      p[Param::jaw] = 0.7;
      break;
  }
  return p;
}

}  // namespace mbasic
