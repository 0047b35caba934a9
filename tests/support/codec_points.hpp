#pragma once
// A face's 22 points in a 640x480 frame, moved right by `shift` px: their layout only, for tests
// of the codec and the session (the receive core, the playout), not of the reconstruction.
#include "mbasic/common/feature_points.hpp"

namespace mbasic::testing {

inline FeaturePointSet codec_points(float shift) {
  FeaturePointSet p;
  int k = 0;
  for (const auto& row : feature_point_table()) {
    p.set(row.id, Vec2(260.0f + 12.0f * (k % 10) + shift, 180.0f + 14.0f * (k / 10)), 1.0f);
    ++k;
  }
  return p;
}

}  // namespace mbasic::testing
