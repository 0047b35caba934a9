#pragma once
// Smooth, realistic feature point tracks for protocol tests and benchmarks: a talking,
// blinking, smiling head that turns, projected by a 640x480 camera with f = 800 px, with
// Gaussian measurement jitter. It stands in for the synthesizer's forward model, which is
// not in the tree yet; it is deterministic for a given seed.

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

}  // namespace mbasic::testing
