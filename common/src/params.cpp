#include "mbasic/common/params.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <glm/matrix.hpp>

namespace mbasic {
namespace {

using K = MuscleKind;

constexpr std::array<ParamInfo, kParamCount> kParams{{
    {Param::frontalis_r, "frontalis_r", K::linear, "raises the right eyebrow (forehead)", 0, 1},
    {Param::frontalis_l, "frontalis_l", K::linear, "raises the left eyebrow (forehead)", 0, 1},
    {Param::corrugator_r, "corrugator_r", K::linear, "pulls the right inner brow down and in (frown)", 0, 1},
    {Param::corrugator_l, "corrugator_l", K::linear, "pulls the left inner brow down and in (frown)", 0, 1},
    {Param::levator_labii_alaeque_nasi_r, "levator_labii_alaeque_nasi_r", K::linear,
     "raises the right nostril wing and upper lip (sneer)", 0, 1},
    {Param::levator_labii_alaeque_nasi_l, "levator_labii_alaeque_nasi_l", K::linear,
     "raises the left nostril wing and upper lip (sneer)", 0, 1},
    {Param::levator_labii_superioris_r, "levator_labii_superioris_r", K::linear, "raises the right upper lip", 0, 1},
    {Param::levator_labii_superioris_l, "levator_labii_superioris_l", K::linear, "raises the left upper lip", 0, 1},
    {Param::zygomaticus_major_r, "zygomaticus_major_r", K::linear, "pulls the right mouth corner up and out (smile)", 0,
     1},
    {Param::zygomaticus_major_l, "zygomaticus_major_l", K::linear, "pulls the left mouth corner up and out (smile)", 0,
     1},
    {Param::buccinator_r, "buccinator_r", K::linear, "pulls the right mouth corner straight back", 0, 1},
    {Param::buccinator_l, "buccinator_l", K::linear, "pulls the left mouth corner straight back", 0, 1},
    {Param::depressor_labii_inferioris_r, "depressor_labii_inferioris_r", K::linear, "pulls the right lower lip down",
     0, 1},
    {Param::depressor_labii_inferioris_l, "depressor_labii_inferioris_l", K::linear, "pulls the left lower lip down", 0,
     1},
    {Param::depressor_anguli_oris_r, "depressor_anguli_oris_r", K::linear, "pulls the right mouth corner down (sad)", 0,
     1},
    {Param::depressor_anguli_oris_l, "depressor_anguli_oris_l", K::linear, "pulls the left mouth corner down (sad)", 0,
     1},
    {Param::orbicularis_oculi_r, "orbicularis_oculi_r", K::sphincter,
     "narrows the right eye and the skin about it (squint)", 0, 1},
    {Param::orbicularis_oculi_l, "orbicularis_oculi_l", K::sphincter,
     "narrows the left eye and the skin about it (squint)", 0, 1},
    {Param::orbicularis_oris, "orbicularis_oris", K::sphincter, "purses the lips", 0, 1},
    {Param::jaw, "jaw", K::jaw, "opens the jaw (fraction of the model's maximum angle)", 0, 1},
    {Param::lid_r, "lid_r", K::lid, "closes the right lids (blink; 1 shut)", 0, 1},
    {Param::lid_l, "lid_l", K::lid, "closes the left lids (blink; 1 shut)", 0, 1},
}};

}  // namespace

const std::array<ParamInfo, kParamCount>& param_table() noexcept { return kParams; }
const ParamInfo& info(Param p) noexcept { return kParams[index(p)]; }

std::optional<Param> param_from_name(std::string_view name) noexcept {
  for (const auto& row : kParams)
    if (row.name == name) return row.id;
  return std::nullopt;
}

SynthesisParams SynthesisParams::clamped() const noexcept {
  SynthesisParams out;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const double v = value[i];
    out.value[i] = std::isfinite(v) ? std::clamp(v, kParams[i].min, kParams[i].max) : 0.0;
  }
  return out;
}

Result<void> validate(const SynthesisParams& params) {
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const double v = params.value[i];
    if (!std::isfinite(v) || v < kParams[i].min || v > kParams[i].max)
      return make_error(ErrorCode::invalid_argument,
                        "parameter " + std::string(kParams[i].name) + " = " + std::to_string(v) + " outside [" +
                            std::to_string(kParams[i].min) + ", " + std::to_string(kParams[i].max) + "]");
  }
  return {};
}

double rmse(const SynthesisParams& a, const SynthesisParams& b) noexcept {
  double sum = 0.0;
  for (std::size_t i = 0; i < kPaperParamCount; ++i) {
    const double d = a.value[i] - b.value[i];
    sum += d * d;
  }
  return std::sqrt(sum / kPaperParamCount);
}

double lid_rmse(const SynthesisParams& a, const SynthesisParams& b) noexcept {
  const double r = a[Param::lid_r] - b[Param::lid_r], l = a[Param::lid_l] - b[Param::lid_l];
  return std::sqrt((r * r + l * l) / 2);
}

Mat3 facing_camera_rotation() noexcept {
  Mat3 r(1.0);
  r[1][1] = -1.0;
  r[2][2] = -1.0;
  return r;
}

HeadPose HeadPose::from_euler_deg(double yaw, double pitch, double roll, const Vec3& t) {
  const Mat3 head = rotation_y(deg_to_rad(yaw)) * rotation_x(deg_to_rad(pitch)) * rotation_z(deg_to_rad(roll));
  return HeadPose{RigidTransform{facing_camera_rotation() * head, t}};
}

void HeadPose::to_euler_deg(double& yaw, double& pitch, double& roll) const noexcept {
  // H = Ry(a) Rx(b) Rz(c). With (row, col) = h[col][row]:
  // H(1,2) = -sin b; H(0,2) = sin a cos b; H(2,2) = cos a cos b;
  // H(1,0) = cos b sin c; H(1,1) = cos b cos c.
  const Mat3 h = glm::transpose(facing_camera_rotation()) * head_to_camera.rotation;
  const double sb = std::clamp(-h[2][1], -1.0, 1.0);
  pitch = rad_to_deg(std::asin(sb));
  yaw = rad_to_deg(std::atan2(h[2][0], h[2][2]));
  roll = rad_to_deg(std::atan2(h[0][1], h[1][1]));
}

Result<void> validate(const HeadPose& pose) {
  if (!is_rotation(pose.head_to_camera.rotation))
    return make_error(ErrorCode::invalid_argument, "head pose: rotation is not a proper rotation");
  if (!is_finite(pose.head_to_camera.translation))
    return make_error(ErrorCode::invalid_argument, "head pose: translation is not finite");
  if (!(pose.head_to_camera.translation.z > 0.0))
    return make_error(ErrorCode::invalid_argument, "head pose: head is not in front of the camera");
  return {};
}

}  // namespace mbasic
