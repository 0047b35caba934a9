#pragma once
// What mbasic-decoder does with each datagram of a session, live (daemon.cpp) or from a
// capture (replay.cpp): the receive core (stream_player.hpp: open, reorder, decode, pose +
// parameters), then render and write.
#include <chrono>
#include <cstdint>
#include <fstream>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/common/clock.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/command_line.hpp"
#include "mbasic/decoder/framing.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/decoder/renderer.hpp"
#include "mbasic/decoder/stream_player.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::decoder {

// The display's counters beside the stream's.
struct PlayoutCounters {
  StreamCounters stream;
  std::uint64_t rendered = 0;   // frames drawn (fresh and held)
  std::uint64_t concealed = 0;  // the held face drawn again: a datagram that did not decode, or a quiet stream
};

// The receive core (StreamPlayer) plus the display: the renderer (offscreen or a window), the
// video file, the saved frames and the JSON lines of --params-out.
class Playout : private StreamSink {
 public:
  // Loads the head, makes the GL context (--render offscreen) and opens the outputs. psk: the
  // pre-shared key (in band, the descriptions are sealed with it). On error, exit_code says
  // which (daemon.hpp's table).
  static Result<std::unique_ptr<Playout>> create(const DecoderOptions& options, std::optional<protocol::Key> psk,
                                                 int& exit_code);
  // A session from the control channel (or a capture's description); on error exit_code says
  // which: 11 an unusable camera, 5 the renderer, 6 the video file.
  Result<void> start_session(const StreamSession& session, int& exit_code);
  bool in_session() const noexcept { return player_.in_session(); }
  void set_stream_position(std::uint64_t next_extended) { player_.set_stream_position(next_extended); }

  using Outcome = StreamOutcome;
  // now_us: the arrival time (microseconds; the steady clock live, the capture's clock in a
  // replay). StreamPlayer's rules; in band a description can start a session (Outcome::session;
  // when the display cannot follow it, failure() says why).
  Outcome on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us) {
    return player_.on_datagram(datagram, now_us);
  }
  Outcome release_early() { return player_.release_early(); }
  Outcome on_tick(std::int64_t now_us) { return player_.on_tick(now_us); }
  Outcome flush() { return player_.flush(); }
  // A session the display could not follow (in band: its renderer or video file): the exit
  // code and why.
  const std::optional<std::pair<int, Error>>& failure() const noexcept { return failure_; }
  // Why the last datagram refused was refused.
  const Error& last_refusal() const noexcept { return last_refusal_; }
  // Concealment: the held face again, when nothing came for a while.
  void render_held();
  std::chrono::steady_clock::time_point last_render() const noexcept { return last_render_; }
  std::uint32_t ssrc() const noexcept { return player_.ssrc(); }
  const StreamSession& session() const noexcept { return player_.session(); }
  // --render window: processes the window's events; true once the user closed it.
  bool poll_window();

  PlayoutCounters counters() const noexcept { return {player_.counters(), rendered_, concealed_}; }
  const protocol::SequenceTracker* sequence() const noexcept { return player_.sequence(); }
  nlohmann::json summary() const;
  void write_summary();

 private:
  Playout(const DecoderOptions& o, HeadModel head, StreamSettings settings)
      : o_(o), head_(std::move(head)), face_(head_), player_(face_, std::move(settings), *this) {}
  // StreamSink: what the core plays, shown.
  Result<void> on_session(const StreamSession& session, const PinholeCamera& camera) override;
  void on_frame(const PlayedFrame& frame) override;
  void on_undecodable(const Error&, bool frames_played) override;
  void on_neutral_frame(const protocol::Calibration& c) override;
  void on_refused(const Error& why) override { last_refusal_ = why; }
  Result<void> prepare_display(const protocol::Calibration& c, const PinholeCamera& camera, int& exit_code);
  void render_now(bool fresh);  // fresh: the parameters just decoded (not a held face)
  // The speaker's neutral frame as the texture, posed from its neutral points (once a session).
  void apply_neutral_frame(const protocol::Calibration& c, const PinholeCamera& camera);

  const DecoderOptions& o_;
  HeadModel head_;
  FaceModel face_;
  StreamPlayer player_;
  RenderMode mode_ = RenderMode::phong;
  bool textured_ = false;  // the renderer holds the speaker's neutral frame
  std::unique_ptr<GlContext> gl_;
  WindowContext* window_ = nullptr;  // gl_ when it is a window
  std::unique_ptr<HeadRenderer> renderer_;
  std::optional<FramingCamera> framing_;  // --view framed
  cv::VideoWriter video_;
  std::ofstream params_out_;
  std::uint32_t latest_ts_ = 0;
  std::int64_t latest_ready_us_ = 0;
  std::chrono::steady_clock::time_point last_render_{};
  std::uint64_t rendered_ = 0, concealed_ = 0;
  std::optional<std::pair<int, Error>> failure_;
  Error last_refusal_{ErrorCode::malformed_packet, {}};
};

}  // namespace mbasic::decoder
