#include "mbasic/decoder/neutral.hpp"

#include <algorithm>
#include <cmath>

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {

namespace {
// The contraction the axis motions are measured at: about a muscle's root mean square in
// speech (expression_motion's default).
constexpr double kTypicalContraction = 0.35;
}  // namespace

Result<void> validate(const NeutralOptions& o) {
  if (!(o.percentile >= 0 && o.percentile <= 0.5))
    return make_error(ErrorCode::invalid_argument, "neutral: the percentile must be in [0, 0.5]");
  if (o.window < 1 || o.min_frames > o.window || o.refresh < 1)
    return make_error(ErrorCode::invalid_argument, "neutral: need 1 <= refresh, min_frames <= window");
  if (!(o.one_way_share >= 0 && o.one_way_share < 1))
    return make_error(ErrorCode::invalid_argument, "neutral: the one-way share must be in [0, 1)");
  return {};
}

AxisMotion axis_motion(const std::array<double, kParamCount>& along, double one_way_share) {
  double up = 0, down = 0;
  for (const double d : along) (d > 0 ? up : down) += std::abs(d);
  if (up + down == 0) return AxisMotion::none;
  if (down <= one_way_share * up) return AxisMotion::up_only;
  if (up <= one_way_share * down) return AxisMotion::down_only;
  return AxisMotion::both;
}

double neutral_value(std::vector<double>& values, AxisMotion motion, double percentile) {
  double q = 0.5;
  if (motion == AxisMotion::up_only) q = percentile;
  if (motion == AxisMotion::down_only) q = 1.0 - percentile;
  const auto k = static_cast<std::size_t>(std::lround(q * static_cast<double>(values.size() - 1)));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

NeutralEstimator::NeutralEstimator(const FaceModel& model, NeutralOptions options) : options_(options) {
  const auto& rest = model.neutral_all_points();
  std::array<std::array<std::array<double, kParamCount>, 3>, kShapePointCount> along{};
  for (std::size_t m = 0; m < kParamCount; ++m) {
    SynthesisParams p;
    p.value[m] = kTypicalContraction;
    const auto moved = model.all_points(p);
    for (std::size_t k = 0; k < kShapePointCount; ++k)
      for (int a = 0; a < 3; ++a) along[k][static_cast<std::size_t>(a)][m] = moved[k][a] - rest[k][a];
  }
  for (std::size_t k = 0; k < kShapePointCount; ++k)
    for (std::size_t a = 0; a < 3; ++a) motion_[k][a] = axis_motion(along[k][a], options_.one_way_share);
  adapts_.fill(true);
  for (const auto id : kRigidPoints) adapts_[static_cast<std::size_t>(id)] = false;
}

void NeutralEstimator::reset(const std::array<Vec3, kShapePointCount>& calibrated) {
  calibrated_ = calibrated;
  offsets_ = calibrated;
  for (auto& h : history_) h.clear();
  since_refresh_ = 0;
}

bool NeutralEstimator::add(const std::array<std::optional<Vec3>, kShapePointCount>& candidates) {
  if (!enabled()) return false;
  for (std::size_t k = 0; k < kShapePointCount; ++k) {
    if (!adapts_[k] || !candidates[k]) continue;
    auto& h = history_[k];
    h.push_back(*candidates[k]);
    if (h.size() > options_.window) h.pop_front();
  }
  if (++since_refresh_ < options_.refresh) return false;
  since_refresh_ = 0;
  bool changed = false;
  std::vector<double> values;
  for (std::size_t k = 0; k < kShapePointCount; ++k) {
    const auto& h = history_[k];
    if (!adapts_[k] || h.size() < options_.min_frames) continue;
    Vec3 v = calibrated_[k];
    for (int a = 0; a < 3; ++a) {
      values.clear();
      for (const auto& c : h) values.push_back(c[a]);
      v[a] = neutral_value(values, motion_[k][static_cast<std::size_t>(a)], options_.percentile);
    }
    changed = changed || v != offsets_[k];
    offsets_[k] = v;
  }
  return changed;
}

}  // namespace mbasic::decoder
