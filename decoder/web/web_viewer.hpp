#pragma once
// The browser viewer's decoder: what the page hands each data-channel message to, compiled to
// WebAssembly (wasm_api.cpp) and natively for its tests. A stream that describes itself
// (docs/protocol.md section 5.1): its description starts a session (a description of another
// SSRC, the next), then each datagram is opened, decoded, reconstructed (pose + the 20
// parameters) and the head deformed, ready for the page's WebGL 2 to draw with head_look's
// shaders. The neutral frame from the carousel gives the texture. No sockets, no GL, no clock.
//
// The receive is the desktop decoder's (decoder/stream_player.hpp, in band, with its reorder
// buffer: the data channel runs unordered with no retransmits); this adds what the page draws.
// The page passes the time (its own clock) with each datagram and on a timer. A datagram of
// several frames plays them at once.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/decoder/framing.hpp"
#include "mbasic/decoder/head_look.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/decoder/stream_player.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::decoder::web {

class WebViewer : private StreamSink {
 public:
  // The head as decoder/web's export writes it (web_head.hpp): the skin mesh as OBJ and its
  // annotation as JSON.
  static Result<std::unique_ptr<WebViewer>> create(std::string_view obj, std::string_view annotation_json);
  // The pre-shared key (none: an unauthenticated stream). A new key ends the session.
  void set_key(std::optional<protocol::Key> psk) { player_.set_key(std::move(psk)); }

  static constexpr std::int64_t kDefaultPlayoutDelayUs = StreamSettings::kDefaultPlayoutDelayUs;
  // How long a datagram after a gap waits for the missing one (0: never); from the next session.
  void set_playout_delay_us(std::int64_t us) { player_.set_playout_delay_us(us); }

  using Outcome = StreamOutcome;  // its numbers are viewer.js's
  // One datagram as it came off the data channel, at now_us (the page's clock, microseconds).
  Outcome on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us);
  // The held datagrams whose wait is over at now_us (the page calls it on a timer).
  Outcome on_tick(std::int64_t now_us);
  // The frames the last call decoded, oldest first, each as last_frame_json() would have
  // written it then.
  const std::vector<std::string>& frame_lines() const noexcept { return frame_lines_; }

  const HeadModel& head() const noexcept { return head_; }
  const HeadSurface& surface() const noexcept { return surface_; }
  // Each triangle edge once (wireframe: WebGL has no polygon mode).
  const std::vector<std::uint32_t>& edges() const noexcept { return edges_; }
  bool in_session() const noexcept { return player_.in_session(); }
  const std::optional<PinholeCamera>& camera() const noexcept { return player_.camera(); }
  // After a decoded frame: the deformed head and its normals, and the pose to draw it at
  // (framed: the face filling the view, as the desktop decoder's default; or the camera's).
  const std::vector<glm::vec3>& positions() const noexcept { return positions_; }
  const std::vector<glm::vec3>& normals() const noexcept { return normals_; }
  HeadPose view_pose(bool framed, double dt_s);
  const std::optional<Reconstruction>& latest() const noexcept { return player_.latest(); }
  // The last decoded frame's line, as the desktop decoder's --params-out writes it (kind,
  // ts90k, state_hash, key, pose, params): the tests compare its state hash with the encoder's.
  std::string last_frame_json() const;
  const StreamCounters& counters() const noexcept { return player_.counters(); }
  std::string summary_json() const;

  // The neutral frame once it came whole from the carousel: its JPEG for the page to decode.
  const std::vector<std::uint8_t>& neutral_jpeg() const noexcept { return neutral_jpeg_; }
  // The page's decoded neutral frame (RGBA, rows top first): the texture coordinates and the
  // skin tone from the pose solved on its neutral points.
  Result<void> set_neutral_pixels(std::span<const std::uint8_t> rgba, int width, int height);
  const std::optional<FrameTexture>& texture() const noexcept { return texture_; }

 private:
  explicit WebViewer(HeadModel head);
  // StreamSink: the session's view, each frame's line, the neutral frame.
  Result<void> on_session(const StreamSession&, const PinholeCamera& camera) override;
  void on_frame(const PlayedFrame& frame) override;
  void on_neutral_frame(const protocol::Calibration& c) override;
  // After a call: the head deformed by the last frame it played, and its normals.
  Outcome after_call(Outcome out);

  HeadModel head_;
  FaceModel face_;
  HeadSurface surface_;
  StreamPlayer player_;
  std::vector<std::uint32_t> edges_;
  std::optional<FramingCamera> framing_;
  std::vector<std::string> frame_lines_;
  std::uint32_t latest_ts_ = 0;
  std::uint64_t latest_hash_ = 0;
  bool latest_key_ = false;
  std::vector<glm::vec3> positions_, normals_;
  std::vector<std::uint8_t> neutral_jpeg_;
  std::optional<protocol::Calibration> neutral_;  // its points and camera, for the texture
  std::optional<FrameTexture> texture_;
};

}  // namespace mbasic::decoder::web
