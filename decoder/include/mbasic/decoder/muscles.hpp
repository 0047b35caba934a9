#pragma once
// Muscle contractions and jaw rotation from the 2D feature points (the paper's section
// 3.2.2, equations 3.10-3.12), two ways.
//  - invert_paper(): the paper's way: each point's 3D position in the front view by the
//    linear decomposition along A'B' and M'N' (the paper says itself this ignores
//    perspective), its translation from the neutral point, and per point
//    contraction = |translation| / w, with the two-muscle split for the mouth corners and
//    the paper's table of which points drive which muscles; the jaw from the chin's
//    distance to MN (from the lower lip when the chin is missing).
//  - invert_joint(): all 22 parameters at once, as bounded least squares on the forward
//    model: the reprojection error of every valid point through the posed, deformed model,
//    contractions kept in [0, 1], and a small pull toward a prior (the previous frame), so
//    points that several muscles move are explained together.

#include <optional>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {

Result<SynthesisParams> invert_paper(const FaceModel& model, const FeaturePointSet& image);

struct JointOptions {
  int max_iterations = 30;
  double prior_weight = 0.05;  // px^2 per unit^2 of parameter: the pull toward the prior
  double rest_l1 = 0.0;        // px^2 per unit of each muscle's contraction: the pull toward rest (sparse)
  // Refine the head pose together with the parameters (26 unknowns): the solvers' rigid
  // points are not quite rigid under expressions, so a pose from them alone is biased.
  bool refine_pose = true;
  // With refine_pose: px of residual per degree the rotation moves from the given pose (0:
  // free). The given pose stands on the rigid points; free, the rest prior's cost makes the
  // fit explain a brow raise or an open jaw by pitch.
  double pose_prior = 0.0;
};

struct JointResult {
  HeadPose pose;  // the refined pose (the given one when refine_pose is false)
  SynthesisParams params;
  double rms_reprojection_px = 0;
  int iterations = 0;
};

Result<JointResult> invert_joint(const FaceModel& model, const PinholeCamera& camera, const HeadPose& pose,
                                 const FeaturePointSet& image, const SynthesisParams& prior = {},
                                 const JointOptions& options = {});

// How expressions move the feature points, for RefineOptions::expression: the forward
// model's Jacobian at neutral times a typical (root mean square) parameter value.
PointMotion expression_motion(const FaceModel& model, double rms = 0.35);

}  // namespace mbasic::decoder
