#pragma once
// The browser viewer's decoder: what the page hands each data-channel message to, compiled to
// WebAssembly (wasm_api.cpp) and natively for its tests. A stream that describes itself
// (docs/protocol.md section 5.1): its description starts a session (a description of another
// SSRC, the next), then each datagram is opened, decoded, reconstructed (pose + the 20
// parameters) and the head deformed, ready for the page's WebGL 2 to draw with head_look's
// shaders. The neutral frame from the carousel gives the texture. No sockets, no GL, no clock.
//
// The data channel runs unordered with no retransmits: as the daemon's playout, a reorder
// buffer (protocol::ReorderBuffer) passes datagrams that arrive in order straight through and
// after a gap holds the later ones up to the playout delay for the missing one; then a gap
// makes the next predicted frame wait for a key frame. The page passes the time (its own
// clock) with each datagram and on a timer. A datagram of several frames plays them at once.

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
#include "mbasic/protocol.hpp"

namespace mbasic::decoder::web {

struct WebViewerCounters {
  std::uint64_t datagrams = 0, rejected = 0, descriptions = 0, sessions = 0, decoded = 0, key_frames = 0,
                undecodable = 0;
  std::uint64_t too_late = 0, gaps = 0, neutral_frames = 0;
};

class WebViewer {
 public:
  // The head as decoder/web's export writes it (web_head.hpp): the skin mesh as OBJ and its
  // annotation as JSON.
  static Result<std::unique_ptr<WebViewer>> create(std::string_view obj, std::string_view annotation_json);
  // The pre-shared key (none: an unauthenticated stream). A new key ends the session.
  void set_key(std::optional<protocol::Key> psk);

  // The desktop decoder's default (--playout-delay 33.3): a frame's time at 30 frames a second.
  static constexpr std::int64_t kDefaultPlayoutDelayUs = 33333;
  // How long a datagram after a gap waits for the missing one (0: never); from the next session.
  void set_playout_delay_us(std::int64_t us) { playout_delay_us_ = us < 0 ? 0 : us; }

  // What a call did, the most telling first when it did several things (a datagram can release
  // held ones): session > neutral_frame > decoded > undecodable > described > rejected > dropped
  // > held > waiting.
  enum class Outcome { waiting, rejected, session, described, decoded, dropped, undecodable, neutral_frame, held };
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
  bool in_session() const noexcept { return opener_.has_value(); }
  const std::optional<PinholeCamera>& camera() const noexcept { return camera_; }
  // After a decoded frame: the deformed head and its normals, and the pose to draw it at
  // (framed: the face filling the view, as the desktop decoder's default; or the camera's).
  const std::vector<glm::vec3>& positions() const noexcept { return positions_; }
  const std::vector<glm::vec3>& normals() const noexcept { return normals_; }
  HeadPose view_pose(bool framed, double dt_s);
  const std::optional<Reconstruction>& latest() const noexcept { return latest_; }
  // The last decoded frame's line, as the desktop decoder's --params-out writes it (kind,
  // ts90k, state_hash, key, pose, params): the tests compare its state hash with the encoder's.
  std::string last_frame_json() const;
  const WebViewerCounters& counters() const noexcept { return n_; }
  std::string summary_json() const;

  // The neutral frame once it came whole from the carousel: its JPEG for the page to decode.
  const std::vector<std::uint8_t>& neutral_jpeg() const noexcept { return neutral_jpeg_; }
  // The page's decoded neutral frame (RGBA, rows top first): the texture coordinates and the
  // skin tone from the pose solved on its neutral points.
  Result<void> set_neutral_pixels(std::span<const std::uint8_t> rgba, int width, int height);
  const std::optional<FrameTexture>& texture() const noexcept { return texture_; }

 private:
  WebViewer(HeadModel head) : head_(std::move(head)), face_(head_), surface_(head_surface(head_)) {}
  Outcome describe(std::span<const std::uint8_t> datagram, const protocol::RtpHeader& header);
  Outcome play(const protocol::OpenedPacket& packet);
  Outcome release(std::int64_t now_us);
  void neutral_frame(const protocol::Calibration& c);

  HeadModel head_;
  FaceModel face_;
  HeadSurface surface_;
  std::vector<std::uint32_t> edges_;
  std::optional<protocol::Key> psk_;
  protocol::DescriptionAssembler assembler_;  // before a session: the session's description
  protocol::DescriptionAssembler carousel_;   // in a session: the neutral frame
  std::optional<protocol::PacketOpener> opener_;
  protocol::FrameDecoder decoder_;
  std::optional<ReconstructionPipeline> pipeline_;
  std::optional<PinholeCamera> camera_;
  std::optional<FramingCamera> framing_;
  protocol::ReorderBuffer<protocol::OpenedPacket> reorder_;
  std::int64_t playout_delay_us_ = kDefaultPlayoutDelayUs;
  std::vector<std::string> frame_lines_;
  std::optional<std::uint32_t> last_ts_;
  double time_s_ = 0;
  std::uint32_t ssrc_ = 0;
  std::optional<Reconstruction> latest_;
  std::uint32_t latest_ts_ = 0;
  std::uint64_t latest_hash_ = 0;
  bool latest_key_ = false;
  std::vector<glm::vec3> positions_, normals_;
  std::vector<std::uint8_t> neutral_jpeg_;
  std::optional<protocol::Calibration> neutral_;  // its points and camera, for the texture
  std::optional<FrameTexture> texture_;
  WebViewerCounters n_;
};

}  // namespace mbasic::decoder::web
