#include "mbasic/protocol/control_session.hpp"

#include "mbasic/common/version.hpp"

namespace mbasic::protocol {
namespace {
const char* role_name(ControlSession::Role r) { return r == ControlSession::Role::encoder ? "encoder" : "decoder"; }
}  // namespace

ControlSession::ControlSession(Role role, std::optional<Key> psk, SessionNonce nonce, SessionClock::time_point now,
                               ControlTimeouts timeouts, std::uint16_t media_port, std::uint8_t profile)
    : role_(role),
      psk_(psk),
      nonce_(nonce),
      timeouts_(timeouts),
      started_(now),
      last_received_(now),
      last_report_sent_(now) {
  Hello hello;
  hello.profile = profile;
  hello.capabilities = (psk_ ? kCapAuthenticated : 0) | kCapMulticast | kCapTexture;
  hello.nonce = nonce_;
  hello.media_port = media_port;
  hello.software = std::string("mbasic-") + role_name(role) + " " + kVersion;
  outgoing_.push_back(hello);
  if (role_ == Role::encoder) encoder_nonce_ = nonce_;
}

ControlSession ControlSession::encoder(std::optional<Key> psk, SessionNonce nonce, SessionParams params,
                                       Calibration calibration, SessionClock::time_point now,
                                       ControlTimeouts timeouts) {
  ControlSession s(Role::encoder, psk, nonce, now, timeouts, 0, static_cast<std::uint8_t>(params.profile));
  s.params_ = std::move(params);
  s.calibration_ = std::move(calibration);
  return s;
}

ControlSession ControlSession::decoder(std::optional<Key> psk, SessionNonce nonce, SessionClock::time_point now,
                                       ControlTimeouts timeouts, std::uint16_t media_port) {
  return ControlSession(Role::decoder, psk, nonce, now, timeouts, media_port,
                        static_cast<std::uint8_t>(kMaxPointProfile));
}

Result<void> ControlSession::fail(ByeReason reason, ErrorCode code, std::string text) {
  if (state_ != SessionState::closed) {
    outgoing_.push_back(Bye{reason, text});
    state_ = SessionState::closed;
    close_error_ = make_error(code, text);
  }
  return make_error(code, std::move(text));
}

void ControlSession::close(ByeReason reason, std::string text) {
  if (state_ == SessionState::closed) return;
  outgoing_.push_back(Bye{reason, text});
  state_ = SessionState::closed;
  close_error_ = make_error(ErrorCode::unavailable, std::move(text));
}

std::vector<ControlMessage> ControlSession::take_outgoing() {
  std::vector<ControlMessage> out;
  out.swap(outgoing_);
  return out;
}

Result<void> ControlSession::on_hello(const Hello& m) {
  if (peer_nonce_) return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "second hello");
  if (m.version != kControlVersion)
    return fail(ByeReason::unsupported_version, ErrorCode::unsupported,
                "peer speaks control protocol version " + std::to_string(m.version) + ", this build speaks " +
                    std::to_string(kControlVersion));
  // The profile's bits are extensions (the lip contour, the eyes), not levels: a stream's
  // every extension must be among those its decoder decodes. (Before the eyes, a decoder's
  // "highest profile" 0 or 1 named the same set.)
  if (role_ == Role::decoder && m.profile > kMaxPointProfile)
    return fail(ByeReason::unsupported_version, ErrorCode::unsupported,
                "the encoder streams point profile " + std::to_string(m.profile) +
                    "; this decoder decodes profiles 0 to " + std::to_string(kMaxPointProfile));
  if (role_ == Role::encoder &&
      (m.profile > kMaxPointProfile || !profile_decodes(static_cast<PointProfile>(m.profile), params_->profile)))
    return fail(ByeReason::unsupported_version, ErrorCode::unsupported,
                "the decoder decodes point profile " + std::to_string(m.profile) + " (" +
                    std::string(to_string(static_cast<PointProfile>(m.profile & kMaxPointProfile))) +
                    "); this stream is profile " + std::to_string(static_cast<unsigned>(params_->profile)) + " (" +
                    std::string(to_string(params_->profile)) + ")");
  const bool peer_keyed = m.capabilities & kCapAuthenticated;
  if (peer_keyed != psk_.has_value())
    return fail(ByeReason::auth_failed, ErrorCode::auth_failed,
                psk_ ? "peer has no key but this side requires authentication"
                     : "peer requires authentication but this side has no key");
  peer_nonce_ = m.nonce;
  peer_media_port_ = m.media_port;
  if (role_ == Role::decoder) encoder_nonce_ = m.nonce;
  if (psk_) outgoing_.push_back(Auth{auth_mac(*psk_, role_name(role_), m.nonce, nonce_)});
  else peer_authenticated_ = true;
  maybe_establish();
  return {};
}

Result<void> ControlSession::on_auth(const Auth& m) {
  if (!peer_nonce_ || !psk_ || peer_authenticated_)
    return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "unexpected auth message");
  const auto peer_role = role_ == Role::encoder ? Role::decoder : Role::encoder;
  const auto expected = auth_mac(*psk_, role_name(peer_role), nonce_, *peer_nonce_);
  if (!auth_mac_matches(expected, m.mac))
    return fail(ByeReason::auth_failed, ErrorCode::auth_failed, "peer failed the key challenge (wrong key)");
  peer_authenticated_ = true;
  maybe_establish();
  return {};
}

void ControlSession::maybe_establish() {
  if (state_ != SessionState::handshaking || !peer_authenticated_) return;
  if (role_ == Role::encoder) {
    // The position before the calibration: a decoder is established with both in hand.
    outgoing_.push_back(*params_);
    outgoing_.push_back(StreamPosition{params_->ssrc, position_});
    outgoing_.push_back(*calibration_);
    state_ = SessionState::established;
  } else if (params_ && calibration_) {
    state_ = SessionState::established;
  }
}

Result<void> ControlSession::on_message(const ControlMessage& message, SessionClock::time_point now) {
  if (state_ == SessionState::closed) return make_error(ErrorCode::unavailable, "session is closed");
  last_received_ = now;
  if (const auto* bye = std::get_if<Bye>(&message)) {
    state_ = SessionState::closed;
    if (bye->reason == ByeReason::normal || bye->reason == ByeReason::shutting_down) {
      close_error_ = make_error(ErrorCode::unavailable, "peer said bye: " + bye->text);
      return {};
    }
    const ErrorCode code = bye->reason == ByeReason::auth_failed           ? ErrorCode::auth_failed
                           : bye->reason == ByeReason::unsupported_version ? ErrorCode::unsupported
                                                                           : ErrorCode::malformed_packet;
    close_error_ = make_error(code, "peer closed the session: " + bye->text);
    return *close_error_;
  }
  if (const auto* hello = std::get_if<Hello>(&message)) return on_hello(*hello);
  if (!peer_nonce_) return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "message before hello");
  if (const auto* auth = std::get_if<Auth>(&message)) return on_auth(*auth);
  if (!peer_authenticated_)
    return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "message before authentication");

  if (role_ == Role::decoder) {
    if (const auto* p = std::get_if<SessionParams>(&message)) {
      params_ = *p;
      maybe_establish();
      return {};
    }
    if (const auto* c = std::get_if<Calibration>(&message)) {
      calibration_ = *c;
      maybe_establish();
      return {};
    }
    if (const auto* sp = std::get_if<StreamPosition>(&message)) {
      if (!params_ || sp->ssrc != params_->ssrc)
        return fail(ByeReason::protocol_error, ErrorCode::malformed_packet,
                    "stream position for ssrc " + std::to_string(sp->ssrc) + ", not this session's");
      peer_position_ = sp->next_extended_sequence;
      ++positions_received_;
      return {};
    }
    return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "decoder got a message only a decoder sends");
  }
  if (std::holds_alternative<KeyFrameRequest>(message)) {
    key_frame_requested_ = true;
    return {};
  }
  if (const auto* rr = std::get_if<ReceiverReport>(&message)) {
    peer_report_ = *rr;
    ++reports_received_;
    if (state_ == SessionState::established) outgoing_.push_back(StreamPosition{params_->ssrc, position_});
    return {};
  }
  return fail(ByeReason::protocol_error, ErrorCode::malformed_packet, "encoder got a message only an encoder sends");
}

void ControlSession::on_tick(SessionClock::time_point now) {
  if (state_ == SessionState::closed) return;
  if (state_ == SessionState::handshaking && now - started_ > timeouts_.handshake) {
    (void)fail(ByeReason::timeout, ErrorCode::unavailable, "handshake did not finish in time");
    return;
  }
  // Both sides watch for silence: a live decoder reports every report interval, and a live
  // encoder answers every report with its StreamPosition (since control version 2). A peer
  // that stopped (a stalled process, a machine that lost power: no FIN, no RST) would
  // otherwise hold the connection until TCP gives up, many minutes later.
  if (state_ == SessionState::established && now - last_received_ > timeouts_.idle) {
    (void)fail(
        ByeReason::timeout, ErrorCode::unavailable,
        role_ == Role::encoder ? "peer silent for too long" : "encoder silent for too long (no answer to the reports)");
    return;
  }
  if (role_ == Role::decoder && state_ == SessionState::established &&
      now - last_report_sent_ >= timeouts_.report_interval) {
    outgoing_.push_back(report_);
    last_report_sent_ = now;
  }
}

void ControlSession::send_report_now(SessionClock::time_point now) {
  if (role_ != Role::decoder || state_ != SessionState::established) return;
  outgoing_.push_back(report_);
  last_report_sent_ = now;
}

void ControlSession::request_key_frame() {
  if (role_ == Role::decoder && state_ == SessionState::established) outgoing_.push_back(KeyFrameRequest{});
}

bool ControlSession::take_key_frame_request() noexcept {
  const bool r = key_frame_requested_;
  key_frame_requested_ = false;
  return r;
}

std::optional<Key> ControlSession::media_key() const {
  if (!psk_ || !params_ || state_ != SessionState::established) return std::nullopt;
  return derive_media_key(*psk_, encoder_nonce_, params_->ssrc);
}

}  // namespace mbasic::protocol
