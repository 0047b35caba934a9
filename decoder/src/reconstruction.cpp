#include "mbasic/decoder/reconstruction.hpp"

#include "mbasic/decoder/muscles.hpp"
#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {

Result<Reconstruction> ReconstructionPipeline::update(const FeaturePointSet& points) {
  std::optional<HeadPose> previous;
  if (last_) previous = last_->pose;
  RefineOptions ro;
  ro.previous_weight = previous ? 0.02 : 0.0;  // continuity, not inertia
  auto pose = solve_pose_refined(camera_, points, model_.neutral_feature_points(), previous, ro);
  if (!pose) return pose.error();
  auto joint = invert_joint(model_, camera_, pose->pose, points, last_ ? last_->params : SynthesisParams{});
  if (!joint) return joint.error();
  last_ = Reconstruction{joint->pose, joint->params, joint->rms_reprojection_px};
  return *last_;
}

}  // namespace mbasic::decoder
