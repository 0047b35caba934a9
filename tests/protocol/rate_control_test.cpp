#include "mbasic/protocol/rate_control.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "face_tracks.hpp"
#include "mbasic/protocol/frame_codec.hpp"

namespace mbasic::protocol {
namespace {

// On a model of the codec (the rate falls 1.6 kbit/s per doubling of the step, not the 1.3
// the control assumes), the control settles near the target within a few intervals.
TEST(RateControl, SettlesOnAModelWhoseSlopeItDoesNotKnow) {
  RateControlSettings s;
  s.target_kbps = 3.0;
  auto rc = RateController::create(s, 0.25).value();
  const auto rate_at = [](double q) { return 5.6 - 1.6 * std::log2(q / 0.25); };
  double rate = 0, in_force = 0.25, pending = 0;  // pending: 0 = none
  for (int second = 0; second < 16; ++second) {
    // 30 frames a second, a key frame first: a new step starts with the key frame after it
    // was asked for, as in FrameEncoder.
    if (pending > 0) in_force = pending, pending = 0;
    rate = rate_at(in_force);
    for (int f = 0; f < 30; ++f)
      if (auto step = rc.on_frame(static_cast<std::size_t>(rate * 1000 / 8 / 30), second + f / 30.0, f == 0))
        pending = *step;
  }
  EXPECT_NEAR(rate, 3.0, 0.3) << "step " << in_force;
  EXPECT_EQ(std::round(rc.step_px() * 64), rc.step_px() * 64);  // on the codec's grid
}

TEST(RateControl, StopsAtItsBoundsAndRefusesBadSettings) {
  RateControlSettings s;
  s.target_kbps = 0.2;  // out of reach
  auto rc = RateController::create(s, 0.25).value();
  for (int second = 0; second < 20; ++second)
    for (int f = 0; f < 30; ++f) (void)rc.on_frame(20, second + f / 30.0, f == 0);
  EXPECT_EQ(rc.step_px(), s.max_step_px);
  // A key frame requested 0.1 s after the last (a decoder lost sync) is not an interval.
  auto again = RateController::create(s, 0.25).value();
  (void)again.on_frame(100, 0.0, true);
  EXPECT_FALSE(again.on_frame(100, 0.1, true).has_value());
  EXPECT_EQ(again.step_px(), 0.25);
  for (auto bad : {RateControlSettings{0, 1.0 / 16, 2, 1.3, 0.7, 0.4}, RateControlSettings{3, 0.001, 2, 1.3, 0.7, 0.4},
                   RateControlSettings{3, 1, 0.5, 1.3, 0.7, 0.4}, RateControlSettings{3, 1.0 / 16, 2, 1.3, 0, 0.4},
                   RateControlSettings{3, 1.0 / 16, 2, -1, 0.7, 0.4}})
    EXPECT_FALSE(RateController::create(bad, 0.25).ok());
  EXPECT_FALSE(RateController::create(RateControlSettings{3, 1.0 / 16, 2, 1.3, 0.7, 0.4}, std::nan("")).ok());
}

// On the real codec: the stand-in stream at a 3 kbit/s target (the default step gives 5.6);
// the step changes only in key frames, and the decoder follows every frame exactly.
TEST(RateControl, HoldsTheCodecsRateAndTheDecoderFollowsEveryStepChange) {
  testing::TrackSettings ts;
  ts.seconds = 20;
  const auto track = testing::make_face_tracks(ts);
  auto enc = FrameEncoder::create({}).value();
  FrameDecoder dec;
  RateControlSettings s;
  s.target_kbps = 3.0;
  auto rc = RateController::create(s, enc.quant_step_px()).value();
  std::size_t late_bytes = 0;
  int changes = 0;
  double step_in_force = enc.quant_step_px();
  for (const auto& f : track) {
    auto e = enc.encode(Frame{f.points, f.timestamp_90k}).value();
    auto d = dec.decode(e.bytes);
    ASSERT_TRUE(d.ok()) << d.error().message;
    ASSERT_EQ(dec.state_hash(), enc.state_hash());
    if (e.type == FrameType::key) step_in_force = enc.quant_step_px();
    EXPECT_EQ(enc.quant_step_px(), step_in_force) << "the step moved outside a key frame";
    const double t = f.timestamp_90k / double(kRtpClockHz);
    if (t >= 10) late_bytes += e.bytes.size();
    if (auto step = rc.on_frame(e.bytes.size(), t, e.type == FrameType::key)) {
      ASSERT_TRUE(enc.set_quant_step(*step).ok());
      ++changes;
    }
  }
  const double late_kbps = late_bytes * 8.0 / 10.0 / 1000.0;
  EXPECT_NEAR(late_kbps, 3.0, 0.45) << "step " << rc.step_px();
  EXPECT_GT(changes, 0);
  EXPECT_FALSE(enc.set_quant_step(0.001).ok());
  EXPECT_FALSE(enc.set_quant_step(0.3).ok());  // not on the 1/64 grid
}

}  // namespace
}  // namespace mbasic::protocol
