#pragma once
// Smooth, realistic feature point tracks for protocol tests and benchmarks: a talking,
// blinking, smiling head that turns, projected by a 640x480 camera with f = 800 px, with
// Gaussian measurement jitter; deterministic for a given seed. The protocol bench's stand-in
// stream (older than the forward model, FaceModel, and kept so its figures stay comparable);
// the synthetic camera gives streams from the forward model itself.

#include <cstdint>
#include <vector>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/params.hpp"

namespace mbasic::testing {

struct TrackSettings {
  double seconds = 60.0;
  double fps = 30.0;
  double jitter_px = 0.3;  // sigma of the per-coordinate Gaussian measurement noise
  std::uint32_t seed = 1;
  bool with_chin = true;
};

struct TrackFrame {
  FeaturePointSet points;  // with jitter
  FeaturePointSet truth;   // without
  HeadPose pose;
  std::uint32_t timestamp_90k = 0;
};

// The neutral 3D positions (head frame, mm) of the 23 points of this stand-in face.
const std::array<Vec3, kFeaturePointCount>& stand_in_face_points() noexcept;

std::vector<TrackFrame> make_face_tracks(const TrackSettings& settings);

// Profile 1's lip contour for a frame of these tracks: places across the mouth from corner to
// corner, bulging toward the lip points, so they move with the mouth (for protocol tests;
// not the head model's contour).
void add_lip_contour(FeaturePointSet& points);
// The irises (the eyes' extension) between each eye's corners, glancing about with the frame's
// timestamp (t_s): a saccade every half second, a few pixels.
void add_irises(FeaturePointSet& points, double t_s = 0);
// The points a profile carries, made from a track's 23: the lip contour, the irises.
void add_extensions(FeaturePointSet& points, PointProfile profile, double t_s = 0);

}  // namespace mbasic::testing
