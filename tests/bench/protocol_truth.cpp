// mbasic-bench protocol, block "truth_streams": the codec's rate against the distortion that
// matters, the decoded points' distance from what the face really did. Streams whose truth is
// known: the synthetic camera (the default head, cluttered, noise 3, as in the pair) with the
// analyzers' actual output on it, the camera's truth itself (the coder's floor), and the
// stand-in stream (its jitter-free track). Each at
// several quantizers: payload and wire kbit/s at 30 fps, the decoded points' RMSE to the
// truth, and the analyzer's own RMSE on the same points (what coding cannot undo).
// `rate_control`: each stream under the rate control at 3 kbit/s (its second half).
// `--plot FILE` draws the curves (rate against RMSE to the truth) as a PNG.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench.hpp"
#include "face_tracks.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/one_euro.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"
#include "mbasic/protocol/frame_codec.hpp"
#include "mbasic/protocol/rate_control.hpp"

namespace mbasic::bench {
namespace {

constexpr double kFps = 30;
constexpr std::array<double, 6> kQuantizers = {1.0 / 16, 1.0 / 8, 0.25, 0.5, 1.0, 2.0};
constexpr double kRateTargetKbps = 3.0;  // the rate control's row: a target the default step misses
// The low-rate operating point (--quant 1 --rd-lambda 0.3): chosen on the synthetic camera's
// seed 2, where it adds at most 0.03 px to the analyzers' error to the truth.
constexpr double kLowRateStepPx = 1.0, kLowRateLambda = 0.3;

// One stream: per frame the points the encoder gets (none where the analyzer found no face)
// and the truth.
struct TruthStream {
  std::string name;
  std::vector<std::optional<FeaturePointSet>> measured;
  std::vector<FeaturePointSet> truth;
};

Result<TruthStream> analyzed_stream(const std::string& script, const std::string& extractor, int frames,
                                    std::uint32_t seed) {
  encoder::SyntheticCameraOptions so;
  so.script = script;
  so.seed = seed;
  so.cluttered_background = true;
  so.noise_sigma = 3;
  auto cam = encoder::SyntheticCamera::create(so);
  if (!cam) return cam.error();
  auto ex = encoder::make_extractor(extractor);
  if (!ex) return ex.error();
  TruthStream s{script + "_" + extractor, {}, {}};
  for (int i = 0; i < frames; ++i) {
    auto f = (*cam)->next();
    if (!f) return f.error();
    auto a = (*ex)->analyze(f->bgr);
    s.measured.push_back(a ? std::optional<FeaturePointSet>(a->points.restricted_to(PointProfile::paper))
                           : std::nullopt);
    s.truth.push_back(f->truth.points);
  }
  return s;
}

// The stream as the encoder's point filter (One Euro, its defaults) passes it on.
TruthStream smoothed(const TruthStream& s) {
  TruthStream out{s.name + "_smoothed", {}, s.truth};
  encoder::PointSetFilter filter;
  for (std::size_t i = 0; i < s.measured.size(); ++i) {
    if (!s.measured[i]) {
      filter.reset();  // as the daemon does when the face is lost
      out.measured.emplace_back(std::nullopt);
      continue;
    }
    out.measured.emplace_back(filter.filter(*s.measured[i], i / kFps));
  }
  return out;
}

// The truth as the measurement: what coding costs with no analyzer error to carry.
TruthStream truth_stream(const TruthStream& s, const std::string& script) {
  TruthStream out{script + "_truth", {}, s.truth};
  for (const auto& t : s.truth) out.measured.emplace_back(t.restricted_to(PointProfile::paper));
  return out;
}

TruthStream stand_in_stream(double seconds, std::uint32_t seed) {
  testing::TrackSettings ts;
  ts.seconds = seconds;
  ts.seed = seed;
  TruthStream s{"stand_in", {}, {}};
  for (const auto& f : testing::make_face_tracks(ts)) {
    s.measured.emplace_back(f.points);
    s.truth.push_back(f.truth);
  }
  return s;
}

// Squared error over the points valid in both, and their count.
void add_error(const FeaturePointSet& a, const FeaturePointSet& truth, double& sum_sq, std::size_t& n) {
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    if (!a.valid(k) || !truth.valid(k)) continue;
    const Vec2 d = a.position[k] - truth.position[k];
    sum_sq += glm::dot(d, d) / 2;  // per coordinate
    ++n;
  }
}

// The stream coded at step q; with a target rate, from q under the rate control and measured
// over its second half (the first is the control settling).
Result<nlohmann::json> code_stream(const TruthStream& s, const protocol::CodecSettings& settings,
                                   double target_kbps = 0) {
  const double q = settings.quant_step_px;
  auto enc = protocol::FrameEncoder::create(settings);
  if (!enc) return enc.error();
  std::optional<protocol::RateController> rate;
  if (target_kbps > 0) {
    protocol::RateControlSettings rs;
    rs.target_kbps = target_kbps;
    auto rc = protocol::RateController::create(rs, q);
    if (!rc) return rc.error();
    rate = *rc;
  }
  const std::size_t first = target_kbps > 0 ? s.measured.size() / 2 : 0;
  protocol::FrameDecoder dec;
  std::size_t bytes = 0, key_bytes = 0, datagrams = 0, n_decoded = 0, n_measured = 0;
  constexpr std::size_t kJoined = 3;
  std::vector<protocol::EncodedFrame> joined;
  std::size_t joined_bytes = 0, joined_datagrams = 0;
  bool joined_ok = true;
  const auto close_group = [&] {
    if (joined.empty()) return;
    auto payload = protocol::join_frames(joined);
    joined_ok &= payload.ok();
    if (payload) joined_bytes += payload->size();
    ++joined_datagrams;
    joined.clear();
  };
  double sq_decoded = 0, sq_measured = 0;
  bool agree = true;
  for (std::size_t i = 0; i < s.measured.size(); ++i) {
    if (!s.measured[i]) continue;
    const auto ts = static_cast<std::uint32_t>(std::lround(i * protocol::kRtpClockHz / kFps));
    auto e = enc->encode(protocol::Frame{*s.measured[i], ts});
    if (!e) return e.error();
    auto d = dec.decode(e->bytes);
    if (!d) return d.error();
    agree &= dec.state_hash() == enc->state_hash();
    if (rate)
      if (auto step =
              rate->on_frame(e->bytes.size(), ts / double(protocol::kRtpClockHz), e->type == protocol::FrameType::key))
        if (auto set = enc->set_quant_step(*step); !set) return set.error();
    if (i < first) continue;
    bytes += e->bytes.size();
    if (e->type == protocol::FrameType::key) key_bytes += e->bytes.size();
    ++datagrams;
    // The same frames three a datagram, as the encoder's --frames-per-packet 3 sends them (a
    // key frame starts its own).
    if (e->type == protocol::FrameType::key || joined.size() == kJoined) close_group();
    joined.push_back(*e);
    add_error(d->points, s.truth[i], sq_decoded, n_decoded);
    add_error(*s.measured[i], s.truth[i], sq_measured, n_measured);
  }
  close_group();
  if (!joined_ok) return make_error(ErrorCode::invalid_argument, "protocol: frames that join_frames refused");
  const double seconds = (s.measured.size() - first) / kFps;
  const double rmse = n_decoded ? std::sqrt(sq_decoded / n_decoded) : 0,
               own = n_measured ? std::sqrt(sq_measured / n_measured) : 0;
  return nlohmann::json{
      {"q_px", q},
      {"version", settings.version},
      {"rd_lambda", settings.rd_lambda},
      {"payload_kbps", bytes * 8.0 / seconds / 1000},
      {"key_frame_kbps", key_bytes * 8.0 / seconds / 1000},
      {"wire_kbps", (bytes + kWireOverheadBytes * datagrams) * 8.0 / seconds / 1000},
      {"wire_kbps_3_a_datagram", (joined_bytes + kWireOverheadBytes * joined_datagrams) * 8.0 / seconds / 1000},
      {"payload_kbps_3_a_datagram", joined_bytes * 8.0 / seconds / 1000},
      {"rmse_to_truth_px", rmse},
      {"analyzer_rmse_to_truth_px", own},
      {"coding_adds_px", rmse - own},
      {"frames_coded", datagrams},
      {"final_step_px", enc->quant_step_px()},
      {"encoder_decoder_states_agree", agree}};
}

// Rate (x, kbit/s, log scale) against RMSE to the truth (y, px), one polyline per stream.
Result<void> plot(const nlohmann::json& streams, const std::string& path) {
  const int w = 960, h = 600, left = 80, right = 280, top = 30, bottom = 60;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  double rate_lo = 1e9, rate_hi = 0, err_hi = 0;
  for (const auto& [name, s] : streams.items())
    for (const auto& p : s["curve"]) {
      rate_lo = std::min(rate_lo, p["payload_kbps"].get<double>());
      rate_hi = std::max(rate_hi, p["payload_kbps"].get<double>());
      err_hi = std::max(err_hi, p["rmse_to_truth_px"].get<double>());
    }
  rate_lo = std::pow(2.0, std::floor(std::log2(std::max(rate_lo, 0.1))));
  rate_hi = std::pow(2.0, std::ceil(std::log2(std::max(rate_hi, rate_lo * 2))));
  err_hi = std::ceil(err_hi * 2 + 1e-9) / 2;
  const auto at = [&](double rate, double err) {
    const double x = left + (w - left - right) * std::log2(rate / rate_lo) / std::log2(rate_hi / rate_lo);
    const double y = h - bottom - (h - top - bottom) * err / err_hi;
    return cv::Point(static_cast<int>(x), static_cast<int>(y));
  };
  const cv::Scalar axis(0, 0, 0), grid(220, 220, 220);
  for (double r = rate_lo; r <= rate_hi * 1.001; r *= 2) {
    cv::line(img, at(r, 0), at(r, err_hi), grid);
    cv::putText(img, cv::format("%g", r), at(r, 0) + cv::Point(-10, 20), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis);
  }
  for (double e = 0; e <= err_hi + 1e-9; e += 0.5) {
    cv::line(img, at(rate_lo, e), at(rate_hi, e), grid);
    cv::putText(img, cv::format("%.1f", e), at(rate_lo, e) + cv::Point(-40, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis);
  }
  cv::putText(img, "payload kbit/s at 30 fps (log)", cv::Point(left + 180, h - 15), cv::FONT_HERSHEY_SIMPLEX, 0.55,
              axis);
  cv::putText(img, "RMSE to the truth, px", cv::Point(5, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, axis);
  const std::array<cv::Scalar, 10> colours = {
      cv::Scalar(200, 60, 30),   cv::Scalar(30, 130, 30), cv::Scalar(30, 30, 200),  cv::Scalar(160, 30, 160),
      cv::Scalar(30, 150, 200),  cv::Scalar(90, 90, 90),  cv::Scalar(240, 160, 60), cv::Scalar(120, 200, 120),
      cv::Scalar(120, 120, 240), cv::Scalar(0, 0, 0)};
  int row = 0;
  for (const auto& [name, s] : streams.items()) {
    const cv::Scalar c = colours[static_cast<std::size_t>(row) % colours.size()];
    cv::Point last(-1, -1);
    for (const auto& p : s["curve"]) {
      const cv::Point pt = at(p["payload_kbps"].get<double>(), p["rmse_to_truth_px"].get<double>());
      if (last.x >= 0) cv::line(img, last, pt, c, 2, cv::LINE_AA);
      cv::circle(img, pt, 4, c, cv::FILLED, cv::LINE_AA);
      last = pt;
    }
    // The analyzer's own error: what no coder can take back (dashed by dots).
    const double own = s["curve"][0]["analyzer_rmse_to_truth_px"].get<double>();
    for (double r = rate_lo; r < rate_hi; r *= 1.06) cv::circle(img, at(r, own), 1, c, cv::FILLED);
    const cv::Point key(w - right + 15, top + 20 + 22 * row);
    cv::line(img, key, key + cv::Point(25, 0), c, 2, cv::LINE_AA);
    cv::putText(img, name, key + cv::Point(32, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1, cv::LINE_AA);
    ++row;
  }
  if (!cv::imwrite(path, img)) return make_error(ErrorCode::io_error, "protocol: cannot write the plot " + path);
  return {};
}

}  // namespace

Result<nlohmann::json> run_truth_block(const Options& opt) {
  const int frames = opt.quick ? 30 : 300;
  std::vector<TruthStream> streams;
  streams.push_back(stand_in_stream(frames / kFps, opt.seed));
  for (const char* script : {"talk", "expressions"})
    for (const char* extractor : {"pfpe", "mesh"}) {
      auto s = analyzed_stream(script, extractor, frames, opt.seed);
      if (!s)
        return make_error(s.error().code,
                          std::string("protocol, ") + script + " with " + extractor + ": " + s.error().message);
      // The coder's floor: the camera's true points themselves coded (a perfect analyzer and
      // denoiser), once a script.
      if (std::string(extractor) == "pfpe") streams.push_back(truth_stream(*s, script));
      streams.push_back(smoothed(*s));
      streams.push_back(std::move(*s));
    }
  nlohmann::json out;
  bool agree = true;
  for (const auto& s : streams) {
    // The curve: version 2 with its default rate-distortion choice at each step; version 1
    // (the old coder, plain rounding) beside it.
    nlohmann::json curve = nlohmann::json::array(), curve_v1 = nlohmann::json::array();
    for (double q : kQuantizers) {
      protocol::CodecSettings v2, v1;
      v2.quant_step_px = v1.quant_step_px = q;
      v1.version = 1;
      v1.rd_lambda = 0;
      for (auto [settings, into] : {std::pair{v2, &curve}, std::pair{v1, &curve_v1}}) {
        auto r = code_stream(s, settings);
        if (!r) return r.error();
        agree &= (*r)["encoder_decoder_states_agree"].get<bool>();
        into->push_back(*r);
      }
    }
    std::size_t answered = 0;
    for (const auto& m : s.measured) answered += m.has_value();
    out["streams"][s.name] = {
        {"frames", s.measured.size()}, {"frames_answered", answered}, {"curve", curve}, {"curve_v1", curve_v1}};
    // The three operating points: the old coder's default, the new default, the low-rate point.
    protocol::CodecSettings old_default, low_rate;
    old_default.version = 1;
    old_default.rd_lambda = 0;
    low_rate.quant_step_px = kLowRateStepPx;
    low_rate.rd_lambda = kLowRateLambda;
    for (auto [name, settings] :
         {std::pair{"v1_default", old_default}, std::pair{"v2_default", protocol::CodecSettings{}},
          std::pair{"v2_low_rate", low_rate}}) {
      auto r = code_stream(s, settings);
      if (!r) return r.error();
      agree &= (*r)["encoder_decoder_states_agree"].get<bool>();
      out["streams"][s.name]["coders"][name] = *r;
    }
    // The rate control holding 3 kbit/s, started from the default step.
    auto held = code_stream(s, protocol::CodecSettings{}, kRateTargetKbps);
    if (!held) return held.error();
    agree &= (*held)["encoder_decoder_states_agree"].get<bool>();
    out["streams"][s.name]["rate_control"] = *held;
    out["streams"][s.name]["default"] = out["streams"][s.name]["coders"]["v2_default"];
  }
  out["fps"] = kFps;
  out["encoder_decoder_states_agree"] = agree;
  if (!opt.plot_path.empty())
    if (auto p = plot(out["streams"], opt.plot_path); !p) return p.error();
  return out;
}

}  // namespace mbasic::bench
