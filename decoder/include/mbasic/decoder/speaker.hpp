#pragma once
// Adapting the generic head to one speaker (the paper leaves it to future work): from the
// speaker's neutral feature points and the camera, four regional measures (eye spacing,
// brow height, nose length, mouth width) are fitted so the neutral projection matches, and
// the mesh and its annotation are warped by them and imported again.

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

struct SpeakerShape {
  double eye_spacing = 1.0;     // scale of X around the eyes
  double brow_height_mm = 0.0;  // the brows moved up (+) or down
  double nose_length = 1.0;     // scale of the eye-to-nostril height; the lower face follows
  double mouth_width = 1.0;     // scale of X around the mouth
};
Result<void> validate(const SpeakerShape& shape);  // scales in [0.7, 1.4], brows within 15 mm

// The warp itself, on any head-frame point (the eye line at y = 0).
Vec3 warp_point(const SpeakerShape& shape, const HeadAnnotation& generic, const Vec3& p);

// The generic head warped and imported again.
Result<HeadModel> adapt_head_model(const HeadModel& generic, const SpeakerShape& shape);

// Fits the shape to the speaker's neutral points (all 22 needed): Gauss-Newton on the
// shape and the pose together, on the reprojection of the warped neutral points, with a
// weak pull toward the generic shape (from one image, overall size trades against distance
// and nose length against pitch, so the shape is found up to those trades; the projection
// is what matches).
Result<SpeakerShape> fit_speaker_shape(const FaceModel& generic, const PinholeCamera& camera,
                                       const FeaturePointSet& neutral_image);

}  // namespace mbasic::decoder
