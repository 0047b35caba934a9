#pragma once
// Holding a target payload rate by moving the quantization step (issue: "One kilobit a
// second"). The step travels in key frames, so the control acts once a key interval: over
// each interval (key frame to key frame) it measures the payload rate and moves the step by
// the ratio's logarithm, damped (the interval after a change, still coded with the old step,
// is not measured), since the rate falls by about a fixed amount per doubling of
// the step (docs/benchmarks.md, the protocol bench's table). The key interval and the loss
// behaviour stay as they are. Pure: bytes and times in, a step out.

#include <optional>

#include "mbasic/common/result.hpp"

namespace mbasic::protocol {

struct RateControlSettings {
  double target_kbps = 0;         // the payload rate to hold, > 0
  double min_step_px = 1.0 / 16;  // the finest step the control may choose
  double max_step_px = 2.0;       // the coarsest (the codec's limit is 255/64)
  double kbps_per_octave = 1.3;   // the rate's fall per doubling of the step (the bench's streams: 1.1-1.7)
  double damping = 0.7;           // the share of the estimated correction applied each interval
  double min_window_s = 0.4;      // a shorter interval (a requested key frame) is not measured
};
Result<void> validate(const RateControlSettings& settings);

class RateController {
 public:
  static Result<RateController> create(const RateControlSettings& settings, double initial_step_px);
  // After each coded frame: its payload bytes, its capture time (s) and whether it was a key
  // frame. At a key frame that closes a long enough interval: the step for the encoder
  // (FrameEncoder::set_quant_step) when it changes, on the codec's 1/64 px grid.
  std::optional<double> on_frame(std::size_t payload_bytes, double time_s, bool key);
  double step_px() const noexcept { return step_px_; }
  // The last interval's measured rate (0 before one is measured).
  double measured_kbps() const noexcept { return measured_kbps_; }

 private:
  RateController(const RateControlSettings& s, double step) : s_(s), step_px_(step) {}
  RateControlSettings s_;
  double step_px_;
  double measured_kbps_ = 0;
  std::optional<double> window_start_s_;
  std::size_t window_bytes_ = 0;
  bool skip_window_ = false;  // the interval after a change (coded with the old step)
};

}  // namespace mbasic::protocol
