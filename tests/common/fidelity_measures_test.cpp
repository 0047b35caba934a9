#include "fidelity.hpp"

#include <cmath>

#include <gtest/gtest.h>

namespace mbasic::testing {
namespace {

TrackedFace face_with_mouth(double opening) {
  TrackedFace f;
  for (std::size_t k = 0; k < kCorePointCount; ++k)
    f.points.set(static_cast<FeaturePointId>(k), Vec2(100.0 + 3 * k, 100.0 + 2 * k));
  f.points.set(FeaturePointId::eye_r_outer, Vec2(60, 100));
  f.points.set(FeaturePointId::eye_l_outer, Vec2(160, 100));  // eye distance 100 px
  f.mesh.assign(468, cv::Point3f(0, 0, 0));
  f.mesh[13] = cv::Point3f(110, 200, 0);
  f.mesh[14] = cv::Point3f(110, static_cast<float>(200 + 100 * opening), 0);
  return f;
}

// The display repeating the camera exactly: no error, correlation 1, no lag; the display one
// frame behind: the lag is found; a display 2 px off everywhere: 0.02 eye distances.
TEST(FidelityMeasures, ErrorCorrelationAndLagMeanWhatTheBenchSays) {
  FidelitySeries same, late, off;
  std::vector<double> signal;
  for (int i = 0; i < 60; ++i) signal.push_back(0.1 + 0.1 * std::sin(i * 0.4));
  for (int i = 0; i < 60; ++i) {
    const TrackedFace cam = face_with_mouth(signal[static_cast<std::size_t>(i)]);
    same.add(cam, cam);
    late.add(cam, face_with_mouth(signal[static_cast<std::size_t>(std::max(0, i - 1))]));
    TrackedFace shifted = cam;
    for (auto& p : shifted.points.position) p.x += 2.0;
    for (auto& m : shifted.mesh) m.x += 2.0f;
    off.add(cam, shifted);
  }
  const auto s = same.summary(), l = late.summary(), o = off.summary();
  EXPECT_EQ(s["reenactment_error_median"].get<double>(), 0.0);
  EXPECT_NEAR(s["mouth_opening_correlation"].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(s["mouth_lag_frames"].get<int>(), 0);
  EXPECT_EQ(l["mouth_lag_frames"].get<int>(), 1);
  EXPECT_NEAR(o["reenactment_error_median"].get<double>(), 0.02, 1e-9);
  EXPECT_NEAR(o["reenactment_error_468_median"].get<double>(), 0.02, 1e-6);
  EXPECT_NEAR(mouth_opening(face_with_mouth(0.25)), 0.25, 1e-6);
  EXPECT_TRUE(std::isnan(pearson({1, 1, 1}, {1, 2, 3}))) << "a still signal has no correlation";
}

}  // namespace
}  // namespace mbasic::testing
