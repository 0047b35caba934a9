#include "mbasic/decoder/stream_player.hpp"

#include <algorithm>
#include <utility>

namespace mbasic::decoder {

using O = StreamOutcome;

Result<void> StreamPlayer::start_session(const StreamSession& session) { return begin(session, std::nullopt); }

Result<void> StreamPlayer::begin(const StreamSession& s, std::optional<std::uint64_t> next_expected) {
  const auto& c = s.calibration;
  auto cam = PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  if (!cam) return make_error(cam.error().code, "the encoder's calibration is unusable: " + cam.error().message);
  if (auto ok = sink_.on_session(s, *cam); !ok) return ok.error();
  session_ = s;
  camera_ = *cam;
  opener_.emplace(s.media_key, s.ssrc, s.payload_type, s.tag_bytes);
  frame_decoder_ = protocol::FrameDecoder{protocol::CodecLimits{}, s.profile};
  pipeline_.emplace(face_, *camera_);
  // The analyzer's neutral face: its constant differences from the model are not expression.
  if (c.neutral.core_complete()) (void)pipeline_->calibrate(c.neutral);
  reorder_.reset(settings_.playout_delay_us);
  if (next_expected) {
    // Its next datagram is the stream's next: a place even past the first sequence cycle.
    opener_->set_stream_position(*next_expected);
    reorder_.start_at(*next_expected);
  }
  queued_.clear();
  carousel_.reset();
  assembler_.reset();
  last_ts_.reset();
  time_s_ = 0;
  latest_.reset();
  deformed_ = false;
  ++n_.sessions;
  return {};
}

void StreamPlayer::set_key(std::optional<protocol::Key> psk) {
  settings_.psk = std::move(psk);
  opener_.reset();
  assembler_.reset();
}

void StreamPlayer::set_stream_position(std::uint64_t next_extended) {
  if (opener_) opener_->set_stream_position(next_extended);
}

StreamOutcome StreamPlayer::on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us) {
  ++n_.datagrams;
  if (settings_.in_band) {
    const auto header = protocol::parse_rtp_header(datagram);
    if (!header) return refuse(header.error());
    const bool description = header->payload_type == protocol::kDescriptionPayloadType;
    // Before a session, and for a description of another stream (the encoder restarted): the
    // description. The session's own datagrams go to its opener.
    if (!opener_ || (description && header->ssrc != session_.ssrc))
      return description ? describe(datagram) : O::waiting;
    return accept(datagram, now_us);
  }
  if (!opener_) {  // before the session: nothing can be checked yet
    if (early_.size() >= StreamSettings::kEarlyHeld) return O::dropped;
    early_.push_back({std::vector<std::uint8_t>(datagram.begin(), datagram.end()), now_us});
    return O::held;
  }
  return accept(datagram, now_us);
}

StreamOutcome StreamPlayer::release_early() {
  std::vector<Early> held = std::move(early_);
  early_.clear();
  if (!opener_) return O::dropped;
  StreamOutcome out = O::held;
  for (const Early& e : held) out = more_telling(out, accept(e.bytes, e.arrival_us));
  return out;
}

StreamOutcome StreamPlayer::refuse(const Error& why) {
  ++n_.rejected;
  sink_.on_refused(why);
  return O::rejected;
}

StreamOutcome StreamPlayer::describe(std::span<const std::uint8_t> datagram) {
  auto opened = protocol::open_description(datagram, settings_.psk);
  if (!opened) return refuse(opened.error());
  auto whole = assembler_.add(opened->fragment);
  if (!whole) return refuse(whole.error());
  // A fragment (more to come), or the neutral frame's: the session's description first.
  if (!*whole || (*whole)->kind != protocol::DescriptionKind::session) return O::waiting;
  auto described = protocol::parse_description((*whole)->bytes);
  if (!described) return refuse(described.error());
  const auto& p = described->params;
  if (p.ssrc != opened->ssrc || p.secure != settings_.psk.has_value())
    return refuse(make_error(ErrorCode::malformed_packet,
                             "[R37] description: names another SSRC or security than its datagram's"));
  StreamSession s;
  s.ssrc = p.ssrc;
  s.payload_type = p.payload_type;
  s.profile = p.profile;
  s.tag_bytes = p.tag_bytes;
  s.calibration = described->calibration;
  s.media_key = opened->media_key;
  s.described_at = opened->extended_sequence;
  s.encoder_nonce = opened->encoder_nonce;
  if (auto ok = begin(s, opened->extended_sequence + 1); !ok) return refuse(ok.error());
  return O::session;
}

StreamOutcome StreamPlayer::accept(std::span<const std::uint8_t> datagram, std::int64_t now_us) {
  auto packet = opener_->open(datagram);
  if (!packet) {
    // A replay of a packet already accepted is the network duplicating it (or someone
    // replaying it): refused either way, counted apart from forged or malformed ones.
    if (packet.error().code != ErrorCode::replayed) return refuse(packet.error());
    ++n_.replayed;
    return O::dropped;
  }
  using V = protocol::SequenceTracker::Verdict;
  if (packet->verdict == V::duplicate || packet->verdict == V::too_old) return O::dropped;
  const std::uint64_t ext = packet->extended_sequence;
  if (!reorder_.push(ext, Waiting{std::move(*packet), datagram.size()}, now_us)) {
    ++n_.too_late;  // its turn passed: the frames after it were played without it
    return more_telling(O::dropped, drain(now_us, false));
  }
  return drain(now_us, false);
}

StreamOutcome StreamPlayer::on_tick(std::int64_t now_us) {
  if (!opener_) return O::waiting;
  return more_telling(release_queued(now_us, false), drain(now_us, false));
}

StreamOutcome StreamPlayer::flush() {
  if (!opener_) return O::waiting;
  const StreamOutcome out = drain(0, true);
  return more_telling(out, release_queued(0, true));
}

StreamOutcome StreamPlayer::drain(std::int64_t now_us, bool all) {
  StreamOutcome out = O::held;
  while (auto r = reorder_.pop(now_us, all)) {
    // Going on past missing datagrams: whatever they held is lost, and version 2's 2-bit frame
    // number cannot tell a gap of 4 frames from none (docs/protocol.md 4.1: RTP's numbers catch
    // it, here), so the next predicted frame waits for a key frame.
    if (r->after_gap) {
      ++n_.gaps;
      frame_decoder_.note_loss();
    }
    out = more_telling(out, play(r->item.packet, r->item.bytes, r->arrival_us));
  }
  return out;
}

StreamOutcome StreamPlayer::release_queued(std::int64_t now_us, bool all) {
  StreamOutcome out = O::held;
  while (!queued_.empty() && (all || queued_.front().due_us <= now_us)) {
    const Queued q = std::move(queued_.front());
    queued_.pop_front();
    out = more_telling(out, present(q));
  }
  return out;
}

StreamOutcome StreamPlayer::play(const protocol::OpenedPacket& packet, std::size_t datagram_bytes,
                                 std::int64_t arrival_us) {
  n_.wire_bytes += datagram_bytes;
  if (packet.description) {
    // The stream describing itself inside its session: the session's description this session
    // has; the neutral frame's carousel gives the texture once whole. Its sequence number keeps
    // the count of losses right either way.
    ++n_.descriptions;
    auto neutral = protocol::add_carousel_fragment(carousel_, packet.payload);
    if (!neutral) return refuse(neutral.error());
    if (!*neutral) return O::described;
    ++n_.neutral_frames;
    sink_.on_neutral_frame(**neutral);
    return O::neutral_frame;
  }
  n_.payload_bytes += packet.payload.size();
  // What an earlier datagram still holds plays first: its frames are older.
  StreamOutcome out = release_queued(0, true);
  auto decoded = frame_decoder_.decode_frames(packet.payload);
  for (std::size_t i = 0; i < decoded.frames.size(); ++i) {
    Queued q{decoded.frames[i], decoded.state_hashes[i], decoded.types[i] == protocol::FrameType::key, arrival_us,
             arrival_us};
    if (i == 0 || !settings_.pace_joined_frames) {
      out = more_telling(out, present(q));
      continue;
    }
    // Its capture time after the datagram's first frame (a difference: the clock wraps).
    const auto dt = static_cast<std::int32_t>(q.frame.timestamp - decoded.frames[0].timestamp);
    q.due_us = arrival_us + std::max<std::int64_t>(0, std::int64_t{dt} * 1000000 / protocol::kRtpClockHz);
    queued_.push_back(std::move(q));
  }
  if (decoded.error) {
    ++n_.undecodable;
    sink_.on_undecodable(*decoded.error, !decoded.frames.empty());
    return more_telling(out, decoded.error->code == ErrorCode::missing_reference ? O::need_key_frame : O::undecodable);
  }
  return out;
}

StreamOutcome StreamPlayer::present(const Queued& q) {
  // The capture time for the reconstruction's state, from the 90 kHz timestamps' differences
  // (the 32-bit clock wraps every 13 hours; a difference does not).
  if (last_ts_) time_s_ += static_cast<std::int32_t>(q.frame.timestamp - *last_ts_) / double(protocol::kRtpClockHz);
  last_ts_ = q.frame.timestamp;
  auto rec = pipeline_->update(q.frame.points, time_s_);
  if (!rec) return O::concealed;  // too few points this frame: the last reconstruction stays
  ++n_.decoded;
  n_.key_frames += q.key;
  latest_ = *rec;
  deformed_ = false;
  sink_.on_frame(PlayedFrame{q.frame, q.state_hash, q.key, q.arrival_us, *latest_});
  return O::decoded;
}

const std::vector<glm::vec3>& StreamPlayer::deformed() {
  if (!deformed_ && latest_) {
    face_.deform(latest_->params, positions_);
    if (latest_->gaze) turn_eyes(face_.head(), *latest_->gaze, positions_);
    deformed_ = true;
  }
  return positions_;
}

}  // namespace mbasic::decoder
