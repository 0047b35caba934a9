// mbasic-encoder's capture pipeline, as its stages: the network set-up (addresses, key,
// group); the source and its calibration (the speaker's neutral face); the analysis (the
// extractor, or the synthetic camera's truth); the control (decoders connecting, ready,
// asking for key frames); the coding and sending (codec, seal, UDP to every decoder, the
// recording, the stream position told over TCP); then the loop over frames that drives them,
// and the summary. Thin glue over encoder/, protocol/ and protocol/transport/; one thread,
// one io_context polled between frames (the analyzer's periodic re-detection runs on a
// worker of its own, as idle work).
#include "daemon.hpp"

#include "mbasic/encoder/camera_intrinsics.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <thread>

#include <boost/asio/signal_set.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "mbasic/common/log.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/encoder/one_euro.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/capture.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::encoder {
namespace {

using Clock = std::chrono::steady_clock;
namespace asio = boost::asio;

std::int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now().time_since_epoch()).count();
}

int fail(const Error& e, int code) {
  std::fprintf(stderr, "mbasic-encoder: %s\n", e.message.c_str());
  return code;
}

// The speaker's neutral face: per point, the median over the calibration frames where it was
// found in most of them.
FeaturePointSet median_points(const std::vector<FeaturePointSet>& sets) {
  FeaturePointSet out;
  for (std::size_t k = 0; k < kMaxPointCount; ++k) {
    std::vector<double> xs, ys;
    for (const auto& s : sets)
      if (s.valid(static_cast<FeaturePointId>(k))) xs.push_back(s.position[k].x), ys.push_back(s.position[k].y);
    if (xs.size() * 2 <= sets.size() || xs.empty()) continue;
    std::nth_element(xs.begin(), xs.begin() + static_cast<std::ptrdiff_t>(xs.size() / 2), xs.end());
    std::nth_element(ys.begin(), ys.begin() + static_cast<std::ptrdiff_t>(ys.size() / 2), ys.end());
    out.set(static_cast<FeaturePointId>(k), Vec2(xs[xs.size() / 2], ys[ys.size() / 2]));
  }
  return out;
}

// How far the points move over sets[first, first + n): the largest range of any coordinate
// of any point valid in all of them.
double points_spread(const std::vector<FeaturePointSet>& sets, std::size_t first, std::size_t n) {
  double spread = 0;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
    bool all = true;
    for (std::size_t i = first; i < first + n; ++i) {
      if (!sets[i].valid(static_cast<FeaturePointId>(k))) {
        all = false;
        break;
      }
      const Vec2 p = sets[i].position[k];
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    if (all) spread = std::max({spread, x1 - x0, y1 - y0});
  }
  return spread;
}

// --- The network set-up: where decoders connect, the key, the multicast group. ---
struct NetworkSetup {
  transport::Endpoint listen;
  std::optional<protocol::Key> psk;
  std::optional<transport::Endpoint> group;
  transport::MulticastInterface group_interface;
  std::vector<transport::Endpoint> send_to;  // --send-to
};

// Errors carry the exit code (daemon.hpp's table) in `code`.
Result<NetworkSetup> network_setup(const EncoderOptions& o, int& code) {
  NetworkSetup n;
  auto listen = transport::parse_endpoint(o.control, true);
  if (!listen) return code = 2, listen.error();
  n.listen = *listen;
  if (!o.key_file.empty()) {
    auto k = protocol::load_key_file(o.key_file);
    if (!k) return code = 10, k.error();
    n.psk = *k;
  }
  // Listening on a non-loopback address without a key exposes the stream: refused unless
  // --insecure (docs/protocol.md).
  if (auto ok = transport::check_security_policy(n.listen, n.psk.has_value(), o.insecure); !ok)
    return code = 10, ok.error();
  if (!o.multicast.empty()) {
    auto g = transport::parse_multicast_group(o.multicast);
    if (!g) return code = 2, g.error();
    // A group reaches everyone on the LAN who joins it: the same rule as a LAN address.
    if (auto ok = transport::check_security_policy(*g, n.psk.has_value(), o.insecure); !ok)
      return code = 10, ok.error();
    auto i = transport::find_multicast_interface(o.multicast_interface);
    if (!i) return code = 9, i.error();
    n.group = *g;
    n.group_interface = *i;
  } else if (!o.multicast_interface.empty()) {
    return code = 2, make_error(ErrorCode::invalid_argument, "--multicast-interface needs --multicast");
  }
  for (const auto& to : o.send_to) {
    auto e = transport::parse_endpoint(to);
    if (!e) return code = 2, make_error(e.error().code, "--send-to: " + e.error().message);
    if (e->port == 0) return code = 2, make_error(ErrorCode::invalid_argument, "--send-to " + to + ": needs a port");
    // One socket sends everything: of --multicast's family, or --control's.
    if (e->address.is_v4() != n.group.value_or(n.listen).address.is_v4())
      return code = 2,
             make_error(ErrorCode::invalid_argument,
                        "--send-to " + to +
                            ": another address family than the stream's socket (--control's, or --multicast's)");
    // A relay passes the stream on to anyone: the same rule as a LAN address.
    if (auto ok = transport::check_security_policy(*e, n.psk.has_value(), o.insecure); !ok)
      return code = 10, ok.error();
    n.send_to.push_back(*e);
  }
  return n;
}

// --- The analysis: the extractor's points, or the synthetic camera's own (--extractor truth). ---
class AnalysisStage {
 public:
  static Result<AnalysisStage> create(const EncoderOptions& o) {
    AnalysisStage a;
    a.use_truth_ = o.extractor == "truth";
    if (!o.camera_file.empty()) {
      auto c = load_camera_file(o.camera_file);
      if (!c) return c.error();
      a.intrinsics_ = *c;
    }
    a.hfov_deg_ = o.hfov_deg;
    // The daemon re-detects beside the tracking: a frame's latency is the tracking search's.
    // None at all for the truth.
    if (!a.use_truth_) {
      auto made = make_extractor(o.extractor, !o.no_tracking, true);
      if (!made) return made.error();
      a.extractor_ = std::move(*made);
    }
    return a;
  }
  Result<FeaturePointSet> analyze(const CapturedFrame& f) {
    from_fallback_ = false;
    if (use_truth_) {
      if (!f.truth) return make_error(ErrorCode::invalid_argument, "--extractor truth: the source has no truth");
      return f.truth->points;
    }
    auto a = extractor_->analyze(f.bgr);
    if (!a) return a.error();
    from_fallback_ = a->from_fallback;
    if (!frame_intrinsics_ || frame_intrinsics_->size != f.bgr.size()) {
      auto c = intrinsics_for(f.bgr.size());
      if (!c) return c.error();
      frame_intrinsics_ = *c;
    }
    return undistort_points(a->points, *frame_intrinsics_);
  }
  // The session's camera for frames of `size`: --camera's (scaled to the size), --hfov's, or a
  // focal length of one frame width.
  PinholeCamera camera_for(cv::Size size) const {
    if (auto c = intrinsics_for(size)) {
      if (auto p = pinhole_of(*c, size)) return *p;
    }
    return PinholeCamera::create(size.width, size.width, size.height).value();
  }
  Result<CameraIntrinsics> intrinsics_for(cv::Size size) const {
    if (intrinsics_) return intrinsics_for_frame(*intrinsics_, size);
    if (hfov_deg_ > 0) return intrinsics_from_hfov(hfov_deg_, size);
    CameraIntrinsics none;
    none.fx = none.fy = size.width, none.cx = size.width / 2.0, none.cy = size.height / 2.0;
    none.size = size;
    return none;
  }
  // The calibration's frames are not the stream's: the track starts again.
  void reset() {
    if (extractor_) extractor_->reset();
  }
  bool from_fallback() const { return from_fallback_; }  // pfpe+dlib: dlib answered the last analysis

 private:
  bool use_truth_ = false;
  std::optional<CameraIntrinsics> intrinsics_;        // --camera
  double hfov_deg_ = 0;                               // --hfov
  std::optional<CameraIntrinsics> frame_intrinsics_;  // for the frames' size
  std::unique_ptr<FeatureExtractor> extractor_;
  bool from_fallback_ = false;
};

// --- The source's calibration: the speaker's neutral face. ---
struct CalibrationOutcome {
  std::vector<CapturedFrame> held;  // the frames it read (a file's or the synthetic camera's are streamed)
  protocol::Calibration calibration;
};

// The median points of the first steady frames are the speaker's neutral face (a run of
// --calibration-frames frames in which no point moves more than kSteadyPx; if none comes
// within four times as many frames, the steadiest run). With them the camera's intrinsics
// and, unless --no-neutral-frame, the run's first frame as JPEG for texturing.
constexpr double kSteadyPx = 2.0;
constexpr int kNeutralJpegQuality = 90;
constexpr std::size_t kMaxNeutralJpegBytes = 400 * 1024;  // under the control channel's cap
Result<CalibrationOutcome> calibrate(FrameSource& source, AnalysisStage& analysis, const EncoderOptions& o) {
  CalibrationOutcome out;
  std::vector<CapturedFrame>& held = out.held;
  std::vector<FeaturePointSet> face_sets;
  std::vector<std::size_t> face_at;  // index into held of each face frame
  std::optional<std::size_t> steady_start;
  const auto n_cal = static_cast<std::size_t>(o.calibration_frames);
  for (int i = 0; i < o.calibration_frames * 4 && !steady_start; ++i) {
    auto f = source.next();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      continue;
    }
    if (auto a = analysis.analyze(*f)) {
      face_sets.push_back(*a);
      face_at.push_back(held.size());
      if (face_sets.size() >= n_cal && points_spread(face_sets, face_sets.size() - n_cal, n_cal) <= kSteadyPx)
        steady_start = face_sets.size() - n_cal;
    }
    held.push_back(std::move(*f));
  }
  if (!steady_start && face_sets.size() >= n_cal) {
    double best = 1e30;
    for (std::size_t w = 0; w + n_cal <= face_sets.size(); ++w)
      if (const double spread = points_spread(face_sets, w, n_cal); spread < best) best = spread, steady_start = w;
  }
  std::vector<FeaturePointSet> neutral_sets;
  cv::Mat neutral_frame;  // the calibration's first frame: the decoders' texture
  if (steady_start) {
    neutral_sets.assign(face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start),
                        face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start + n_cal));
    neutral_frame = held[face_at[*steady_start]].bgr.clone();
  } else if (!face_sets.empty()) {
    neutral_sets = face_sets;
    neutral_frame = held[face_at.front()].bgr.clone();
  }
  if (held.empty()) return make_error(ErrorCode::unavailable, "the source gave no frames");
  protocol::Calibration& calibration = out.calibration;
  const cv::Size size = held.front().bgr.size();
  const PinholeCamera cam = source.camera().value_or(analysis.camera_for(size));
  calibration.fx = cam.fx();
  calibration.fy = cam.fy();
  calibration.cx = cam.cx();
  calibration.cy = cam.cy();
  calibration.width = static_cast<std::uint16_t>(size.width);
  calibration.height = static_cast<std::uint16_t>(size.height);
  calibration.neutral = median_points(neutral_sets);
  if (o.send_neutral_frame && !neutral_frame.empty()) {
    std::vector<std::uint8_t> jpeg;
    if (cv::imencode(".jpg", neutral_frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, kNeutralJpegQuality}) &&
        jpeg.size() < kMaxNeutralJpegBytes)
      calibration.jpeg = jpeg;
  }
  return out;
}

// --- The control: decoders through the handshake, those ready, their requests. ---
class DecoderRoster {
 public:
  DecoderRoster(const Logger& logger, const std::optional<transport::Endpoint>& group, transport::MediaSender& sender,
                protocol::FrameEncoder& encoder)
      : logger_(logger), group_(group), sender_(sender), encoder_(encoder) {}

  transport::ControlServer::Callbacks callbacks() {
    transport::ControlServer::Callbacks cb;
    cb.on_established = [this](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to) {
      established_.push_back(peer);
      // Multicast: the decoder joins the group (SessionParams name it); no unicast copy, and
      // its key frame once it says it has joined (on_ready).
      if (media_to && !group_) sender_.add_destination(*media_to);
      if (!group_) encoder_.request_key_frame();  // the newcomer starts exact at once
      logger_.log(LogLevel::info, "decoder %s connected, media to %s", peer.to_string().c_str(),
                  group_ ? group_->to_string().c_str() : (media_to ? media_to->to_string().c_str() : "(none)"));
    };
    cb.on_closed = [this](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to,
                          const Error& why) {
      const bool was_decoder = std::find(established_.begin(), established_.end(), peer) != established_.end();
      if (media_to && !group_) sender_.remove_destination(*media_to);
      forget(established_, peer);
      forget(ready_, peer);
      if (was_decoder)
        logger_.log(LogLevel::info, "decoder %s left: %s", peer.to_string().c_str(), why.message.c_str());
      else refused(peer, why);
    };
    cb.on_refused = [this](const transport::Endpoint& peer, const Error& why) { refused(peer, why); };
    cb.on_key_frame_request = [this](const transport::Endpoint&) {
      ++key_requests_;
      encoder_.request_key_frame();
    };
    cb.on_ready = [this](const transport::Endpoint& peer) {
      ready_.push_back(peer);
      if (group_) encoder_.request_key_frame();
      logger_.log(LogLevel::info, "decoder %s ready", peer.to_string().c_str());
    };
    cb.on_report = [this](const transport::Endpoint&, const protocol::ReceiverReport& r) {
      ++reports_;
      last_report_ = r;
    };
    return cb;
  }
  std::size_t connected() const { return established_.size(); }
  // Decoders whose first report said they can receive the stream (--wait-decoders counts these).
  std::size_t ready() const { return ready_.size(); }
  std::uint64_t key_requests() const { return key_requests_; }
  std::uint64_t reports() const { return reports_; }
  const protocol::ReceiverReport& last_report() const { return last_report_; }
  // Control connections that never became a decoder (a failed handshake, a cap, garbage).
  std::uint64_t refused_connections() const { return refused_; }

 private:
  // A connection that never became a session gets a warning, at most one line a second with
  // the count of the others: a flood or a port scan must not flood the log.
  void refused(const transport::Endpoint& peer, const Error& why) {
    ++refused_;
    const auto now = std::chrono::steady_clock::now();
    if (now - refused_logged_at_ < kRefusedLogInterval) {
      ++refused_unlogged_;
      return;
    }
    if (refused_unlogged_ > 0)
      logger_.log(LogLevel::warn, "control connection from %s refused: %s (and %llu more since the last such line)",
                  peer.to_string().c_str(), why.message.c_str(), static_cast<unsigned long long>(refused_unlogged_));
    else
      logger_.log(LogLevel::warn, "control connection from %s refused: %s", peer.to_string().c_str(),
                  why.message.c_str());
    refused_logged_at_ = now;
    refused_unlogged_ = 0;
  }
  static constexpr auto kRefusedLogInterval = std::chrono::seconds(1);

  static void forget(std::vector<transport::Endpoint>& peers, const transport::Endpoint& peer) {
    peers.erase(std::remove(peers.begin(), peers.end(), peer), peers.end());
  }
  const Logger& logger_;
  const std::optional<transport::Endpoint>& group_;
  transport::MediaSender& sender_;
  protocol::FrameEncoder& encoder_;
  std::vector<transport::Endpoint> established_, ready_;
  std::uint64_t key_requests_ = 0, reports_ = 0, refused_ = 0, refused_unlogged_ = 0;
  std::chrono::steady_clock::time_point refused_logged_at_{};
  protocol::ReceiverReport last_report_{};
};

// --- The coding and sending: codec, seal, UDP to every decoder, the recording. ---
// --frames-per-packet N: the coded frames wait until N are there (a key frame starts a
// datagram of its own, so a decoder that lost the stream resumes from one datagram), then
// travel joined in one datagram stamped with the first one's timestamp.
class StreamSender {
 public:
  // The stream's description in band (--describe-every): its fragments, sent before a key
  // frame once `every_us` has passed since the last.
  struct InBand {
    std::vector<std::vector<std::uint8_t>> fragments;
    protocol::SessionNonce nonce{};
    std::int64_t every_us = 0;  // 0: never
    std::int64_t slack_us = 0;  // half a key interval: key frames a little early still carry one
    // The neutral frame's carousel (--carousel-kbps): its fragments one at a time, round and round.
    std::vector<std::vector<std::uint8_t>> carousel;
    std::int64_t carousel_every_us = 0;
  };
  StreamSender(const Logger& logger, protocol::FrameEncoder& encoder, protocol::PacketSealer& sealer,
               transport::MediaSender& sender, transport::ControlServer& server, transport::PcapngWriter* recorder,
               std::optional<protocol::RateController> rate, std::size_t frames_per_packet, InBand in_band)
      : logger_(logger),
        encoder_(encoder),
        sealer_(sealer),
        sender_(sender),
        server_(server),
        recorder_(recorder),
        rate_(rate),
        frames_per_packet_(frames_per_packet),
        in_band_(std::move(in_band)) {}

  // Codes one frame's points (nothing goes out while no decoder is there) and sends when a
  // datagram is full. Returns the JSON lines of the frames whose fate is now known (this
  // one's, or none while it waits; a full datagram's, all of them).
  std::vector<nlohmann::json> send(const FeaturePointSet& points, std::uint32_t ts90k, nlohmann::json line) {
    const protocol::Frame frame{points, ts90k};
    auto e = encoder_.encode(frame);
    if (!e) {
      logger_.log(LogLevel::error, "%s", e.error().message.c_str());
      return {std::move(line)};
    }
    // --rate-kbps: every coded frame counts (the codec's state moves on with no decoder too).
    if (rate_)
      if (auto step = rate_->on_frame(e->bytes.size(), ts90k / double(protocol::kRtpClockHz),
                                      e->type == protocol::FrameType::key)) {
        (void)encoder_.set_quant_step(*step);  // on the grid and in range by construction
        logger_.log(LogLevel::debug, "rate control: %.2f kbit/s measured, step %.4f px from the next key frame",
                    rate_->measured_kbps(), *step);
      }
    line["quant_step_px"] = encoder_.quant_step_px();
    std::vector<nlohmann::json> done;
    if (sender_.destination_count() == 0) {
      done = flush();  // what waited goes; this frame reaches nobody
      done.push_back(std::move(line));
      return done;
    }
    // The state after this frame, for the harness's exactness check (it moves on before the
    // frame leaves).
    line["key"] = e->type == protocol::FrameType::key;
    line["state_hash"] = encoder_.state_hash();
    if (e->type == protocol::FrameType::key) done = flush();
    pending_.push_back(std::move(*e));
    pending_lines_.push_back(std::move(line));
    if (pending_.size() >= frames_per_packet_) {
      auto sent = flush();
      done.insert(done.end(), std::make_move_iterator(sent.begin()), std::make_move_iterator(sent.end()));
    }
    return done;
  }

  // Sends what waits (the run's end, a key frame, the last decoder gone); the lines of the
  // frames it held.
  std::vector<nlohmann::json> flush() {
    std::vector<nlohmann::json> lines = std::move(pending_lines_);
    pending_lines_.clear();
    if (pending_.empty()) return lines;
    const bool key = pending_.front().type == protocol::FrameType::key;
    const auto ts90k = lines.front().at("ts90k").get<std::uint32_t>();  // the first frame's capture time
    auto payload = protocol::join_frames(pending_);
    std::size_t frames = pending_.size();
    pending_.clear();
    if (!payload) {
      logger_.log(LogLevel::error, "%s", payload.error().message.c_str());
      return lines;
    }
    if (key) describe(ts90k);
    auto datagram = sealer_.seal(*payload, ts90k, key);
    server_.set_stream_position(sealer_.next_extended_sequence());
    // The encoder's share of the latency ends as the datagram goes to the kernel: stamped
    // before the call, since the decoder's process may run (and finish the frame) before
    // this one is scheduled again after it.
    const std::int64_t sending_us = now_us();
    auto sent_ok = datagram ? sender_.send(*datagram) : Result<void>(datagram.error());
    // The first failure of a run of them is worth a line (an unreachable group, a decoder
    // gone); the summary counts them all.
    if (!sent_ok && !sending_fails_) logger_.log(LogLevel::warn, "%s", sent_ok.error().message.c_str());
    sending_fails_ = !sent_ok;
    if (!sent_ok) return lines;
    record(*datagram);
    turn_carousel(ts90k);
    sent_ += frames;
    ++datagrams_;
    payload_bytes_ += payload->size();
    wire_bytes_ += datagram->size();
    for (auto& l : lines) {
      l["sent_us"] = sending_us;
      l["sent"] = true;
    }
    return lines;
  }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t datagrams() const { return datagrams_; }
  std::uint64_t payload_bytes() const { return payload_bytes_; }
  std::uint64_t wire_bytes() const { return wire_bytes_; }
  std::uint64_t description_datagrams() const { return description_datagrams_; }
  std::uint64_t description_bytes() const { return description_bytes_; }  // the carousel's too
  std::uint64_t carousel_datagrams() const { return carousel_datagrams_; }

 private:
  // The description's datagrams, when one is due, right before a key frame's: a viewer
  // that has just joined starts with the next datagram. Counted in the wire's bytes.
  void describe(std::uint32_t ts90k) {
    if (in_band_.every_us <= 0 || in_band_.fragments.empty()) return;
    const std::int64_t now = now_us();
    if (last_description_us_ && now - *last_description_us_ < in_band_.every_us - in_band_.slack_us) return;
    last_description_us_ = now;
    for (const auto& f : in_band_.fragments) {
      auto d = sealer_.seal_description(f, ts90k, in_band_.nonce);
      if (!d) {
        logger_.log(LogLevel::error, "%s", d.error().message.c_str());
        return;
      }
      server_.set_stream_position(sealer_.next_extended_sequence());
      if (!sender_.send(*d)) return;  // the frame's own send will say why
      record(*d);
      ++datagrams_;
      ++description_datagrams_;
      wire_bytes_ += d->size();
      description_bytes_ += d->size();
    }
  }
  // The carousel's next fragment, when due (after a frame's datagram: it never delays one).
  void turn_carousel(std::uint32_t ts90k) {
    if (in_band_.carousel.empty()) return;
    const std::int64_t now = now_us();
    if (carousel_due_us_ && now < *carousel_due_us_) return;
    carousel_due_us_ = now + in_band_.carousel_every_us;
    auto d = sealer_.seal_description(in_band_.carousel[carousel_next_], ts90k, in_band_.nonce);
    if (!d) return;
    carousel_next_ = (carousel_next_ + 1) % in_band_.carousel.size();
    server_.set_stream_position(sealer_.next_extended_sequence());
    if (!sender_.send(*d)) return;
    record(*d);
    ++datagrams_;
    ++carousel_datagrams_;
    wire_bytes_ += d->size();
    description_bytes_ += d->size();
  }
  void record(const std::vector<std::uint8_t>& datagram) {
    if (!recorder_) return;
    const auto wall =
        std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch());
    for (const auto& to : sender_.destinations())
      (void)recorder_->write_udp(wall.count(), sender_.local_endpoint(), to, datagram);
  }

  const Logger& logger_;
  protocol::FrameEncoder& encoder_;
  protocol::PacketSealer& sealer_;
  transport::MediaSender& sender_;
  transport::ControlServer& server_;
  transport::PcapngWriter* recorder_;
  std::optional<protocol::RateController> rate_;  // --rate-kbps
  std::size_t frames_per_packet_;
  std::vector<protocol::EncodedFrame> pending_;
  std::vector<nlohmann::json> pending_lines_;  // their JSON lines, each with its ts90k
  bool sending_fails_ = false;                 // the last send failed
  InBand in_band_;
  std::optional<std::int64_t> last_description_us_, carousel_due_us_;
  std::size_t carousel_next_ = 0;
  std::uint64_t carousel_datagrams_ = 0;
  std::uint64_t sent_ = 0, datagrams_ = 0, payload_bytes_ = 0, wire_bytes_ = 0, description_datagrams_ = 0,
                description_bytes_ = 0;
};

// The synthetic camera's truth for a frame's JSON line (--truth-out).
void add_truth(const CapturedFrame& f, nlohmann::json& line) {
  if (!f.truth) return;
  double yaw, pitch, roll;
  f.truth->pose.to_euler_deg(yaw, pitch, roll);
  const auto& t = f.truth->pose.head_to_camera.translation;
  line["truth"]["pose"] = {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
  for (const auto& row : param_table()) line["truth"]["params"][std::string(row.name)] = f.truth->params[row.id];
  line["truth"]["points"] = to_json(f.truth->points, "")["points"];
}

// The session every decoder is told of: a fresh SSRC and nonce, the codec's settings, the
// multicast group if any, the calibration.
transport::ControlServer::Config session_config(const EncoderOptions& o, const NetworkSetup& net,
                                                const protocol::Calibration& calibration) {
  transport::ControlServer::Config cfg;
  cfg.listen = net.listen;
  cfg.psk = net.psk;
  cfg.nonce = protocol::random_session_nonce();
  cfg.params.ssrc = protocol::random_u32();
  cfg.params.quant_step_64 = static_cast<std::uint16_t>(std::lround(o.quant_step * 64));
  cfg.params.key_interval_ms = static_cast<std::uint32_t>(std::lround(o.key_interval_s * 1000));
  cfg.params.secure = net.psk.has_value();
  cfg.params.profile = o.profile;
  cfg.params.tag_bytes = static_cast<std::uint8_t>(o.tag_bits / 8);
  cfg.calibration = calibration;
  if (net.group) {
    cfg.params.multicast_group = net.group->address.to_string();
    cfg.params.media_port = net.group->port;
  }
  return cfg;
}

// --record FILE: a pcapng of every datagram sent, the session described in its header, with
// the extended sequence number of the first one (`next_extended`).
Result<std::unique_ptr<transport::PcapngWriter>> open_recording(const std::string& path,
                                                                const transport::ControlServer::Config& cfg,
                                                                std::uint64_t next_extended) {
  transport::SessionDescription sd;
  sd.ssrc = cfg.params.ssrc;
  sd.payload_type = cfg.params.payload_type;
  sd.secure = cfg.params.secure;
  sd.encoder_nonce = cfg.nonce;
  sd.camera = cfg.calibration;
  sd.stream_position = next_extended;
  sd.profile = cfg.params.profile;
  sd.tag_bytes = cfg.params.tag_bytes;
  return transport::PcapngWriter::create(path, transport::describe_session(sd));
}

// --- The loop: capture, analysis, coding and sending, each frame, until the source ends,
// the frame limit or a signal (`stopping`). ---
struct LoopCounters {
  std::uint64_t captured = 0, analyzed = 0, unreadable = 0, not_searched = 0, by_fallback = 0;
  double seconds = 0;
};

struct LoopContext {
  const EncoderOptions& o;
  const Logger& logger;
  FrameSource& source;
  std::vector<CapturedFrame>& held;  // the calibration's frames, streamed first unless live
  AnalysisStage& analysis;
  StreamSender& stream;
  const DecoderRoster& roster;
  asio::io_context& io;
  std::ofstream& truth_out;
  double fps;
  bool pace;
  const bool& stopping;
};

LoopCounters run_frames(const LoopContext& c) {
  const EncoderOptions& o = c.o;
  const Logger& logger = c.logger;
  LoopCounters n;
  const long limit = o.frames_given ? o.frames : -1;
  FaceSearchPacer pacer(o.no_face_skip);
  const auto start = Clock::now();
  auto last_stats = start;
  std::uint64_t bytes_at_stats = 0, frames_at_stats = 0;
  std::size_t held_at = c.source.live() ? c.held.size() : 0;
  PointSetFilter smoother;
  // A run of failed reads (a camera unplugged and looked for again) logs each new message
  // once, and the frame that ends it says how long it lasted. --frames counts frames read.
  std::string last_failure;
  std::uint64_t failed_run = 0;
  auto failed_since = Clock::now();
  std::int64_t ticks = 0;  // frames paced (read or not)
  while (!c.stopping && (limit < 0 || n.captured < static_cast<std::uint64_t>(limit))) {
    Result<CapturedFrame> f =
        held_at < c.held.size() ? Result<CapturedFrame>(std::move(c.held[held_at++])) : c.source.next();
    const std::int64_t capture_us = now_us();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      ++n.unreadable;
      if (failed_run++ == 0) failed_since = Clock::now();
      if (f.error().message != last_failure) logger.log(LogLevel::warn, "%s", f.error().message.c_str());
      last_failure = f.error().message;
      c.io.poll();
      ++ticks;
      continue;
    }
    if (failed_run > 0)
      logger.log(LogLevel::info, "frames again from %s after %llu failed reads in %.1f s",
                 c.source.description().c_str(), static_cast<unsigned long long>(failed_run),
                 std::chrono::duration<double>(Clock::now() - failed_since).count());
    failed_run = 0;
    last_failure.clear();
    ++n.captured;
    // The RTP timestamp is the capture time on the 90 kHz clock (monotonic, so a harness on
    // the same machine can measure latency).
    const auto ts90k = static_cast<std::uint32_t>((capture_us * 9 / 100) & 0xffffffffu);
    Result<FeaturePointSet> a = make_error(ErrorCode::no_face, "no face: not searched (--no-face-skip)");
    if (pacer.search_this_frame()) {
      a = c.analysis.analyze(*f);
      pacer.searched(a.ok());
    } else {
      ++n.not_searched;
    }
    // --smooth: the One Euro filter on the points, by the frame's own capture time; a frame
    // without a face restarts it.
    if (o.smooth) {
      if (a) *a = smoother.filter(*a, f->timestamp_us * 1e-6);
      else smoother.reset();
    }
    nlohmann::json line = {{"ts90k", ts90k}, {"capture_us", capture_us}, {"index", f->index}};
    if (a) {
      ++n.analyzed;
      if (c.analysis.from_fallback()) {
        ++n.by_fallback;
        line["from_fallback"] = true;
      }
      line["points"] = to_json(*a, "")["points"];
      if (c.truth_out) add_truth(*f, line);
      for (const auto& done : c.stream.send(*a, ts90k, std::move(line)))
        if (c.truth_out) c.truth_out << done.dump() << "\n";
    } else {
      line["error"] = a.error().message;
      if (c.truth_out) {
        add_truth(*f, line);
        c.truth_out << line.dump() << "\n";
      }
    }
    c.io.poll();
    const double dt = std::chrono::duration<double>(Clock::now() - last_stats).count();
    if (o.stats_interval_s > 0 && dt >= o.stats_interval_s) {
      logger.log(LogLevel::info, "%.1f fps, %.2f kbit/s payload, %d decoders, loss reported %d",
                 (n.captured - frames_at_stats) / dt, (c.stream.payload_bytes() - bytes_at_stats) * 8 / dt / 1000,
                 static_cast<int>(c.roster.connected()), c.roster.last_report().cumulative_lost);
      last_stats = Clock::now();
      bytes_at_stats = c.stream.payload_bytes();
      frames_at_stats = n.captured;
    }
    ++ticks;
    if (c.pace)
      std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<std::int64_t>(ticks * 1e6 / c.fps)));
  }
  n.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return n;
}

// The run's summary line (the log's last, and --truth-out's).
nlohmann::json summary_of(const LoopCounters& n, const StreamSender& stream, const transport::MediaSender& sender,
                          const DecoderRoster& roster, double fps) {
  return {{"kind", "summary"},
          {"captured", n.captured},
          {"analyzed", n.analyzed},
          {"not_searched", n.not_searched},
          {"by_fallback", n.by_fallback},
          {"sent", stream.sent()},
          {"datagrams", stream.datagrams()},
          {"send_errors", sender.send_errors()},
          {"unreadable", n.unreadable},
          {"payload_bytes", stream.payload_bytes()},
          {"wire_bytes", stream.wire_bytes()},
          {"description_datagrams", stream.description_datagrams()},
          {"description_bytes", stream.description_bytes()},
          {"carousel_datagrams", stream.carousel_datagrams()},
          {"seconds", n.seconds},
          {"key_requests", roster.key_requests()},
          {"reports", roster.reports()},
          {"control_refused", roster.refused_connections()},
          {"fps", fps}};
}

}  // namespace

int run_capture_pipeline(const EncoderOptions& o) {
  const Logger logger("mbasic-encoder",
                      parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  int code = 0;
  auto net = network_setup(o, code);
  if (!net) return fail(net.error(), code);
  protocol::CodecSettings codec;
  codec.quant_step_px = o.quant_step;
  codec.rd_lambda = o.rd_lambda;
  codec.version = o.codec_version;
  codec.key_interval_s = o.key_interval_s;
  codec.profile = o.profile;
  auto encoder = protocol::FrameEncoder::create(codec);
  if (!encoder) return fail(encoder.error(), 2);

  auto source = open_source(o.source, source_options(o));
  if (!source) return fail(source.error(), source.error().code == ErrorCode::unavailable ? 8 : 7);
  auto analysis = AnalysisStage::create(o);
  if (!analysis) return fail(analysis.error(), 7);
  std::ofstream truth_out;
  if (!o.truth_out.empty()) {
    truth_out.open(o.truth_out);
    if (!truth_out) return fail(make_error(ErrorCode::io_error, "cannot write " + o.truth_out), 6);
  }
  const double fps = (*source)->fps() > 0 ? (*source)->fps() : o.fps;
  const bool pace = !o.no_pace && (o.source.rfind("synthetic", 0) == 0 || o.source.rfind("file:", 0) == 0 ||
                                   o.source.rfind("images:", 0) == 0);
  auto calibrated = calibrate(**source, *analysis, o);
  if (!calibrated) return fail(calibrated.error(), 8);
  std::vector<CapturedFrame>& held = calibrated->held;
  analysis->reset();
  // A file or the synthetic camera streams its calibration frames too (they are the start of
  // its content); a camera's are stale by the time decoders are there: it streams live.
  logger.log(LogLevel::info, "calibrated on %zu frames%s", held.size(),
             (*source)->live() ? "; a camera: streaming from its next frame" : "; they are streamed first");

  asio::io_context io;
  const transport::ControlServer::Config cfg = session_config(o, *net, calibrated->calibration);
  const std::uint32_t ssrc = cfg.params.ssrc;
  const auto& group = net->group;
  auto sender = transport::MediaSender::open(io, group.value_or(net->listen), o.multicast_ttl, net->group_interface);
  if (!sender) return fail(sender.error(), 9);
  if (group) sender->add_destination(*group);
  for (const auto& to : net->send_to) sender->add_destination(to);
  DecoderRoster roster(logger, group, *sender, *encoder);
  auto server = transport::ControlServer::start(io, cfg, roster.callbacks());
  if (!server) return fail(server.error(), 9);
  logger.log(LogLevel::info, "%s, control on %s, ssrc %08x, %s, media %s", (*source)->description().c_str(),
             (*server)->local_endpoint().to_string().c_str(), ssrc, net->psk ? "authenticated" : "unauthenticated",
             (group ? "to multicast group " + group->to_string() : std::string("unicast to each decoder"))
                 .append(net->send_to.empty() ? "" : " and to --send-to")
                 .c_str());
  protocol::PacketSealer sealer(
      cfg.params.secure ? std::optional<protocol::Key>(protocol::derive_media_key(*net->psk, cfg.nonce, ssrc))
                        : std::nullopt,
      ssrc, o.first_sequence.value_or(protocol::random_u32() & 0xFFFFu), cfg.params.payload_type, cfg.params.tag_bytes);
  // Decoders learn where the stream is from the control channel (StreamPosition): after an
  // outage longer than a sequence cycle, or joining a stream past its first.
  (*server)->set_stream_position(sealer.next_extended_sequence());

  std::unique_ptr<transport::PcapngWriter> recorder;
  if (!o.record.empty()) {
    auto w = open_recording(o.record, cfg, sealer.next_extended_sequence());
    if (!w) return fail(w.error(), 6);
    recorder = std::move(*w);
  }
  std::optional<protocol::RateController> rate;
  if (o.rate_kbps > 0) {
    protocol::RateControlSettings rs;
    rs.target_kbps = o.rate_kbps;
    auto rc = protocol::RateController::create(rs, o.quant_step);
    if (!rc) return fail(rc.error(), 2);
    rate = *rc;
  }
  StreamSender::InBand in_band;
  const double describe_every_s =
      o.describe_every_s >= 0 ? o.describe_every_s : (net->send_to.empty() ? 0.0 : o.key_interval_s);
  if (describe_every_s > 0) {
    auto fragments = protocol::fragment_description(protocol::serialize_description({cfg.params, cfg.calibration}),
                                                    protocol::DescriptionKind::session, 1);
    if (!fragments) return fail(fragments.error(), 2);
    in_band.fragments = std::move(*fragments);
    in_band.every_us = static_cast<std::int64_t>(describe_every_s * 1e6);
    in_band.slack_us = static_cast<std::int64_t>(o.key_interval_s * 1e6 / 2);
  }
  in_band.nonce = cfg.nonce;
  if (o.carousel_kbps > 0) {
    auto carousel = cfg.calibration.jpeg.empty()
                        ? Result<std::vector<std::vector<std::uint8_t>>>(make_error(
                              ErrorCode::unavailable,
                              "there is no neutral frame (--no-neutral-frame, or no face in the calibration)"))
                        : protocol::fragment_description(protocol::serialize_neutral_frame(cfg.calibration),
                                                         protocol::DescriptionKind::neutral_frame, 1);
    if (carousel) {
      in_band.carousel = std::move(*carousel);
      // A datagram's bits at the rate asked: the time between two fragments.
      in_band.carousel_every_us =
          static_cast<std::int64_t>(protocol::kMaxDatagramBytes * 8 / (o.carousel_kbps * 1000) * 1e6);
      logger.log(LogLevel::info, "neutral frame in band: %zu fragments, one every %.2f s (%.1f s a round)",
                 in_band.carousel.size(), in_band.carousel_every_us / 1e6,
                 in_band.carousel.size() * in_band.carousel_every_us / 1e6);
    } else {
      logger.log(LogLevel::warn, "no neutral frame in band: %s", carousel.error().message.c_str());
    }
  }
  StreamSender stream(logger, *encoder, sealer, *sender, **server, recorder.get(), rate,
                      static_cast<std::size_t>(o.frames_per_packet), std::move(in_band));

  bool stopping = false;
  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) stopping = true;
  });
  // Not the handshake's end: a decoder joins a multicast group only when the session
  // parameters arrive, and the first (key) frame could miss it.
  while (!stopping && static_cast<int>(roster.ready()) < o.wait_decoders) io.run_for(std::chrono::milliseconds(20));

  const LoopCounters n =
      run_frames({o, logger, **source, held, *analysis, stream, roster, io, truth_out, fps, pace, stopping});
  for (const auto& done : stream.flush())
    if (truth_out) truth_out << done.dump() << "\n";
  // Tell the decoders the session is over, and give the goodbyes a moment to leave.
  (*server)->stop();
  io.run_for(std::chrono::milliseconds(100));
  const nlohmann::json summary = summary_of(n, stream, *sender, roster, fps);
  if (truth_out) truth_out << summary.dump() << "\n";
  logger.log(LogLevel::info, "%s", summary.dump().c_str());
  return 0;
}

}  // namespace mbasic::encoder
