#pragma once
// The receive core every viewer shares: the desktop decoder's playout (decoder/playout.hpp:
// this plus the renderer, the window, the video and the JSON lines) and the browser viewer
// (decoder/web/web_viewer.hpp: this plus the WebAssembly glue). Datagrams and the time come in
// as arguments; opened, reordered, decoded, reconstructed frames go out to a StreamSink, the
// deformed head on request. No sockets, no GL, no clock, as protocol's ControlSession.
//
// A session starts from the control channel (start_session) or, in band, from the stream's own
// description (docs/protocol.md 5.1): a description starts a session, one of another SSRC the
// next (the encoder restarted). Out of band, the datagrams that come before the session (the
// first key frame can overtake the session's parameters: UDP and TCP are separate queues) are
// held and played by release_early().
//
// In a session each datagram is opened (AEAD, sequence), put in a reorder buffer
// (protocol::ReorderBuffer: in order straight through; after a gap the later ones wait up to
// the playout delay for the missing one, then go on without it, and the next predicted frame
// waits for a key frame), decoded and reconstructed (pose + the 22 parameters). The frames of
// one datagram (--frames-per-packet) play at once, or paced: each at its capture time after the
// first. The stream's descriptions in a session carry the neutral frame (the carousel).
#include <cstdint>
#include <deque>
#include <optional>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::decoder {

// What a session needs to open and decode its datagrams.
struct StreamSession {
  std::uint32_t ssrc = 0;
  std::uint8_t payload_type = protocol::kDefaultPayloadType;
  PointProfile profile = PointProfile::paper;
  std::size_t tag_bytes = protocol::kTagBytes;
  protocol::Calibration calibration;
  std::optional<protocol::Key> media_key;  // none: unauthenticated
  // In band: the extended sequence number of the datagram that completed the description, and
  // the encoder's nonce it named (a recording's session description needs both).
  std::optional<std::uint64_t> described_at;
  protocol::SessionNonce encoder_nonce{};
};

struct StreamCounters {
  std::uint64_t datagrams = 0;     // every datagram handed in
  std::uint64_t rejected = 0;      // forged, malformed, or a description that does not fit
  std::uint64_t replayed = 0;      // a datagram already accepted (the network duplicated it)
  std::uint64_t descriptions = 0;  // description datagrams inside a session
  std::uint64_t sessions = 0, decoded = 0, key_frames = 0;
  std::uint64_t undecodable = 0;  // datagrams whose frames did not (all) decode
  std::uint64_t too_late = 0;     // its turn had passed: the frames after it were played
  std::uint64_t gaps = 0;         // missing datagrams given up
  std::uint64_t neutral_frames = 0;
  std::uint64_t payload_bytes = 0, wire_bytes = 0;
};

// A frame as it plays; the references live until the callback returns.
struct PlayedFrame {
  const protocol::Frame& frame;  // its timestamp (90 kHz) and points
  std::uint64_t state_hash = 0;  // the decoder's state after it (the encoder's, when exact)
  bool key = false;
  std::int64_t arrival_us = 0;  // its datagram's
  const Reconstruction& reconstruction;
};

// What a viewer does with what the core plays. Every callback runs inside the call that
// caused it, in stream order.
class StreamSink {
 public:
  virtual ~StreamSink() = default;
  // A session begins (camera: its intrinsics, checked). An error refuses it: out of band
  // start_session returns it; in band the description is refused and the stream waits.
  virtual Result<void> on_session(const StreamSession&, const PinholeCamera& /*camera*/) { return {}; }
  virtual void on_frame(const PlayedFrame&) {}
  // A datagram whose frames did not all decode (frames_played: those before the error did).
  virtual void on_undecodable(const Error&, bool /*frames_played*/) {}
  // The speaker's neutral frame, whole from the carousel.
  virtual void on_neutral_frame(const protocol::Calibration&) {}
  // A datagram refused (forged, malformed, a description that does not fit), and why.
  virtual void on_refused(const Error&) {}
};

// What a call did, the most telling first when it did several things: need_key_frame (a
// predicted frame lacked its reference: a key frame should be asked for) > session >
// neutral_frame > decoded > concealed (too few points: the last reconstruction stays) >
// undecodable > described > rejected > dropped (a duplicate, or too late) > held > waiting
// (before a session: cannot be checked yet).
enum class StreamOutcome {
  waiting,
  held,
  dropped,
  rejected,
  described,
  undecodable,
  concealed,
  decoded,
  neutral_frame,
  session,
  need_key_frame
};
// The more telling of two outcomes of one call.
constexpr StreamOutcome more_telling(StreamOutcome a, StreamOutcome b) noexcept { return a > b ? a : b; }

struct StreamSettings {
  // The desktop decoder's default (--playout-delay 33.3): a frame's time at 30 frames a second.
  static constexpr std::int64_t kDefaultPlayoutDelayUs = 33333;
  // Out of band: about two seconds of datagrams before the session are held, no more.
  static constexpr std::size_t kEarlyHeld = 64;
  std::int64_t playout_delay_us = kDefaultPlayoutDelayUs;  // how long a datagram after a gap waits (0: never)
  bool in_band = false;                                    // sessions start from the stream's descriptions
  std::optional<protocol::Key> psk;                        // in band: the pre-shared key (none: unauthenticated)
  bool pace_joined_frames = false;  // a datagram's later frames at their capture times (else at once)
};

class StreamPlayer {
 public:
  // face outlives the player (its reconstruction and deformation work on it).
  StreamPlayer(const FaceModel& face, StreamSettings settings, StreamSink& sink)
      : face_(face), settings_(std::move(settings)), sink_(sink) {}

  // A session from the control channel: the camera checked, then the sink's on_session; on
  // error nothing changed.
  Result<void> start_session(const StreamSession& session);
  // In band: a new key ends the session; the next description starts one.
  void set_key(std::optional<protocol::Key> psk);
  // From the next session.
  void set_playout_delay_us(std::int64_t us) { settings_.playout_delay_us = us < 0 ? 0 : us; }
  // The encoder's stream position (StreamPosition, its next extended sequence number): where a
  // datagram lies after an outage of more than a sequence cycle.
  void set_stream_position(std::uint64_t next_extended);

  // One datagram as it came, at now_us (microseconds on the caller's clock: the steady clock
  // live, the capture's in a replay, the page's in a browser).
  StreamOutcome on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us);
  // Out of band: the datagrams held from before the session, played now (after start_session).
  StreamOutcome release_early();
  // What waited long enough at now_us (call it on a timer); flush() releases everything.
  StreamOutcome on_tick(std::int64_t now_us);
  StreamOutcome flush();

  bool in_session() const noexcept { return opener_.has_value(); }
  std::uint32_t ssrc() const noexcept { return session_.ssrc; }
  const StreamSession& session() const noexcept { return session_; }
  const std::optional<PinholeCamera>& camera() const noexcept { return camera_; }
  const StreamCounters& counters() const noexcept { return n_; }
  // The session's sequence statistics (none before a session).
  const protocol::SequenceTracker* sequence() const noexcept { return opener_ ? &opener_->sequence() : nullptr; }
  std::uint64_t auth_failures() const noexcept { return opener_ ? opener_->auth_failures() : 0; }
  // The latest reconstruction in this session, and the head deformed by it (computed once per
  // reconstruction, on the first call after it).
  const std::optional<Reconstruction>& latest() const noexcept { return latest_; }
  const std::vector<glm::vec3>& deformed();

 private:
  struct Early {
    std::vector<std::uint8_t> bytes;
    std::int64_t arrival_us = 0;
  };
  struct Waiting {
    protocol::OpenedPacket packet;
    std::size_t bytes = 0;
  };
  struct Queued {  // a joined datagram's later frame, paced
    protocol::Frame frame;
    std::uint64_t state_hash = 0;
    bool key = false;
    std::int64_t arrival_us = 0, due_us = 0;
  };
  Result<void> begin(const StreamSession& session, std::optional<std::uint64_t> next_expected);
  StreamOutcome describe(std::span<const std::uint8_t> datagram);
  StreamOutcome refuse(const Error& why);
  StreamOutcome accept(std::span<const std::uint8_t> datagram, std::int64_t now_us);
  StreamOutcome drain(std::int64_t now_us, bool all);
  StreamOutcome play(const protocol::OpenedPacket& packet, std::size_t datagram_bytes, std::int64_t arrival_us);
  StreamOutcome present(const Queued& q);
  StreamOutcome release_queued(std::int64_t now_us, bool all);

  const FaceModel& face_;
  StreamSettings settings_;
  StreamSink& sink_;
  StreamSession session_;
  std::optional<PinholeCamera> camera_;
  std::optional<protocol::PacketOpener> opener_;
  protocol::FrameDecoder frame_decoder_;
  std::optional<ReconstructionPipeline> pipeline_;
  protocol::ReorderBuffer<Waiting> reorder_;
  protocol::DescriptionAssembler assembler_;  // in band, before a session: its description
  protocol::DescriptionAssembler carousel_;   // in a session: the neutral frame
  std::vector<Early> early_;                  // out of band, before the first session
  std::deque<Queued> queued_;
  std::optional<std::uint32_t> last_ts_;  // the last played frame's timestamp (90 kHz)
  double time_s_ = 0;                     // its capture time since the session's first, s
  std::optional<Reconstruction> latest_;
  std::vector<glm::vec3> positions_;
  bool deformed_ = false;  // positions_ are latest_'s
  StreamCounters n_;
};

}  // namespace mbasic::decoder
