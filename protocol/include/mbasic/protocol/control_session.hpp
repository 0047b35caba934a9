#pragma once
// The control channel's session logic, as a pure state machine: messages and a clock in,
// messages out. The Asio glue (protocol/transport) only moves bytes and calls these; tests
// drive them directly with a simulated clock.
//
// Handshake (both sides, in any interleaving):
//   each side sends Hello (version, capabilities, profile, a fresh nonce);
//   on the peer's Hello: a different version ends the session (Bye), and so does a profile
//   the decoder does not decode (the encoder's Hello names its stream's profile, the
//   decoder's the highest it decodes);
//   keyed: each side sends Auth = MAC(psk, role, peer nonce, own nonce) and checks the
//   peer's; a bad MAC, or one side keyed and the other not, ends the session (Bye);
//   then the encoder sends SessionParams, StreamPosition and Calibration: the session is
//   established.
// Established: the decoder sends ReceiverReports (also a keep-alive; the first as soon as it
// can receive the stream) and KeyFrameRequests; the encoder answers each report with its
// StreamPosition.
// Timeouts: the handshake must finish within handshake_timeout; an established session
// with nothing received for idle_timeout ends.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mbasic/protocol/control.hpp"

namespace mbasic::protocol {

using SessionClock = std::chrono::steady_clock;

struct ControlTimeouts {
  std::chrono::milliseconds handshake{5000};
  std::chrono::milliseconds idle{10000};
  std::chrono::milliseconds report_interval{1000};  // decoder: receiver report period
};

enum class SessionState { handshaking, established, closed };

class ControlSession {
 public:
  enum class Role { encoder, decoder };

  // The encoder side: it announces the stream (params, calibration) once authenticated.
  static ControlSession encoder(std::optional<Key> psk, SessionNonce nonce, SessionParams params,
                                Calibration calibration, SessionClock::time_point now, ControlTimeouts timeouts = {});
  // The decoder side.
  // media_port: the UDP port this decoder receives a unicast stream on (0 for multicast).
  static ControlSession decoder(std::optional<Key> psk, SessionNonce nonce, SessionClock::time_point now,
                                ControlTimeouts timeouts = {}, std::uint16_t media_port = 0);

  // A message from the peer. An error ends the session (state closed, a Bye queued).
  Result<void> on_message(const ControlMessage& message, SessionClock::time_point now);
  // Time passing: timeouts, and the decoder's periodic reports (from report_source).
  void on_tick(SessionClock::time_point now);
  // What to send, in order; the glue drains it after every call.
  std::vector<ControlMessage> take_outgoing();

  // Decoder: queue a key frame request (ignored unless established).
  void request_key_frame();
  // Decoder: the numbers the next receiver report carries.
  void set_report(const ReceiverReport& report) { report_ = report; }
  // Decoder: queue the report at once (ignored unless established), and count the period
  // from now. The first one tells the encoder that this decoder can receive the stream (its
  // media socket open, its multicast group joined): an encoder waiting for decoders waits
  // for it, not for the handshake's end.
  void send_report_now(SessionClock::time_point now);
  // Encoder: a key frame request arrived since the last call.
  bool take_key_frame_request() noexcept;
  // Encoder: the extended sequence number of the stream's next datagram (the glue keeps it
  // current); sent at the handshake's end and with every answer to a report.
  void set_stream_position(std::uint64_t next_extended) noexcept { position_ = next_extended; }
  // Shutting down on purpose: queue a Bye and close.
  void close(ByeReason reason, std::string text);

  SessionState state() const noexcept { return state_; }
  Role role() const noexcept { return role_; }
  // Why the session closed (empty while open, "normal" for a clean Bye).
  const std::optional<Error>& close_error() const noexcept { return close_error_; }
  // Decoder, once established: the stream's parameters, calibration and media key.
  const std::optional<SessionParams>& params() const noexcept { return params_; }
  const std::optional<Calibration>& calibration() const noexcept { return calibration_; }
  std::optional<Key> media_key() const;
  const std::optional<ReceiverReport>& last_report() const noexcept { return peer_report_; }
  // Decoder: the encoder's last StreamPosition (its next extended sequence number), and how
  // many came.
  const std::optional<std::uint64_t>& stream_position() const noexcept { return peer_position_; }
  std::uint64_t positions_received() const noexcept { return positions_received_; }
  std::uint64_t reports_received() const noexcept { return reports_received_; }
  const SessionNonce& own_nonce() const noexcept { return nonce_; }
  // The encoder's nonce (own or the peer's): with the key and the SSRC, the media key's input.
  const SessionNonce& encoder_nonce() const noexcept { return encoder_nonce_; }
  // Encoder: the decoder's unicast media port, from its Hello (0: none, multicast).
  std::uint16_t peer_media_port() const noexcept { return peer_media_port_; }

 private:
  ControlSession(Role role, std::optional<Key> psk, SessionNonce nonce, SessionClock::time_point now,
                 ControlTimeouts timeouts, std::uint16_t media_port, std::uint8_t profile);
  Result<void> fail(ByeReason reason, ErrorCode code, std::string text);
  void maybe_establish();
  Result<void> on_hello(const Hello& m);
  Result<void> on_auth(const Auth& m);

  Role role_;
  std::optional<Key> psk_;
  SessionNonce nonce_;
  ControlTimeouts timeouts_;
  SessionState state_ = SessionState::handshaking;
  SessionClock::time_point started_, last_received_, last_report_sent_;
  std::optional<SessionNonce> peer_nonce_;
  bool peer_authenticated_ = false;
  bool key_frame_requested_ = false;
  std::optional<SessionParams> params_;
  std::optional<Calibration> calibration_;
  std::optional<ReceiverReport> peer_report_;
  ReceiverReport report_{};
  std::optional<Error> close_error_;
  std::vector<ControlMessage> outgoing_;
  SessionNonce encoder_nonce_{};  // the encoder's nonce (own or peer's), for the media key
  std::uint16_t peer_media_port_ = 0;
  std::uint64_t reports_received_ = 0;
  std::uint64_t position_ = 0;  // encoder: its stream's next extended sequence number
  std::optional<std::uint64_t> peer_position_;
  std::uint64_t positions_received_ = 0;
};

}  // namespace mbasic::protocol
