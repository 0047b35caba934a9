#include "mbasic/protocol/rate_control.hpp"

#include <algorithm>
#include <cmath>

namespace mbasic::protocol {

Result<void> validate(const RateControlSettings& s) {
  const auto bad = [](const char* what) {
    return make_error(ErrorCode::invalid_argument, std::string("rate control: ") + what);
  };
  if (!(s.target_kbps > 0 && s.target_kbps <= 1000)) return bad("the target must be in (0, 1000] kbit/s");
  if (!(s.min_step_px >= 1.0 / 64 && s.max_step_px <= 255.0 / 64 && s.min_step_px <= s.max_step_px))
    return bad("the steps must satisfy 1/64 <= min <= max <= 255/64 px");
  if (!(s.kbps_per_octave > 0) || !(s.damping > 0 && s.damping <= 1) || !(s.min_window_s > 0))
    return bad("kbps_per_octave and min_window_s must be positive, damping in (0, 1]");
  return {};
}

Result<RateController> RateController::create(const RateControlSettings& s, double initial_step_px) {
  if (auto v = validate(s); !v) return v.error();
  if (!std::isfinite(initial_step_px) || initial_step_px <= 0)
    return make_error(ErrorCode::invalid_argument, "rate control: the initial step must be positive");
  return RateController(s, std::clamp(initial_step_px, s.min_step_px, s.max_step_px));
}

std::optional<double> RateController::on_frame(std::size_t payload_bytes, double time_s, bool key) {
  std::optional<double> change;
  if (key) {
    // The interval after a change was still coded with the old step (the new one starts at
    // the next key frame): it says nothing about the new one.
    if (window_start_s_ && time_s - *window_start_s_ >= s_.min_window_s && skip_window_) {
      skip_window_ = false;
    } else if (window_start_s_ && time_s - *window_start_s_ >= s_.min_window_s) {
      measured_kbps_ = window_bytes_ * 8.0 / (time_s - *window_start_s_) / 1000.0;
      const double octaves = s_.damping * (measured_kbps_ - s_.target_kbps) / s_.kbps_per_octave;
      const double wanted = std::clamp(step_px_ * std::exp2(octaves), s_.min_step_px, s_.max_step_px);
      const double on_grid = std::clamp(std::round(wanted * 64.0) / 64.0, s_.min_step_px, s_.max_step_px);
      if (on_grid != step_px_) change = step_px_ = on_grid, skip_window_ = true;
    }
    if (!window_start_s_ || time_s - *window_start_s_ >= s_.min_window_s || time_s < *window_start_s_) {
      window_start_s_ = time_s;
      window_bytes_ = 0;
    }
  }
  window_bytes_ += payload_bytes;
  return change;
}

}  // namespace mbasic::protocol
