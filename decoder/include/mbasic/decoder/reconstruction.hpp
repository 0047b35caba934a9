#pragma once
// One received frame of feature points to what the renderer needs: the head pose (P3P + LM
// on the rigid points, pulled toward the previous pose) and the 20 parameters (the joint
// bounded least squares, with the previous frame's as the prior). Pure: no sockets, no GL.

#include <array>
#include <optional>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

struct Reconstruction {
  HeadPose pose;
  SynthesisParams params;
  double rms_reprojection_px = 0;
};

class ReconstructionPipeline {
 public:
  ReconstructionPipeline(const FaceModel& model, PinholeCamera camera) : model_(model), camera_(camera) {}
  // The speaker's neutral points as this analyzer sees them (the encoder's calibration):
  // where each one sits off the model's, fitted once and kept as a head-frame offset per
  // point, so a constant difference (this face's shape beyond the model's, or the
  // analyzer's own habit, such as an eye corner found a little inside the true one) is not
  // read as pose or expression. Needs every core point; on error nothing changes.
  Result<void> calibrate(const FeaturePointSet& neutral);
  bool calibrated() const noexcept { return calibrated_; }
  // Errors (degenerate or missing rigid points) leave the last reconstruction unchanged.
  Result<Reconstruction> update(const FeaturePointSet& points);
  const std::optional<Reconstruction>& last() const noexcept { return last_; }
  void reset() noexcept { last_.reset(); }

 private:
  const FaceModel& model_;
  PinholeCamera camera_;
  std::optional<Reconstruction> last_;
  bool calibrated_ = false;
  std::array<Vec3, kFeaturePointCount> offset_{};  // head frame, mm (zero until calibrated)
};

}  // namespace mbasic::decoder
