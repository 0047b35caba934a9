#pragma once
// The speaker's neutral face from the frames received so far, not from the first alone.
//
// The calibration takes one frame as neutral, but a first frame may smile, part the lips or
// raise the brows; the muscles then cannot reach what lies beyond it (a contraction is never
// below zero), and the display's mouth stays open while the speaker's presses shut. Each
// frame gives, per point, the offset that would make it the neutral (its candidate); the
// estimate takes, per head axis, the candidates' median where the model's muscles move the
// point both ways along it, and a low (or high) percentile where they move it one way only:
// the end the muscles start from. Only the frames already received count; the rigid points
// keep the calibration's offsets (the pose stands on them, and moving them would feed back).
// Pure: no I/O.

#include <array>
#include <cstddef>
#include <deque>
#include <optional>
#include <vector>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

struct NeutralOptions {
  // The percentile taken along a one-way axis, in (0, 0.5]; 0 turns the estimate off (the
  // calibration's offsets stay).
  double percentile = 0.0;
  std::size_t min_frames = 50;  // candidates before the estimate replaces the calibration's
  std::size_t window = 1500;    // the newest candidates kept per point (a minute at 25 fps)
  std::size_t refresh = 10;     // frames between two estimates (the estimate moves slowly)
  // An axis is one-way when the muscles' motion against it is under this share of theirs along it.
  double one_way_share = 0.15;
};
Result<void> validate(const NeutralOptions& options);

// How the model's muscles move one point along one head axis.
enum class AxisMotion { both, up_only, down_only, none };

class NeutralEstimator {
 public:
  // The axis motions come from the model: each parameter at a typical contraction.
  NeutralEstimator(const FaceModel& model, NeutralOptions options);
  bool enabled() const noexcept { return options_.percentile > 0; }
  // A new calibration: the history starts again from its offsets.
  void reset(const std::array<Vec3, kShapePointCount>& calibrated);
  // One frame's candidates (head frame, mm; std::nullopt where the point was not seen).
  // Returns true when the estimate changed.
  bool add(const std::array<std::optional<Vec3>, kShapePointCount>& candidates);
  const std::array<Vec3, kShapePointCount>& offsets() const noexcept { return offsets_; }
  AxisMotion motion(std::size_t point, int axis) const { return motion_[point][static_cast<std::size_t>(axis)]; }
  bool adapts(std::size_t point) const noexcept { return adapts_[point]; }

 private:
  NeutralOptions options_;
  std::array<std::array<AxisMotion, 3>, kShapePointCount> motion_{};
  std::array<bool, kShapePointCount> adapts_{};
  std::array<std::deque<Vec3>, kShapePointCount> history_;
  std::array<Vec3, kShapePointCount> calibrated_{};
  std::array<Vec3, kShapePointCount> offsets_{};
  std::size_t since_refresh_ = 0;
};

// The motion of one axis from the muscles' displacements along it (mm, one a parameter).
AxisMotion axis_motion(const std::array<double, kParamCount>& along, double one_way_share);

// The value an axis' neutral takes from its candidates (not empty; reordered): the median
// for `both` and `none`, the `percentile` for `up_only`, 1 - `percentile` for `down_only`.
double neutral_value(std::vector<double>& values, AxisMotion motion, double percentile);

}  // namespace mbasic::decoder
