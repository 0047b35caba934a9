// mbasic-bench protocol: bitrate, reconstruction error and speed of the frame codec on the
// reference stream (tests/support/face_tracks.hpp). See docs/benchmarks.md.
#include "bench.hpp"

#include <chrono>
#include <cmath>

#include "face_tracks.hpp"
#include "mbasic/protocol/frame_codec.hpp"

namespace mbasic::bench {
namespace {

using protocol::FrameDecoder;
using protocol::FrameEncoder;

struct RunResult {
  double payload_kbps = 0, wire_kbps = 0, max_err_px = 0, mean_payload_bytes = 0;
  double key_bytes_mean = 0, predicted_bytes_mean = 0;
  bool states_agree = true;
  std::size_t frames = 0, keys = 0;
};

// The old coder: version 1, plain rounding (its defaults before version 2).
protocol::CodecSettings old_coder() {
  protocol::CodecSettings s;
  s.version = 1;
  s.rd_lambda = 0;
  return s;
}

Result<RunResult> run(const std::vector<testing::TrackFrame>& track, double seconds, double q, double key_s,
                      protocol::CodecSettings settings = {}) {
  settings.quant_step_px = q;
  settings.key_interval_s = key_s;
  auto enc = FrameEncoder::create(settings);
  if (!enc) return enc.error();
  FrameDecoder dec;
  RunResult r;
  std::size_t total = 0, key_total = 0, pred_total = 0;
  for (const auto& f : track) {
    auto e = enc->encode(protocol::Frame{f.points, f.timestamp_90k});
    if (!e) return e.error();
    auto d = dec.decode(e->bytes);
    if (!d) return d.error();
    r.states_agree &= dec.state_hash() == enc->state_hash();
    total += e->bytes.size();
    if (e->type == protocol::FrameType::key) {
      ++r.keys;
      key_total += e->bytes.size();
    } else pred_total += e->bytes.size();
    for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
      if (!f.points.valid(static_cast<FeaturePointId>(i))) continue;
      const Vec2 err = d->points.position[i] - f.points.position[i];
      r.max_err_px = std::max({r.max_err_px, std::abs(err.x), std::abs(err.y)});
    }
    ++r.frames;
  }
  r.payload_kbps = total * 8.0 / seconds / 1000.0;
  r.wire_kbps = (total + kWireOverheadBytes * r.frames) * 8.0 / seconds / 1000.0;
  r.mean_payload_bytes = double(total) / r.frames;
  r.key_bytes_mean = r.keys ? double(key_total) / r.keys : 0;
  r.predicted_bytes_mean = r.frames > r.keys ? double(pred_total) / (r.frames - r.keys) : 0;
  return r;
}

nlohmann::json to_json(const RunResult& r, double q, double key_s, const protocol::CodecSettings& settings) {
  return {{"q_px", q},
          {"key_interval_s", key_s},
          {"version", settings.version},
          {"rd_lambda", settings.rd_lambda},
          {"payload_kbps", r.payload_kbps},
          {"wire_kbps", r.wire_kbps},
          {"max_err_px", r.max_err_px},
          {"mean_payload_bytes", r.mean_payload_bytes},
          {"key_frame_bytes_mean", r.key_bytes_mean},
          {"predicted_frame_bytes_mean", r.predicted_bytes_mean},
          {"key_frames", r.keys},
          {"frames", r.frames},
          {"encoder_decoder_states_agree", r.states_agree}};
}

}  // namespace

Result<nlohmann::json> run_protocol_bench(const Options& opt) {
  testing::TrackSettings ts;
  ts.seconds = opt.quick ? 10.0 : 60.0;
  ts.seed = opt.seed;
  const auto track = testing::make_face_tracks(ts);
  nlohmann::json out;
  out["stream"] = {{"seconds", ts.seconds},
                   {"fps", ts.fps},
                   {"jitter_px", ts.jitter_px},
                   {"seed", ts.seed},
                   {"points_per_frame", track.front().points.valid_count()}};
  nlohmann::json table = nlohmann::json::array();
  bool all_agree = true;
  for (double q : {0.125, 0.25, 0.5, 1.0}) {
    for (double k : {0.5, 1.0, 2.0}) {
      for (const auto& settings : {protocol::CodecSettings{}, old_coder()}) {
        auto r = run(track, ts.seconds, q, k, settings);
        if (!r) return r.error();
        all_agree &= r->states_agree;
        table.push_back(to_json(*r, q, k, settings));
        if (q == 0.25 && k == 1.0) out[settings.version == 1 ? "default_v1" : "default"] = table.back();
      }
    }
  }
  out["table"] = table;
  out["encoder_decoder_states_agree"] = all_agree;
  // Consistency, not a figure: mbasic-bench exits non-zero when a check fails.
  out["checks"]["encoder_decoder_states_agree_in_every_row"] = all_agree;

  // The floor set by the jitter alone: a Gaussian of sigma s coded to within q/2 needs
  // log2(s / q * sqrt(2 pi e)) bits per coordinate (Shannon lower bound), whatever the coder.
  const double coords = 2.0 * track.front().points.valid_count();
  const double bits = std::log2(ts.jitter_px / 0.25 * std::sqrt(2 * kPi * std::exp(1.0)));
  out["jitter_floor_kbps_at_0_25px"] = coords * bits * ts.fps / 1000.0;

  // Where the bits go: the same stream at the default settings with less jitter (0 is the
  // smooth track itself).
  nlohmann::json sweep = nlohmann::json::array();
  for (double jitter : {0.0, 0.1, 0.2, 0.3}) {
    testing::TrackSettings js = ts;
    js.jitter_px = jitter;
    auto r = run(testing::make_face_tracks(js), ts.seconds, 0.25, 1.0, old_coder());
    if (!r) return r.error();
    sweep.push_back({{"jitter_px", jitter}, {"payload_kbps", r->payload_kbps}, {"max_err_px", r->max_err_px}});
  }
  out["jitter_sweep"] = sweep;

  // Speed: encode + decode of the whole stream at the default settings, best of 5; the old
  // coder's in the same run.
  for (const auto& settings : {protocol::CodecSettings{}, old_coder()}) {
    double best_us = 1e30;
    for (int rep = 0; rep < 5; ++rep) {
      auto enc = FrameEncoder::create(settings).value();
      FrameDecoder dec;
      std::size_t sink = 0;
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& f : track) {
        auto e = enc.encode(protocol::Frame{f.points, f.timestamp_90k});
        auto d = dec.decode(e->bytes);
        sink += d->points.valid_mask;
      }
      const auto t1 = std::chrono::steady_clock::now();
      if (sink == 0) return make_error(ErrorCode::invalid_argument, "no frames decoded");
      best_us = std::min(best_us, std::chrono::duration<double, std::micro>(t1 - t0).count() / track.size());
    }
    out[settings.version == 1 ? "codec_us_per_frame_v1" : "codec_us_per_frame"] = best_us;
  }

  auto truth = run_truth_block(opt);
  if (!truth) return truth.error();
  out["truth_streams"] = *truth;
  out["checks"]["encoder_decoder_states_agree_in_every_truth_row"] = (*truth)["encoder_decoder_states_agree"];
  return out;
}

}  // namespace mbasic::bench
