#pragma once
// The stream's description of itself (docs/protocol.md section 5.1): what a decoder needs to
// start when it cannot reach the encoder's control channel (a viewer behind a relay): the
// session parameters and the calibration (intrinsics, neutral points; not the JPEG), as the
// control channel's own SessionParams and Calibration frames, split into fragments that fit a
// datagram. The datagrams themselves (RTP payload type 127, sealed with the stream's key, the
// encoder's nonce in clear) are secure.hpp's. Pure.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "mbasic/common/result.hpp"
#include "mbasic/protocol/control.hpp"

namespace mbasic::protocol {

// What a description says: the session (SessionParams and Calibration, repeated before key
// frames), or the neutral frame for texturing (a Calibration with its JPEG, on a slow
// carousel: tens of kilobytes are not repeated with every key frame).
enum class DescriptionKind : std::uint8_t { session = 0, neutral_frame = 1 };
inline constexpr std::size_t kDescriptionKinds = 2;
// A fragment's header: kind u8, revision u16, index u8, count u8.
inline constexpr std::size_t kFragmentHeaderBytes = 5;
// Room for a fragment's bytes: 1200 less RTP (12), the clear prefix (21), the tag (16) and
// the fragment header: 1146.
inline constexpr std::size_t kFragmentBytes = 1200 - 12 - 21 - 16 - kFragmentHeaderBytes;
inline constexpr std::size_t kMaxFragments = 255;

struct StreamDescription {
  SessionParams params;
  Calibration calibration;  // its jpeg is never carried
};

// SessionParams' frame then Calibration's (its JPEG left out).
std::vector<std::uint8_t> serialize_description(const StreamDescription& d);
// Exactly those two frames in that order, each checked as on the control channel ([R30]-[R34]);
// anything else is [R37].
Result<StreamDescription> parse_description(std::span<const std::uint8_t> bytes);
// The neutral frame: one Calibration frame with its JPEG.
std::vector<std::uint8_t> serialize_neutral_frame(const Calibration& c);
// Exactly one Calibration frame, with a JPEG ([R37]).
Result<Calibration> parse_neutral_frame(std::span<const std::uint8_t> bytes);

// The fragments of a description's bytes (at most kMaxFragments; a revision tells one
// description of a kind from the next).
Result<std::vector<std::vector<std::uint8_t>>> fragment_description(std::span<const std::uint8_t> bytes,
                                                                    DescriptionKind kind, std::uint16_t revision);

struct AssembledDescription {
  DescriptionKind kind = DescriptionKind::session;
  std::vector<std::uint8_t> bytes;
};

// Collects fragments until a revision of a kind is whole, each kind apart (the session's
// fragments come between the neutral frame's). A fragment of another revision starts that
// kind over (the encoder moved on); a malformed one ([R36]) is refused with the state
// unchanged.
class DescriptionAssembler {
 public:
  // The whole description once this fragment completes its revision, else nothing.
  Result<std::optional<AssembledDescription>> add(std::span<const std::uint8_t> fragment);
  void reset() { slots_ = {}; }

 private:
  struct Slot {
    std::optional<std::uint16_t> revision;
    std::vector<std::optional<std::vector<std::uint8_t>>> parts;
  };
  std::array<Slot, kDescriptionKinds> slots_{};
};

// A description fragment inside a session (the neutral frame's carousel): the neutral frame
// once its last fragment came (the session's own description, already had, gives nothing);
// a malformed fragment or frame is refused ([R36], [R37]).
Result<std::optional<Calibration>> add_carousel_fragment(DescriptionAssembler& carousel,
                                                         std::span<const std::uint8_t> fragment);

}  // namespace mbasic::protocol
