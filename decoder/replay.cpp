// mbasic-decoder --replay CAPTURE: a pcap or pcapng file instead of the network. The session
// (SSRC, camera, the encoder's nonce for the media key) comes from the capture itself: the
// section comment that --record writes, or the control channel's TCP stream when the capture
// holds it (tshark -i lo -f "udp port M or tcp port C"). Everything valid before damage in
// the file is used, then a clear error.
#include "daemon.hpp"

#include <chrono>
#include <cstdio>
#include <map>
#include <thread>

#include "mbasic/common/log.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/capture.hpp"
#include "playout.hpp"

namespace mbasic::decoder {
namespace {

int fail(const Error& e, int code) { return report_failure(e, code); }

// One direction of a TCP connection, reassembled in order (a capture on one host has no
// loss; a gap ends what can be read of that direction).
struct Flow {
  std::optional<std::uint32_t> next_seq;
  protocol::ControlFramer framer{protocol::ControlLimits{}};
  bool broken = false;
  std::optional<protocol::SessionNonce> hello_nonce;
};

struct SessionSeen {
  std::optional<protocol::SessionParams> params;
  std::optional<protocol::Calibration> calibration;
  std::optional<protocol::SessionNonce> encoder_nonce;
  std::optional<protocol::StreamPosition> position;  // the last one heard
};

}  // namespace

// Long: the capture's set-up, its loop and the summary; not yet split into stages as daemon.cpp
// is (it shares Playout with it).
int run_replay(const DecoderOptions& o) {
  const Logger logger("mbasic-decoder",
                      parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  const DaemonOptions& d = o.daemon;
  std::optional<protocol::Key> psk;
  if (!d.key_file.empty()) {
    auto k = protocol::load_key_file(d.key_file);
    if (!k) return fail(k.error(), 10);
    psk = *k;
  }
  auto reader = transport::CaptureReader::open(d.replay);
  if (!reader) return fail(reader.error(), 12);
  int setup_code = 0;
  auto playout = Playout::create(o, setup_code);
  if (!playout) return fail(playout.error(), setup_code);
  Playout& play = **playout;

  std::optional<transport::SessionDescription> described;
  if (!(*reader)->comment().empty()) {
    if (auto s = transport::parse_session_description((*reader)->comment())) described = *s;
  }
  std::map<std::string, Flow> flows;
  SessionSeen seen;
  std::uint32_t started_ssrc = 0;
  bool started = false;
  std::uint64_t malformed_frames = 0;
  int exit_code = 0;

  auto start = [&](std::uint32_t ssrc, std::uint8_t pt, PointProfile profile, std::size_t tag_bytes, bool secure,
                   const protocol::SessionNonce& nonce, const protocol::Calibration& cam) -> bool {
    std::optional<protocol::Key> media_key;
    if (secure) {
      if (!psk) {
        logger.log(LogLevel::error, "the captured stream is sealed: replay it with --key");
        exit_code = 10;
        return false;
      }
      media_key = protocol::derive_media_key(*psk, nonce, ssrc);
    }
    int code = 0;
    if (auto ok = play.start_session(ssrc, pt, profile, cam, media_key, code, tag_bytes); !ok) {
      logger.log(LogLevel::error, "%s", ok.error().message.c_str());
      exit_code = code;
      return false;
    }
    started = true;
    started_ssrc = ssrc;
    logger.log(LogLevel::info, "replaying session ssrc %08x (%s)", ssrc, secure ? "authenticated" : "unauthenticated");
    return true;
  };

  const auto wall0 = std::chrono::steady_clock::now();
  std::optional<std::int64_t> t0;
  Error damage{ErrorCode::io_error, {}};
  bool damaged = false;
  for (;;) {
    auto f = (*reader)->next();
    if (!f) {
      damage = f.error();
      damaged = true;
      break;
    }
    if (!*f) break;
    const transport::CapturedFrame& frame = **f;
    auto pkt = transport::decode_captured_frame((*reader)->link_type(), frame.bytes);
    if (!pkt) {
      ++malformed_frames;
      continue;
    }
    if (!*pkt) continue;
    const transport::TransportPacket& p = **pkt;
    if (p.protocol == transport::TransportPacket::Protocol::tcp) {
      Flow& flow = flows[p.from.to_string() + ">" + p.to.to_string()];
      if (p.tcp_syn) {
        flow = Flow{};
        flow.next_seq = p.tcp_sequence + 1;
        continue;
      }
      if (flow.broken || p.payload.empty()) continue;
      if (!flow.next_seq) flow.next_seq = p.tcp_sequence;  // the capture began mid-connection
      if (p.tcp_sequence != *flow.next_seq) {
        if (static_cast<std::int32_t>(p.tcp_sequence - *flow.next_seq) > 0) flow.broken = true;  // a gap
        continue;                                                                                // or a retransmission
      }
      flow.next_seq = *flow.next_seq + static_cast<std::uint32_t>(p.payload.size());
      flow.framer.feed(p.payload);
      for (;;) {
        auto m = flow.framer.next();
        if (!m) {
          flow.broken = true;  // not our control protocol
          break;
        }
        if (!*m) break;
        if (auto* h = std::get_if<protocol::Hello>(&**m)) flow.hello_nonce = h->nonce;
        if (auto* sp = std::get_if<protocol::SessionParams>(&**m)) {
          seen.params = *sp;
          seen.encoder_nonce = flow.hello_nonce;  // the side that sends SessionParams is the encoder
        }
        if (auto* c = std::get_if<protocol::Calibration>(&**m)) seen.calibration = *c;
        // The stream's place, as the live decoder heard it (with the session, and after reports).
        if (auto* sp = std::get_if<protocol::StreamPosition>(&**m)) {
          seen.position = *sp;
          if (started && sp->ssrc == started_ssrc) play.set_stream_position(sp->next_extended_sequence);
        }
      }
      if (seen.params && seen.calibration && seen.encoder_nonce && (!started || seen.params->ssrc != started_ssrc)) {
        if (!start(seen.params->ssrc, seen.params->payload_type, seen.params->profile, seen.params->tag_bytes,
                   seen.params->secure, *seen.encoder_nonce, *seen.calibration))
          break;
        if (seen.position && seen.position->ssrc == started_ssrc)
          play.set_stream_position(seen.position->next_extended_sequence);
      }
      continue;
    }
    if (d.replay_port && p.to.port != d.replay_port) continue;
    auto rtp = protocol::parse_rtp_header(p.payload);
    if (!rtp) continue;  // not RTP: another protocol on the wire
    if (!started && described && rtp->ssrc == described->ssrc) {
      if (!start(described->ssrc, described->payload_type, described->profile, described->tag_bytes, described->secure,
                 described->encoder_nonce, described->camera))
        break;
      if (described->stream_position) play.set_stream_position(*described->stream_position);
    }
    if (!started || rtp->ssrc != started_ssrc) continue;
    if (!d.replay_fast) {
      if (!t0) t0 = frame.time_us;
      std::this_thread::sleep_until(wall0 + std::chrono::microseconds(frame.time_us - *t0));
    }
    // The capture's clock drives the jitter buffer (and a joined datagram's later frames), so
    // a replay waits as the live decoder did.
    (void)play.on_tick(frame.time_us);
    (void)play.on_datagram(p.payload, frame.time_us);
    if (d.frames > 0 && static_cast<long>(play.counters().decoded) >= d.frames) break;
  }
  (void)play.flush();
  play.write_summary();
  nlohmann::json summary = play.summary();
  summary["capture_frames"] = (*reader)->frames_read();
  summary["malformed_frames"] = malformed_frames;
  logger.log(LogLevel::info, "%s", summary.dump().c_str());
  if (exit_code) return exit_code;
  if (damaged)
    return fail(make_error(damage.code, d.replay + ": " + damage.message + " (everything before it was decoded)"), 12);
  if (!started)
    return fail(
        make_error(ErrorCode::not_found, d.replay + ": no mbasic session in the capture (capture the control port too, "
                                                    "or record with --record)"),
        12);
  return 0;
}

}  // namespace mbasic::decoder
