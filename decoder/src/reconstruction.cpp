#include "mbasic/decoder/reconstruction.hpp"

#include <optional>

#include "mbasic/decoder/muscles.hpp"
#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {

namespace {
// The offset that makes `seen` the posed model point's image: the residual taken back into the
// head frame in the plane facing the camera, at the point's depth. Empty behind the camera.
std::optional<Vec3> offset_to(const PinholeCamera& camera, const HeadPose& pose, const Vec3& model_point,
                              const Vec2& seen) {
  const Vec3 x = pose.head_to_camera.apply(model_point);
  const auto at = camera.project(x);
  if (!at || x.z <= 0) return std::nullopt;
  const Vec2 r = seen - *at;
  const Vec3 d_camera(r.x * x.z / camera.fx(), r.y * x.z / camera.fy(), 0.0);
  return glm::transpose(pose.head_to_camera.rotation) * d_camera;
}
}  // namespace

std::optional<Gaze> gaze_from_irises(const FaceModel& model, const PinholeCamera& camera, const HeadPose& pose,
                                     const FeaturePointSet& points, const std::array<Vec3, kShapePointCount>& offset) {
  using P = FeaturePointId;
  constexpr P kIris[2] = {P::iris_r, P::iris_l};
  constexpr P kCorners[2][2] = {{P::eye_r_outer, P::eye_r_inner}, {P::eye_l_outer, P::eye_l_inner}};
  const auto& eyes = model.head().annotation.eyes;
  double yaw = 0, pitch = 0;
  int n = 0;
  for (int e = 0; e < 2; ++e) {
    if (!points.valid(kIris[e])) continue;
    const Vec3 moved = 0.5 * (offset[index(kCorners[e][0])] + offset[index(kCorners[e][1])]);
    const Vec3 centre = pose.head_to_camera.apply(eyes[e].centre + moved);
    const auto g = gaze_from_iris(camera, pose.head_to_camera.rotation, centre, eyes[e].radius_mm, points.at(kIris[e]));
    if (!g) continue;
    yaw += g->yaw_deg, pitch += g->pitch_deg, ++n;
  }
  if (!n) return std::nullopt;
  return Gaze{yaw / n, pitch / n};
}

Result<void> ReconstructionPipeline::calibrate(const FeaturePointSet& neutral) {
  if (!neutral.core_complete())
    return make_error(ErrorCode::invalid_argument, "calibration: the neutral face lacks some of the 22 points");
  auto pose = solve_pose_refined(camera_, neutral, model_.neutral_feature_points());
  const auto& model = model_.neutral_all_points();
  if (!pose) return pose.error();
  // The neutral face is neutral: the residual of the posed neutral model, taken back into the
  // head frame. (From one image a habit's rigid part cannot be told from the pose; it stays
  // in the pose, as it would.)
  std::array<Vec3, kShapePointCount> offset{};
  for (std::size_t k = 0; k < kShapePointCount; ++k) {
    const auto id = static_cast<FeaturePointId>(k);
    if (!neutral.valid(id)) continue;
    const auto o = offset_to(camera_, pose->pose, model[k], neutral.at(id));
    if (!o) return make_error(ErrorCode::degenerate, "calibration: a neutral point projects behind the camera");
    offset[k] = *o;
  }
  offset_ = offset;
  neutral_gaze_ = gaze_from_irises(model_, camera_, pose->pose, neutral, offset).value_or(Gaze{});
  neutral_.reset(offset);
  calibrated_ = true;
  last_.reset();
  return {};
}

Result<Reconstruction> ReconstructionPipeline::update(const FeaturePointSet& points, std::optional<double> time_s) {
  // A long gap, or time running backward: what came before says nothing about this frame.
  double dt = 0;
  if (time_s && last_time_s_) {
    dt = *time_s - *last_time_s_;
    if (dt <= 0 || dt > temporal_.max_gap_s) reset();
  }
  std::optional<HeadPose> previous;
  if (last_) previous = last_->pose;
  RefineOptions ro;
  ro.previous_weight = previous ? 0.02 : 0.0;  // continuity, not inertia
  // The pose from the model's points where this analyzer finds them on this face.
  ModelPoints model = model_.neutral_feature_points();
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) model[k] += offset_[k];
  auto pose = solve_pose_refined(camera_, points, model, previous, ro);
  if (!pose) return pose.error();
  // The speaker's neutral from the frames so far (off unless TemporalOptions::neutral asks).
  if (calibrated_ && neutral_.enabled()) {
    std::array<std::optional<Vec3>, kShapePointCount> candidates{};
    for (std::size_t k = 0; k < kShapePointCount; ++k) {
      const auto id = static_cast<FeaturePointId>(k);
      if (points.valid(id))
        candidates[k] = offset_to(camera_, pose->pose, model_.neutral_all_points()[k], points.at(id));
    }
    if (neutral_.add(candidates)) offset_ = neutral_.offsets();
  }
  // The parameters from the points moved back by the offsets (as seen from this pose), so
  // the forward model explains only what changed since the neutral face.
  FeaturePointSet observed = points;
  if (calibrated_) {
    for (std::size_t k = 0; k < kShapePointCount; ++k) {
      const auto id = static_cast<FeaturePointId>(k);
      if (!points.valid(id)) continue;
      const Vec3 neutral = model_.neutral_all_points()[k];
      const auto with = camera_.project(pose->pose.head_to_camera.apply(neutral + offset_[k]));
      const auto without = camera_.project(pose->pose.head_to_camera.apply(neutral));
      if (!with || !without) continue;
      observed.position[k] = points.position[k] - (*with - *without);
    }
  }
  // The prediction: the last solution and a share of its last change.
  SynthesisParams predicted;
  if (last_) {
    predicted = last_->params;
    if (dt > 0 && temporal_.velocity_keep > 0)
      for (std::size_t m = 0; m < kParamCount; ++m)
        predicted.value[m] += temporal_.velocity_keep * change_.value[m] * dt;
    predicted = predicted.clamped();
  }
  JointOptions jo;
  jo.prior_weight = temporal_.prior_weight;
  jo.rest_l1 = temporal_.rest_l1;
  jo.pose_prior = temporal_.pose_prior;
  auto joint = invert_joint(model_, camera_, pose->pose, observed, predicted, jo);
  if (!joint) return joint.error();
  if (last_ && dt > 0)
    for (std::size_t m = 0; m < kParamCount; ++m)
      change_.value[m] = (joint->params.value[m] - last_->params.value[m]) / dt;
  else change_ = {};
  last_ = Reconstruction{joint->pose, joint->params, joint->rms_reprojection_px, std::nullopt};
  if (const auto g = gaze_from_irises(model_, camera_, joint->pose, points, offset_)) {
    Gaze now = clamped(Gaze{g->yaw_deg - neutral_gaze_.yaw_deg, g->pitch_deg - neutral_gaze_.pitch_deg});
    // A closing lid hides the iris, and the eye model's iris wanders then: the eyes stay where
    // they looked. (Halving each frame's change as well, against the eye model's jitter: cap12's
    // false blinks 6 -> 3, franck 2400-4799's 8 -> 9 of 39, the synthetic gaze's RMSE with true
    // points 0.1 -> 2.4 deg: not kept.)
    const double lids = 0.5 * (joint->params[Param::lid_r] + joint->params[Param::lid_l]);
    if (last_gaze_ && lids > kGazeHoldLid) now = *last_gaze_;
    last_->gaze = now;
    last_gaze_ = now;
  }
  if (time_s) last_time_s_ = time_s;
  return *last_;
}

}  // namespace mbasic::decoder
