#pragma once
// What mbasic-decoder does with each datagram of a session, live (daemon.cpp) or from a
// capture (replay.cpp): open (AEAD, sequence), decode, pose + parameters, render, write.
#include <chrono>
#include <cstdint>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/command_line.hpp"
#include "mbasic/decoder/framing.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/decoder/renderer.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::decoder {

struct PlayoutCounters {
  std::uint64_t datagrams = 0, rejected = 0, replayed = 0, decoded = 0, rendered = 0, concealed = 0, undecodable = 0,
                too_late = 0;
  std::uint64_t descriptions = 0;    // the stream's description datagrams (payload type 127) in the session
  std::uint64_t neutral_frames = 0;  // neutral frames whole from the carousel
  std::uint64_t payload_bytes = 0, wire_bytes = 0;
};

class Playout {
 public:
  // Loads the head, makes the GL context (--render offscreen) and opens the outputs. On
  // error, exit_code says which (daemon.hpp's table).
  static Result<std::unique_ptr<Playout>> create(const DecoderOptions& options, int& exit_code);
  // A session: its SSRC and payload type, the camera, the media key (none: unauthenticated).
  Result<void> start_session(std::uint32_t ssrc, std::uint8_t payload_type, PointProfile profile,
                             const protocol::Calibration& calibration, std::optional<protocol::Key> media_key,
                             int& exit_code, std::size_t tag_bytes = protocol::kTagBytes);
  bool in_session() const noexcept { return opener_.has_value(); }
  // A datagram before the session that was not held (an in-band viewer waiting for the
  // stream's description): counted, rejected or not.
  void count_unplayed(bool rejected) {
    ++n_.datagrams;
    if (rejected) ++n_.rejected;
  }
  // The encoder's stream position (StreamPosition, its next extended sequence number): where
  // a datagram lies after an outage of more than a sequence cycle.
  void set_stream_position(std::uint64_t next_extended) {
    if (opener_) opener_->set_stream_position(next_extended);
  }

  enum class Outcome { decoded, concealed, dropped, rejected, need_key_frame, buffered };
  // now_us: the arrival time (microseconds; the steady clock live, the capture's clock in a
  // replay). The jitter buffer passes packets that arrive in order straight through; after a
  // gap it holds the later ones up to the playout delay for the missing one, then goes on
  // without it. The outcome is the worst of what the call released (need_key_frame first).
  // Before the first session a datagram cannot be checked: the first 64 are held (the
  // encoder's first key frame can overtake the session's parameters: UDP and TCP are separate
  // queues) and go through release_early() once the session is there.
  Outcome on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us);
  // The datagrams held from before the session, checked and played now (call it after
  // start_session; the outcome as on_datagram's).
  Outcome release_early();
  // Releases what waited long enough (call it on a timer); flush() releases everything.
  Outcome on_tick(std::int64_t now_us);
  Outcome flush();
  // Concealment: the held face again, when nothing came for a while.
  void render_held();
  std::chrono::steady_clock::time_point last_render() const noexcept { return last_render_; }
  std::uint32_t ssrc() const noexcept { return ssrc_; }
  // --render window: processes the window's events; true once the user closed it.
  bool poll_window();

  const PlayoutCounters& counters() const noexcept { return n_; }
  const protocol::SequenceTracker* sequence() const noexcept { return opener_ ? &opener_->sequence() : nullptr; }
  nlohmann::json summary() const;
  void write_summary();

 private:
  Playout(const DecoderOptions& o, HeadModel head) : o_(o), head_(std::move(head)), face_(head_) {}
  void render_now(bool fresh);  // fresh: the parameters just decoded (not a held face)
  // The speaker's neutral frame as the texture, posed from its neutral points (once a session).
  void apply_neutral_frame(const protocol::Calibration& c);
  Outcome process(const protocol::OpenedPacket& packet, std::size_t datagram_bytes, std::int64_t recv_us);
  // A datagram of several frames (--frames-per-packet): the first plays at once, the others
  // wait until their capture times have passed since the first's arrival.
  struct Queued {
    protocol::Frame frame;
    std::uint64_t state_hash = 0;
    bool key = false;
    std::int64_t recv_us = 0, due_us = 0;
  };
  Outcome present(const Queued& q);
  Outcome release_queued(std::int64_t now_us, bool all);
  std::deque<Queued> queued_;
  Outcome drain(std::int64_t now_us, bool all);
  struct Waiting {
    protocol::OpenedPacket packet;
    std::size_t bytes = 0;
  };
  Outcome accept(std::span<const std::uint8_t> datagram, std::int64_t now_us);
  protocol::ReorderBuffer<Waiting> jitter_;
  struct Early {
    std::vector<std::uint8_t> bytes;
    std::int64_t arrival_us = 0;
  };
  std::vector<Early> early_;  // before the first session, in arrival order

  const DecoderOptions& o_;
  HeadModel head_;
  FaceModel face_;
  RenderMode mode_ = RenderMode::phong;
  std::optional<std::uint32_t> last_frame_ts_;  // the last decoded frame's timestamp (90 kHz)
  double frame_time_s_ = 0;                     // its capture time since the session's first, s
  bool textured_ = false;                       // the renderer holds the speaker's neutral frame
  protocol::DescriptionAssembler carousel_;     // the neutral frame in band
  std::unique_ptr<GlContext> gl_;
  WindowContext* window_ = nullptr;  // gl_ when it is a window
  std::unique_ptr<HeadRenderer> renderer_;
  std::optional<FramingCamera> framing_;  // --view framed
  cv::VideoWriter video_;
  std::ofstream params_out_;
  std::optional<protocol::PacketOpener> opener_;
  protocol::FrameDecoder frame_decoder_;
  std::optional<ReconstructionPipeline> pipeline_;
  std::optional<PinholeCamera> camera_;
  std::optional<Reconstruction> latest_;
  std::uint32_t latest_ts_ = 0, ssrc_ = 0;
  std::int64_t latest_ready_us_ = 0;
  std::chrono::steady_clock::time_point last_render_{};
  std::vector<glm::vec3> positions_;
  PlayoutCounters n_;
};

std::int64_t steady_now_us();

}  // namespace mbasic::decoder
