#pragma once
// The TCP control channel's messages: length-prefixed, typed, size-capped. Pure: bytes in,
// messages out. Framing: type (1 byte), body length (4 bytes, big-endian), body. Layouts and
// the rules [R30]-[R35] for malformed messages: docs/protocol.md.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/protocol/secure.hpp"

namespace mbasic::protocol {

// 2: StreamPosition (a stream's place survives outages of more than a sequence cycle).
// 3: point profiles (Hello's profile negotiates, SessionParams names it, Calibration's mask
//    has 39 bits); SessionParams names the datagrams' tag length.
inline constexpr std::uint16_t kControlVersion = 3;
inline constexpr std::size_t kControlHeaderBytes = 5;

enum class ControlType : std::uint8_t {
  hello = 1,
  auth = 2,
  session = 3,
  calibration = 4,
  key_frame_request = 5,
  receiver_report = 6,
  bye = 7,
  stream_position = 8,
};

// Capability bits announced in Hello.
inline constexpr std::uint32_t kCapAuthenticated = 1u << 0;
inline constexpr std::uint32_t kCapMulticast = 1u << 1;
inline constexpr std::uint32_t kCapTexture = 1u << 2;

struct Hello {
  std::uint16_t version = kControlVersion;
  std::uint32_t capabilities = 0;
  // The point profile (docs/protocol.md section 7): the encoder's stream's; from a decoder,
  // the highest it decodes (profiles nest).
  std::uint8_t profile = 0;
  SessionNonce nonce{};          // the challenge for the peer, and key derivation input
  std::uint16_t media_port = 0;  // decoder: its UDP port for a unicast stream (0: multicast)
  std::string software;          // at most 255 printable ASCII characters
};

// Proof of the pre-shared key: keyed BLAKE2b over the role, the peer's nonce and one's own.
struct Auth {
  std::array<std::uint8_t, 32> mac{};
};

struct SessionParams {
  std::uint32_t ssrc = 0;
  std::uint8_t payload_type = kDefaultPayloadType;  // 96..127
  std::uint16_t quant_step_64 = 16;                 // 1..255
  std::uint32_t key_interval_ms = 1000;             // 1..60000
  std::uint16_t media_port = 5004;                  // where the encoder sends (unicast) or the group port
  bool secure = true;
  std::string multicast_group;                 // empty for unicast; at most 63 characters
  PointProfile profile = PointProfile::paper;  // which points the frames carry
  std::uint8_t tag_bytes = kTagBytes;          // the datagrams' tag: 16, or 10 (80 bits)
};

struct Calibration {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::uint16_t width = 0, height = 0;
  FeaturePointSet neutral;         // the speaker's neutral points, lip contour too (confidences not sent)
  std::vector<std::uint8_t> jpeg;  // optional neutral frame for texture mapping
};

struct KeyFrameRequest {};

// Like an RTCP receiver report block.
struct ReceiverReport {
  std::uint32_t ssrc = 0;
  std::uint8_t fraction_lost = 0;  // since the last report, in 1/256
  std::int32_t cumulative_lost = 0;
  std::uint32_t highest_sequence = 0;  // extended
  std::uint32_t jitter = 0;            // 90 kHz units
  std::uint32_t late = 0, duplicates = 0, rejected = 0;
};

enum class ByeReason : std::uint8_t {
  normal = 0,
  unsupported_version = 1,
  auth_failed = 2,
  protocol_error = 3,
  timeout = 4,
  shutting_down = 5,
};
struct Bye {
  ByeReason reason = ByeReason::normal;
  std::string text;
};

// The encoder's place in its stream: the extended sequence number (48 bits, the AEAD
// nonce's input) of its next datagram. Sent between SessionParams and Calibration, and in
// answer to every ReceiverReport: the 16-bit RTP sequence number cannot say how many cycles
// a decoder missed in an outage, nor where a stream that ran for more than one is.
struct StreamPosition {
  std::uint32_t ssrc = 0;
  std::uint64_t next_extended_sequence = 0;  // < 2^48
};

// The variant's order is the wire's type numbering (index + 1).
using ControlMessage =
    std::variant<Hello, Auth, SessionParams, Calibration, KeyFrameRequest, ReceiverReport, Bye, StreamPosition>;

struct ControlLimits {
  std::size_t max_message_bytes = 512 * 1024;  // body cap; a calibration JPEG fits
};

std::vector<std::uint8_t> serialize(const ControlMessage& message);

// A complete frame (header + body) to a message. Every field is range-checked.
Result<ControlMessage> parse_control_message(std::span<const std::uint8_t> frame, const ControlLimits& limits = {});

// Splits a TCP byte stream into frames. feed() appends bytes; next() yields a complete
// frame, nothing yet (need more bytes), or an error for an unknown type or an oversized
// length, which poisons the stream (the connection must be closed).
class ControlFramer {
 public:
  explicit ControlFramer(ControlLimits limits = {}) : limits_(limits) {}
  void feed(std::span<const std::uint8_t> bytes);
  Result<std::optional<ControlMessage>> next();
  std::size_t buffered() const noexcept { return buffer_.size(); }

 private:
  ControlLimits limits_;
  std::vector<std::uint8_t> buffer_;
  bool poisoned_ = false;
};

// The authentication MAC: role "encoder" or "decoder" proves it knows psk.
std::array<std::uint8_t, 32> auth_mac(const Key& psk, std::string_view role, const SessionNonce& peer_nonce,
                                      const SessionNonce& own_nonce);
bool auth_mac_matches(const std::array<std::uint8_t, 32>& a, const std::array<std::uint8_t, 32>& b);

}  // namespace mbasic::protocol
