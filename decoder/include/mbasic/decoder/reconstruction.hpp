#pragma once
// One received frame of feature points to what the renderer needs: the head pose (P3P + LM
// on the rigid points, pulled toward the previous pose) and the 22 parameters (the joint
// bounded least squares, with the previous frame's as the prior). Pure: no sockets, no GL.

#include <array>
#include <optional>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/gaze.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/decoder/neutral.hpp"

namespace mbasic::decoder {

struct Reconstruction {
  HeadPose pose;
  SynthesisParams params;
  double rms_reprojection_px = 0;
  // Where the eyes look, from the irises (the eyes' extension), relative to where they looked
  // in the neutral frame, clamped to a human eye's range; none without irises.
  std::optional<Gaze> gaze;
};

// The gaze a frame's irises give: each seen iris read on its eyeball (gaze_from_iris; the
// eyeball's centre moved with its corners' offsets), the two averaged (the eyes turn together).
// Not clamped, not relative to anything; none without an iris.
std::optional<Gaze> gaze_from_irises(const FaceModel& model, const PinholeCamera& camera, const HeadPose& pose,
                                     const FeaturePointSet& points, const std::array<Vec3, kShapePointCount>& offset);

// What the reconstruction keeps across frames: each frame's parameters start from, and are
// pulled toward, a prediction from the frames before (the last solution, plus a share of its
// last change), and every muscle is pulled toward rest (most muscles rest most of the time).
// A gap longer than max_gap_s (lost frames, a key frame after an outage) or time running
// backward starts the state again from the neutral face.
struct TemporalOptions {
  double prior_weight = 0.05;  // px^2 per unit^2: the pull toward the prediction (JointOptions::prior_weight)
  double rest_l1 = 4.0;        // px^2 per unit of contraction (JointOptions::rest_l1); mbasic-bench synth, temporal
  double velocity_keep = 0.0;  // the share of the last frame's change carried into the prediction
  double max_gap_s = 0.25;     // about 7 frames at 30 fps
  NeutralOptions neutral;      // the neutral from the frames so far (neutral.hpp); off by default
  // px of residual per degree the joint fit turns the head from the rigid points' pose
  // (JointOptions::pose_prior; 0: free). Free, the rest prior's cost made the fit read brow
  // raises and mouth motion as pitch (the pair with true points, expressions: 4.0 -> 2.6 deg;
  // docs/benchmarks/fidelity.md, pair.md).
  double pose_prior = 16.0;
};

class ReconstructionPipeline {
 public:
  ReconstructionPipeline(const FaceModel& model, PinholeCamera camera, TemporalOptions temporal = {})
      : model_(model), camera_(camera), temporal_(temporal), neutral_(model, temporal.neutral) {}
  // The speaker's neutral points as this analyzer sees them (the encoder's calibration):
  // where each one sits off the model's, fitted once and kept as a head-frame offset per
  // point, so a constant difference (this face's shape beyond the model's, or the
  // analyzer's own habit, such as an eye corner found a little inside the true one) is not
  // read as pose or expression. Needs every core point (the lip contour's places are offset
  // too where the neutral face has them); on error nothing changes.
  Result<void> calibrate(const FeaturePointSet& neutral);
  bool calibrated() const noexcept { return calibrated_; }
  // Errors (degenerate or missing rigid points) leave the last reconstruction unchanged.
  // time_s: the frame's capture time (seconds, any origin); without it frames are taken as
  // consecutive and the prediction carries no velocity.
  Result<Reconstruction> update(const FeaturePointSet& points, std::optional<double> time_s = std::nullopt);
  const std::optional<Reconstruction>& last() const noexcept { return last_; }
  void reset() noexcept {
    last_.reset();
    last_gaze_.reset();
    last_time_s_.reset();
    change_ = {};
  }

 private:
  const FaceModel& model_;
  PinholeCamera camera_;
  TemporalOptions temporal_;
  std::optional<Reconstruction> last_;
  std::optional<double> last_time_s_;
  SynthesisParams change_;  // the last frame's change of each parameter, per second (may be negative)
  NeutralEstimator neutral_;
  bool calibrated_ = false;
  std::array<Vec3, kShapePointCount> offset_{};  // head frame, mm (zero until calibrated); lip contour too
  Gaze neutral_gaze_{};                          // the neutral frame's, where it had irises
  std::optional<Gaze> last_gaze_;                // shown on the frame before
  static constexpr double kGazeHoldLid = 0.5;    // the lids' mean past which the gaze holds
};

}  // namespace mbasic::decoder
