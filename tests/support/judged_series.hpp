#pragma once
// The judge's measures of a displayed face against the camera's (mbasic-bench fidelity
// --judge dlib, mbasic-loopback on a file source): per frame, one judge's 22 (+ chin) points
// on the camera frame, on the display's frame and on the baselines' frames; per clip, the
// signals' agreement, the deviation error against a still face and the pose-only display,
// the ceiling (the judge against the system's tracker on the same camera frames), blinks and
// the mouth's drift. docs/benchmarks/fidelity.md defines each.
#include <array>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::testing {

// Per frame, over the outer-eye distance where a length: the mouth's opening (the lips'
// midpoints), its width (the corners), the brows' height (their six points above the line
// through the outer eye corners), the lids' aperture (both eyes' mean), the roll (the eye
// line's angle, degrees) and a yaw proxy (the nostrils' midpoint along the eye line, from the
// eyes' midpoint).
enum class Signal { mouth_opening, mouth_width, brow_height, lid_aperture, roll, yaw };
inline constexpr std::array<Signal, 6> kSignals = {Signal::mouth_opening, Signal::mouth_width, Signal::brow_height,
                                                   Signal::lid_aperture,  Signal::roll,        Signal::yaw};
const char* signal_name(Signal s);
std::array<double, kSignals.size()> face_signals(const FeaturePointSet& points);

// The 22 points in the eye frame: the right outer eye corner at (0, 0), the left at (1, 0).
std::array<Vec2, kCorePointCount> eye_aligned(const FeaturePointSet& points);

// Blink events on a lid aperture series (frame indices in order): runs under `fraction` of
// the series' median at least `min_frames` long, as [first, last] frame indices.
struct Event {
  int first = 0, last = 0;
};
std::vector<Event> dips(const std::vector<int>& frames, const std::vector<double>& aperture, double fraction,
                        int min_frames);

class JudgedSeries {
 public:
  explicit JudgedSeries(double fps) : fps_(fps) {}
  // One frame the judge saw a face on the camera and on the display. pose_only: the judge on
  // the display rendered with the pose alone (expression at neutral); tracker: the system's
  // tracker on the same camera frame (the ceiling). Either may be absent.
  void add(int frame, const FeaturePointSet& camera, const FeaturePointSet& display, const FeaturePointSet* pose_only,
           const FeaturePointSet* tracker);
  std::size_t size() const noexcept { return frames_.size(); }
  // The figures over the frames in [first, last] (default: all).
  nlohmann::json summary(int first = 0, int last = std::numeric_limits<int>::max()) const;
  // The judge's signals over time, camera against display (and the pose-only display), one
  // panel a signal, as a PNG.
  Result<void> plot(const std::string& path, const std::string& title) const;

 private:
  struct Side {
    std::vector<std::array<double, kSignals.size()>> signals;
    std::vector<std::array<Vec2, kCorePointCount>> aligned;
    std::vector<std::size_t> at;  // which frames_ entry each sample belongs to
    void add(const FeaturePointSet& p, std::size_t entry);
    std::vector<double> signal(Signal s) const;
  };
  JudgedSeries slice(int first, int last) const;
  double fps_;
  std::vector<int> frames_;
  Side camera_, display_, pose_only_, tracker_;
};

}  // namespace mbasic::testing
