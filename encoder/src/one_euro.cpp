#include "mbasic/encoder/one_euro.hpp"

#include <cmath>

namespace mbasic::encoder {
namespace {

// The smoothing factor of a first-order low-pass at cutoff fc for a step dt.
double alpha(double cutoff_hz, double dt) {
  const double tau = 1.0 / (2.0 * M_PI * cutoff_hz);
  return 1.0 / (1.0 + tau / dt);
}

}  // namespace

double OneEuroFilter::filter(double value, double t) {
  if (!last_t_ || t <= *last_t_) {
    // First sample, or time did not advance (a repeated frame): nothing to smooth against.
    if (!last_t_) dx_ = 0;
    if (!last_t_ || t < *last_t_) x_ = value;
    last_t_ = t;
    return x_;
  }
  const double dt = t - *last_t_;
  last_t_ = t;
  const double raw_dx = (value - x_) / dt;
  dx_ += alpha(s_.derivative_cutoff_hz, dt) * (raw_dx - dx_);
  const double cutoff = s_.min_cutoff_hz + s_.beta * std::abs(dx_);
  x_ += alpha(cutoff, dt) * (value - x_);
  return x_;
}

PointSetFilter::PointSetFilter(OneEuroSettings s) {
  for (auto& f : filters_) f = OneEuroFilter(s);
}

FeaturePointSet PointSetFilter::filter(const FeaturePointSet& points, double t) {
  FeaturePointSet out = points;
  for (std::size_t i = 0; i < kMaxPointCount; ++i) {
    const auto id = static_cast<FeaturePointId>(i);
    if (!points.valid(id)) {
      filters_[2 * i].reset();
      filters_[2 * i + 1].reset();
      continue;
    }
    out.position[i] =
        Vec2(filters_[2 * i].filter(points.position[i].x, t), filters_[2 * i + 1].filter(points.position[i].y, t));
  }
  return out;
}

void PointSetFilter::reset() {
  for (auto& f : filters_) f.reset();
}

}  // namespace mbasic::encoder
