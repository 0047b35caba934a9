#pragma once
// The forward model: 22 synthesis parameters in (the paper's 20, two lids), a deformed head
// out. Waters' linear muscles with the paper's exponents (equations 3.10-3.12,
// ../shared/paper/NOTES.md), Waters' elliptical sphincters, the eyelids' rotation over the
// eyeballs (by the lid parameters, where the head has lids), and the jaw rotation. Everything that depends only on the
// neutral head (each muscle's vertices and weights) is computed once, so a frame costs a
// sparse update. The plain per-vertex formulae are kept as deform_reference(); tests hold
// the fast path to it.

#include <array>
#include <vector>

#include <glm/vec3.hpp>

#include "mbasic/common/head_model.hpp"
#include "mbasic/common/params.hpp"

namespace mbasic {

// Waters' factors for one skin point (neutral position p) and one linear muscle: the weight
// w = K * A * R (0 outside the zone), and the unit direction toward the attachment.
double linear_muscle_weight(const LinearMuscle& m, const Vec3& p) noexcept;
// A sphincter's weight at p (0 outside its ellipse).
double sphincter_weight(const SphincterMuscle& m, const Vec3& p) noexcept;

// The reference: evaluates every muscle on every skin vertex from the formulae.
void deform_reference(const HeadModel& head, const SynthesisParams& params, std::vector<glm::vec3>& out);

// d(point)/d(param) for the first N points and every parameter.
template <std::size_t N>
using PointJacobian = std::array<std::array<Vec3, kParamCount>, N>;

class FaceModel {
 public:
  explicit FaceModel(const HeadModel& head);

  // Deformed positions of every vertex into out (resized to the model's vertex count).
  // Parameters are clamped into [0, 1].
  void deform(const SynthesisParams& params, std::vector<glm::vec3>& out) const;

  // The 23 feature points (head frame, mm) for params, without deforming the whole mesh.
  std::array<Vec3, kFeaturePointCount> feature_points(const SynthesisParams& params) const;
  // The same, and d(point)/d(param) for every point and parameter (for the inversion).
  std::array<Vec3, kFeaturePointCount> feature_points(const SynthesisParams& params,
                                                      PointJacobian<kFeaturePointCount>& jacobian) const;
  // The same with the lip contour after them (ids 23..38).
  std::array<Vec3, kShapePointCount> all_points(const SynthesisParams& params) const;
  std::array<Vec3, kShapePointCount> all_points(const SynthesisParams& params,
                                                PointJacobian<kShapePointCount>& jacobian) const;

  const HeadModel& head() const noexcept { return head_; }
  const std::array<Vec3, kFeaturePointCount>& neutral_feature_points() const noexcept { return neutral_points_; }
  const std::array<Vec3, kShapePointCount>& neutral_all_points() const noexcept { return neutral_all_; }
  // How many (vertex, muscle) pairs the precomputation kept: the cost of one frame.
  std::size_t influence_count() const noexcept;

 private:
  // The first N points, and their Jacobian too when one is given.
  template <std::size_t N>
  void points_and_jacobian(const SynthesisParams& params, std::array<Vec3, N>& out, PointJacobian<N>* jacobian) const;
  struct Influence {
    std::uint32_t vertex;
    glm::vec3 displacement;  // at full contraction
  };
  struct PointVertex {  // one of a feature point's three triangle corners
    std::uint32_t vertex;
    double weight;  // barycentric
    Vec3 neutral;
    std::array<Vec3, kMuscleCount> displacement;  // at full contraction, per muscle
    double jaw;                                   // jaw weight
    double lid_angle;                             // the lid's rotation at full closure (HeadModel::lid_angle)
    std::uint8_t lid_eye;
  };
  const HeadModel& head_;
  std::array<std::vector<Influence>, kMuscleCount> influence_;
  std::vector<std::uint32_t> jaw_vertices_;
  std::vector<std::uint32_t> lid_vertices_;
  std::array<std::array<PointVertex, 3>, kShapePointCount> point_vertices_{};
  std::array<Vec3, kShapePointCount> neutral_all_{};
  std::array<Vec3, kFeaturePointCount> neutral_points_{};
};

// The expressions the paper's synthesizer makes by itself (docs/head-model.md lists them).
enum class Expression { neutral, smile, laugh, fear, sad, anger, disgust, surprise };
inline constexpr std::array<Expression, 8> kExpressions = {Expression::neutral, Expression::smile,   Expression::laugh,
                                                           Expression::fear,    Expression::sad,     Expression::anger,
                                                           Expression::disgust, Expression::surprise};
std::string_view to_string(Expression e) noexcept;
Result<Expression> expression_from_name(std::string_view name);
SynthesisParams expression_params(Expression e) noexcept;

}  // namespace mbasic
