// mbasic-decoder --replay CAPTURE: a pcap or pcapng file instead of the network. The session
// (SSRC, camera, the encoder's nonce for the media key) comes from the capture itself: the
// section comment that --record writes, the control channel's TCP stream when the capture
// holds it (tshark -i lo -f "udp port M or tcp port C"), or with --in-band the stream's own
// descriptions. Everything valid before damage in the file is used, then a clear error.
//
// As the live daemon, stages: the set-up (key, capture, playout); the session, from the
// capture's description or its control stream (ControlFlows); the datagrams, at their capture
// times (the capture's clock drives the playout's jitter buffer); the summary.
#include <chrono>
#include <map>
#include <thread>

#include "daemon.hpp"
#include "mbasic/common/log.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/capture.hpp"
#include "playout.hpp"

namespace mbasic::decoder {
namespace {

// What the capture's control channel said, reassembled from its TCP segments: each direction
// in order (a capture on one host has no loss; a gap ends what can be read of that direction).
class ControlFlows {
 public:
  struct Seen {
    std::optional<protocol::SessionParams> params;
    std::optional<protocol::Calibration> calibration;
    std::optional<protocol::SessionNonce> encoder_nonce;
    std::optional<protocol::StreamPosition> position;  // the last one heard
  };
  // A TCP segment; true when it told a stream position (position() is then the new one).
  bool add(const transport::TransportPacket& p) {
    Flow& flow = flows_[p.from.to_string() + ">" + p.to.to_string()];
    if (p.tcp_syn) {
      flow = Flow{};
      flow.next_seq = p.tcp_sequence + 1;
      return false;
    }
    if (flow.broken || p.payload.empty()) return false;
    if (!flow.next_seq) flow.next_seq = p.tcp_sequence;  // the capture began mid-connection
    if (p.tcp_sequence != *flow.next_seq) {
      if (static_cast<std::int32_t>(p.tcp_sequence - *flow.next_seq) > 0) flow.broken = true;  // a gap
      return false;                                                                            // or a retransmission
    }
    flow.next_seq = *flow.next_seq + static_cast<std::uint32_t>(p.payload.size());
    flow.framer.feed(p.payload);
    bool position = false;
    for (;;) {
      auto m = flow.framer.next();
      if (!m) {
        flow.broken = true;  // not our control protocol
        break;
      }
      if (!*m) break;
      if (auto* h = std::get_if<protocol::Hello>(&**m)) flow.hello_nonce = h->nonce;
      if (auto* sp = std::get_if<protocol::SessionParams>(&**m)) {
        seen_.params = *sp;
        seen_.encoder_nonce = flow.hello_nonce;  // the side that sends SessionParams is the encoder
      }
      if (auto* c = std::get_if<protocol::Calibration>(&**m)) seen_.calibration = *c;
      // The stream's place, as the live decoder heard it (with the session, and after reports).
      if (auto* sp = std::get_if<protocol::StreamPosition>(&**m)) seen_.position = *sp, position = true;
    }
    return position;
  }
  const Seen& seen() const noexcept { return seen_; }
  bool session_known() const noexcept { return seen_.params && seen_.calibration && seen_.encoder_nonce; }

 private:
  struct Flow {
    std::optional<std::uint32_t> next_seq;
    protocol::ControlFramer framer{protocol::ControlLimits{}};
    bool broken = false;
    std::optional<protocol::SessionNonce> hello_nonce;
  };
  std::map<std::string, Flow> flows_;
  Seen seen_;
};

class Replay {
 public:
  Replay(const DecoderOptions& o, const Logger& logger, std::optional<protocol::Key> psk, Playout& play)
      : d_(o.daemon), logger_(logger), psk_(std::move(psk)), play_(play) {}

  // One captured frame; false once the replay ends (the frame limit, or a session that failed:
  // exit_code()).
  bool on_frame(int link_type, const transport::CapturedFrame& frame, const transport::SessionDescription* described) {
    auto pkt = transport::decode_captured_frame(link_type, frame.bytes);
    if (!pkt) {
      ++malformed_frames_;
      return true;
    }
    if (!*pkt) return true;
    const transport::TransportPacket& p = **pkt;
    if (d_.in_band) return in_band(frame, p);
    if (p.protocol == transport::TransportPacket::Protocol::tcp) return control(p);
    if (d_.replay_port && p.to.port != d_.replay_port) return true;
    auto rtp = protocol::parse_rtp_header(p.payload);
    if (!rtp) return true;  // not RTP: another protocol on the wire
    if (!started_ && described && rtp->ssrc == described->ssrc) {
      if (!start(described->ssrc, described->payload_type, described->profile, described->tag_bytes, described->secure,
                 described->encoder_nonce, described->camera))
        return false;
      if (described->stream_position) play_.set_stream_position(*described->stream_position);
    }
    if (!started_ || rtp->ssrc != started_ssrc_) return true;
    return play(frame, p.payload);
  }

  bool started() const noexcept { return started_; }
  int exit_code() const noexcept { return exit_code_; }
  std::uint64_t malformed_frames() const noexcept { return malformed_frames_; }

 private:
  // --- The session from the control stream: a new one (another SSRC) replaces the last. ---
  bool control(const transport::TransportPacket& p) {
    if (flows_.add(p) && started_ && flows_.seen().position->ssrc == started_ssrc_)
      play_.set_stream_position(flows_.seen().position->next_extended_sequence);
    const auto& seen = flows_.seen();
    if (flows_.session_known() && (!started_ || seen.params->ssrc != started_ssrc_)) {
      if (!start(seen.params->ssrc, seen.params->payload_type, seen.params->profile, seen.params->tag_bytes,
                 seen.params->secure, *seen.encoder_nonce, *seen.calibration))
        return false;
      if (seen.position && seen.position->ssrc == started_ssrc_)
        play_.set_stream_position(seen.position->next_extended_sequence);
    }
    return true;
  }

  bool start(std::uint32_t ssrc, std::uint8_t pt, PointProfile profile, std::size_t tag_bytes, bool secure,
             const protocol::SessionNonce& nonce, const protocol::Calibration& cam) {
    StreamSession session;
    session.ssrc = ssrc;
    session.payload_type = pt;
    session.profile = profile;
    session.tag_bytes = tag_bytes;
    session.calibration = cam;
    if (secure) {
      if (!psk_) {
        logger_.log(LogLevel::error, "the captured stream is sealed: replay it with --key");
        exit_code_ = 10;
        return false;
      }
      session.media_key = protocol::derive_media_key(*psk_, nonce, ssrc);
    }
    if (auto ok = play_.start_session(session, exit_code_); !ok) {
      logger_.log(LogLevel::error, "%s", ok.error().message.c_str());
      return false;
    }
    started_ = true;
    started_ssrc_ = ssrc;
    logger_.log(LogLevel::info, "replaying session ssrc %08x (%s)", ssrc, secure ? "authenticated" : "unauthenticated");
    return true;
  }

  // --- In band: every UDP datagram goes to the playout, whose descriptions start sessions. ---
  bool in_band(const transport::CapturedFrame& frame, const transport::TransportPacket& p) {
    if (p.protocol != transport::TransportPacket::Protocol::udp || (d_.replay_port && p.to.port != d_.replay_port))
      return true;
    const bool more = play(frame, p.payload);
    if (const auto& failed = play_.failure()) {
      logger_.log(LogLevel::error, "%s", failed->second.message.c_str());
      exit_code_ = failed->first;
      return false;
    }
    started_ = started_ || play_.in_session();
    return more;
  }

  // --- A datagram at its capture time (or at once, --replay-fast): the capture's clock drives
  // the jitter buffer (and a joined datagram's later frames), so a replay waits as the live
  // decoder did. ---
  bool play(const transport::CapturedFrame& frame, std::span<const std::uint8_t> datagram) {
    if (!d_.replay_fast) {
      if (!t0_) t0_ = frame.time_us;
      std::this_thread::sleep_until(wall0_ + std::chrono::microseconds(frame.time_us - *t0_));
    }
    (void)play_.on_tick(frame.time_us);
    (void)play_.on_datagram(datagram, frame.time_us);
    return !(d_.frames > 0 && static_cast<long>(play_.counters().stream.decoded) >= d_.frames);
  }

  const DaemonOptions& d_;
  const Logger& logger_;
  const std::optional<protocol::Key> psk_;
  Playout& play_;
  ControlFlows flows_;
  bool started_ = false;
  std::uint32_t started_ssrc_ = 0;
  std::uint64_t malformed_frames_ = 0;
  int exit_code_ = 0;
  const std::chrono::steady_clock::time_point wall0_ = std::chrono::steady_clock::now();
  std::optional<std::int64_t> t0_;
};

}  // namespace

int run_replay(const DecoderOptions& o) {
  const Logger logger("mbasic-decoder",
                      parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  const DaemonOptions& d = o.daemon;
  // The set-up: the key, the capture, the playout.
  std::optional<protocol::Key> psk;
  if (!d.key_file.empty()) {
    auto k = protocol::load_key_file(d.key_file);
    if (!k) return fail(k.error(), 10);
    psk = *k;
  }
  auto reader = transport::CaptureReader::open(d.replay);
  if (!reader) return fail(reader.error(), 12);
  int setup_code = 0;
  auto playout = Playout::create(o, psk, setup_code);
  if (!playout) return fail(playout.error(), setup_code);
  std::optional<transport::SessionDescription> described;  // --record's, in the section comment
  if (!(*reader)->comment().empty())
    if (auto s = transport::parse_session_description((*reader)->comment())) described = *s;

  // The frames, until the capture ends, its damage, the frame limit or a failed session.
  Replay replay(o, logger, psk, **playout);
  std::optional<Error> damage;
  for (;;) {
    auto f = (*reader)->next();
    if (!f) {
      damage = f.error();
      break;
    }
    if (!*f || !replay.on_frame((*reader)->link_type(), **f, described ? &*described : nullptr)) break;
  }

  // The summary.
  (void)(*playout)->flush();
  (*playout)->write_summary();
  nlohmann::json summary = (*playout)->summary();
  summary["capture_frames"] = (*reader)->frames_read();
  summary["malformed_frames"] = replay.malformed_frames();
  logger.log(LogLevel::info, "%s", summary.dump().c_str());
  if (replay.exit_code()) return replay.exit_code();
  if (damage)
    return fail(make_error(damage->code, d.replay + ": " + damage->message + " (everything before it was decoded)"),
                12);
  if (!replay.started())
    return fail(make_error(ErrorCode::not_found,
                           d.replay + ": no mbasic session in the capture (capture the control port too, "
                                      "record with --record, or --in-band for a stream that describes itself)"),
                12);
  return 0;
}

}  // namespace mbasic::decoder
