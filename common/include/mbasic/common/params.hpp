#pragma once
// The synthesis parameters: 19 facial muscle contractions plus the jaw rotation (the paper's
// PFES input), and the 6-DoF head pose. Both sides of the codec speak these.

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include "mbasic/common/geometry.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic {

// Order is fixed (it is a wire order for a later profile): eight paired muscles, right then
// left, as numbered in the paper; then the three sphincters; then the jaw.
enum class Param : std::uint8_t {
  frontalis_r = 0,
  frontalis_l,
  corrugator_r,
  corrugator_l,
  levator_labii_alaeque_nasi_r,
  levator_labii_alaeque_nasi_l,
  levator_labii_superioris_r,
  levator_labii_superioris_l,
  zygomaticus_major_r,
  zygomaticus_major_l,
  buccinator_r,
  buccinator_l,
  depressor_labii_inferioris_r,
  depressor_labii_inferioris_l,
  depressor_anguli_oris_r,
  depressor_anguli_oris_l,
  orbicularis_oculi_r,
  orbicularis_oculi_l,
  orbicularis_oris,
  jaw,
  // The upper lids, apart from orbicularis oculi (which narrows the eye with the skin about it,
  // in a smile or a squint): a blink closes the lid and nothing else.
  lid_r,
  lid_l,
};

inline constexpr std::size_t kMuscleCount = 19;
inline constexpr std::size_t kParamCount = 22;
// The paper's 19 muscles and the jaw: what rmse() compares, so its figures stay the paper's.
inline constexpr std::size_t kPaperParamCount = 20;

enum class MuscleKind : std::uint8_t { linear, sphincter, jaw, lid };

struct ParamInfo {
  Param id;
  std::string_view name;
  MuscleKind kind;
  std::string_view description;
  double min;  // every parameter is normalised: 0 = relaxed, 1 = full contraction / opening
  double max;
};

const std::array<ParamInfo, kParamCount>& param_table() noexcept;
const ParamInfo& info(Param p) noexcept;
std::optional<Param> param_from_name(std::string_view name) noexcept;
constexpr std::size_t index(Param p) noexcept { return static_cast<std::size_t>(p); }

// The 22 values. Contractions are in [0, 1] (1 = the muscle's full pull as the head model's
// annotation defines it); the jaw is in [0, 1] of the model's maximum opening angle; a lid in
// [0, 1] of its way from rest to shut.
struct SynthesisParams {
  std::array<double, kParamCount> value{};

  double& operator[](Param p) noexcept { return value[index(p)]; }
  double operator[](Param p) const noexcept { return value[index(p)]; }

  static SynthesisParams neutral() noexcept { return {}; }
  // Every value clamped into its range; non-finite values become 0.
  SynthesisParams clamped() const noexcept;
};

// Data from outside: every value finite and inside its range.
Result<void> validate(const SynthesisParams& params);
// Root mean square difference over the paper's 20 parameters (the evaluation metric).
double rmse(const SynthesisParams& a, const SynthesisParams& b) noexcept;
// Root mean square difference over the two lids.
double lid_rmse(const SynthesisParams& a, const SynthesisParams& b) noexcept;

// The head pose: the rigid transform from the head frame to the camera frame,
// p_camera = rotation * p_head + translation (mm). See docs/conventions.md.
struct HeadPose {
  RigidTransform head_to_camera;

  // The pose from angles relative to facing the camera (degrees) and a translation (mm).
  // yaw about head Y (positive: the subject turns to their left), then pitch about head X
  // (positive: chin down), then roll about head Z; R = R_facing * Ry(yaw) Rx(pitch) Rz(roll).
  static HeadPose from_euler_deg(double yaw, double pitch, double roll, const Vec3& translation);
  // Inverse of from_euler_deg (exact away from pitch = +-90 degrees).
  void to_euler_deg(double& yaw, double& pitch, double& roll) const noexcept;
};

// The rotation of a head that faces the camera: head X -> camera x, Y -> -y, Z -> -z.
Mat3 facing_camera_rotation() noexcept;

// Data from outside: rotation orthonormal with det +1 (tolerance 1e-6), translation finite,
// head in front of the camera (z > 0).
Result<void> validate(const HeadPose& pose);

}  // namespace mbasic
