#pragma once
// The head reader: the 3D head pose from the 2D feature points (the paper's section 3.2.1),
// two ways.
//  - solve_pose_paper(): the paper's method, faithfully: the perspective three-point problem
//    on B (left outer brow end), N (between the nostrils) and M (between the outer brow
//    ends) with the model's distances, all real solutions, the choice by the image lengths
//    AM against BM, and the same on the eye corners (D, N, M_CD against C); the average.
//  - solve_pose_refined(): Lambda Twist P3P starts on several triples of rigid points, the best by
//    reprojection error (and the previous pose, when given, as one more start), then
//    Levenberg-Marquardt on the reprojection error of all rigid points (eye corners, inner
//    brows, nostrils); or, given how expressions move the points, a fit weighted by it.
// Both refuse degenerate input with a status, never a NaN pose.

#include <array>
#include <optional>
#include <span>
#include <vector>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/geometry.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

using ModelPoints = std::array<Vec3, kFeaturePointCount>;  // head frame, mm

// All real solutions of the perspective three-point problem (Grunert's quartic, as
// restated by Haralick et al. 1994): world points and unit bearing vectors in the camera
// frame; each solution is the head-to-camera transform. Empty for degenerate input.
std::vector<RigidTransform> solve_p3p(const std::array<Vec3, 3>& world, const std::array<Vec3, 3>& bearings);

// The same problem, the same solutions, by Lambda Twist (Persson and Nordberg, ECCV 2018):
// a cubic for a degenerate member of the pencil of two conics through the solutions, whose
// plane pair cuts each solution out with a quadratic; the pose in closed form from the two
// triangles. No quartic, no SVD: the fast path, tested against solve_p3p.
std::vector<RigidTransform> solve_p3p_lambda_twist(const std::array<Vec3, 3>& world,
                                                   const std::array<Vec3, 3>& bearings);

// The rigid transform that best maps `from` onto `to` (least squares, Kabsch); needs three
// or more non-collinear points.
std::optional<RigidTransform> fit_rigid_transform(const std::vector<Vec3>& from, const std::vector<Vec3>& to);

struct PoseResult {
  HeadPose pose;
  double rms_reprojection_px = 0;  // over the points the solver used
  int candidates = 0;              // P3P solutions considered
};

Result<PoseResult> solve_pose_paper(const PinholeCamera& camera, const FeaturePointSet& image,
                                    const ModelPoints& model);

// The points the refined solver uses.
inline constexpr std::array<FeaturePointId, 8> kRigidPoints = {
    FeaturePointId::eye_r_outer,  FeaturePointId::eye_l_outer, FeaturePointId::eye_r_inner,
    FeaturePointId::eye_l_inner,  FeaturePointId::nostril_r,   FeaturePointId::nostril_l,
    FeaturePointId::brow_r_inner, FeaturePointId::brow_l_inner};

// How expressions move the feature points: for each point, its head-frame displacement (mm)
// under one typical contraction of each of the 22 parameters, taken as independent and zero
// mean. "Rigid" is relative: a corrugator moves the inner brow 5 mm, a levator the nostril
// 3, while the eye corners stay within 1. expression_motion() (muscles.hpp) computes it from
// the face model.
struct PointMotion {
  std::array<std::array<Vec3, kParamCount>, kFeaturePointCount> mm{};
};

struct RefineOptions {
  int max_iterations = 15;
  double previous_weight = 0.0;  // > 0: a pull toward the previous pose (temporal continuity)
  // When given (not owned), the fit weights the residuals by pixel noise plus the
  // expression motion seen from the best start (generalised least squares): the pose is
  // taken mostly from the directions expressions do not move.
  const PointMotion* expression = nullptr;
  bool all_points = false;   // with expression: the fit uses every valid point, not only the rigid ones
  double pixel_sigma = 0.5;  // the analyzer's point noise, px
};

Result<PoseResult> solve_pose_refined(const PinholeCamera& camera, const FeaturePointSet& image,
                                      const ModelPoints& model, const std::optional<HeadPose>& previous = std::nullopt,
                                      const RefineOptions& options = {});

// Checks shared by both solvers: finite points inside twice the image, the needed points
// valid, no coincident or collinear triple among them.
Result<void> check_pose_input(const PinholeCamera& camera, const FeaturePointSet& image,
                              std::span<const FeaturePointId> needed);

}  // namespace mbasic::decoder
