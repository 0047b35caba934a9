#pragma once
// The One Euro filter (Casiez, Roussel, Vogel, CHI 2012): a low-pass filter whose cutoff rises
// with speed, so a still face stops jittering and a fast one does not lag. Pure; the caller
// gives the timestamps.

#include <cstdint>
#include <optional>

#include "mbasic/common/feature_points.hpp"

namespace mbasic::encoder {

struct OneEuroSettings {
  double min_cutoff_hz = 1.5;  // cutoff at rest: lower = less jitter, more lag when slow
  double beta = 0.05;          // cutoff growth per pixel/second of speed: higher = less lag
  double derivative_cutoff_hz = 1.0;
};

// One scalar signal.
class OneEuroFilter {
 public:
  explicit OneEuroFilter(OneEuroSettings s = {}) : s_(s) {}
  // t in seconds, increasing; a first sample (or one after reset) passes through.
  double filter(double value, double t);
  void reset() { last_t_.reset(); }

 private:
  OneEuroSettings s_;
  std::optional<double> last_t_;
  double x_ = 0, dx_ = 0;
};

// Every point's x and y; a point that goes missing restarts its filter when it returns.
class PointSetFilter {
 public:
  explicit PointSetFilter(OneEuroSettings s = {});
  FeaturePointSet filter(const FeaturePointSet& points, double t);
  void reset();

 private:
  std::array<OneEuroFilter, 2 * kMaxPointCount> filters_;
};

}  // namespace mbasic::encoder
