#pragma once
// Authentication of the parameter stream: every datagram sealed with ChaCha20-Poly1305-IETF
// (libsodium), the RTP header as associated data, the nonce built from the SSRC and the
// extended sequence number; a 64-packet replay window updated only after the tag verified
// (RFC 3711 order). Stream keys are derived from a pre-shared key and the encoder's session
// nonce, sent on the control channel. Pure: bytes in, bytes out.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mbasic/common/result.hpp"
#include "mbasic/protocol/rtp.hpp"

namespace mbasic::protocol {

inline constexpr std::size_t kKeyBytes = 32;
inline constexpr std::size_t kTagBytes = 16;       // Poly1305's full tag: the default
inline constexpr std::size_t kShortTagBytes = 10;  // 80 bits, as SRTP's default (docs/protocol.md section 3)
constexpr bool valid_tag_bytes(std::size_t n) noexcept { return n == kTagBytes || n == kShortTagBytes; }
inline constexpr std::size_t kSessionNonceBytes = 16;
using Key = std::array<std::uint8_t, kKeyBytes>;
using SessionNonce = std::array<std::uint8_t, kSessionNonceBytes>;

// A key file holds 64 hexadecimal digits (32 bytes) and optional surrounding whitespace, and
// is readable by its owner only (mode 600 or 400: a file open to its group or others is
// refused); docs/protocol.md gives a recipe that writes one.
Result<Key> parse_key_file_text(std::string_view text);
Result<Key> load_key_file(const std::string& path);

// Random bytes from libsodium's CSPRNG.
SessionNonce random_session_nonce();
std::uint32_t random_u32();

// The media key of one stream: keyed BLAKE2b over a label, the encoder's session nonce (its
// Hello nonce, fresh at every encoder start) and the SSRC. One key per stream, not per
// decoder, because one sealed datagram goes to every decoder (multicast, or unicast copies);
// each decoder's own nonce goes into the challenge-response instead.
Key derive_media_key(const Key& psk, const SessionNonce& encoder_nonce, std::uint32_t ssrc);

// 96-bit nonce: 16 zero bits, SSRC (32 bits), extended sequence number (48 bits), big-endian.
std::array<std::uint8_t, 12> media_nonce(std::uint32_t ssrc, std::uint64_t extended_seq) noexcept;

// ChaCha20-Poly1305-IETF's tag over associated data and ciphertext (RFC 8439 2.8), computed
// apart so a truncated tag can be checked; equal to libsodium's (tests).
std::array<std::uint8_t, kTagBytes> aead_tag(const Key& key, const std::array<std::uint8_t, 12>& nonce,
                                             std::span<const std::uint8_t> ad,
                                             std::span<const std::uint8_t> ciphertext);

// The sender: builds datagrams RTP header || (sealed) payload.
class PacketSealer {
 public:
  // key empty: insecure mode (payload in clear, no tag); the daemons allow it only on
  // loopback or with an explicit flag.
  // first_extended: the first datagram's extended sequence number (a random 16-bit start in
  // the daemon; a later cycle only in tests of the rollover).
  // tag_bytes: kTagBytes or kShortTagBytes (the session's, SessionParams).
  PacketSealer(std::optional<Key> key, std::uint32_t ssrc, std::uint64_t first_extended,
               std::uint8_t payload_type = kDefaultPayloadType, std::size_t tag_bytes = kTagBytes);
  Result<std::vector<std::uint8_t>> seal(std::span<const std::uint8_t> payload, std::uint32_t timestamp, bool marker);
  // A fragment of the stream's description (description.hpp) in the next sequence number:
  // payload type 127, the clear prefix (version, the encoder's nonce, the rollover count)
  // authenticated with the header, the fragment sealed, always the full 16-byte tag.
  Result<std::vector<std::uint8_t>> seal_description(std::span<const std::uint8_t> fragment, std::uint32_t timestamp,
                                                     const SessionNonce& encoder_nonce);
  std::uint32_t ssrc() const noexcept { return ssrc_; }
  std::uint64_t next_extended_sequence() const noexcept { return next_ext_; }

 private:
  // The datagram: header, the clear prefix (authenticated), the payload sealed, tag_bytes of tag.
  Result<std::vector<std::uint8_t>> seal_with(std::span<const std::uint8_t> payload, std::uint32_t timestamp,
                                              bool marker, std::uint8_t payload_type,
                                              std::span<const std::uint8_t> prefix, std::size_t tag_bytes);
  std::optional<Key> key_;
  std::uint32_t ssrc_;
  std::uint64_t next_ext_;
  std::uint8_t payload_type_;
  std::size_t tag_bytes_;
};

struct OpenedPacket {
  RtpHeader header;
  std::uint64_t extended_sequence = 0;
  SequenceTracker::Verdict verdict = SequenceTracker::Verdict::accepted;
  std::vector<std::uint8_t> payload;  // frames, or a description's fragment
  bool description = false;           // payload type 127: a fragment of the stream's description
};

// Description datagrams (docs/protocol.md section 5.1): RTP payload type 127 in the stream's
// own sequence numbers, so the media payload type is another; the prefix's version.
inline constexpr std::uint8_t kDescriptionPayloadType = 127;
inline constexpr std::uint8_t kDescriptionDatagramVersion = 1;
// A description datagram's clear prefix: version u8, the encoder's nonce, the rollover count
// u32 (the datagram's extended sequence number >> 16).
inline constexpr std::size_t kDescriptionPrefixBytes = 1 + kSessionNonceBytes + 4;

// A description datagram opened by a viewer that has no session yet: the stream's key
// derived from the pre-shared key and the nonce and SSRC it names, the tag checked at the
// place the prefix gives. The fragment inside is description.hpp's to assemble.
struct OpenedDescription {
  std::uint32_t ssrc = 0;
  std::uint64_t extended_sequence = 0;
  SessionNonce encoder_nonce{};
  std::optional<Key> media_key;  // derived; none for an unkeyed stream
  std::vector<std::uint8_t> fragment;
};
// [R20]-[R22] for the header; not payload type 127 [R24]; [R35] for the prefix; [R27] where the
// tag does not verify. Without a key (psk empty) the fragment is taken in clear.
Result<OpenedDescription> open_description(std::span<const std::uint8_t> datagram, const std::optional<Key>& psk);

// The receiver side of one session (one SSRC). Every rejection leaves the state unchanged,
// except that without a key a large jump's first packet is remembered (RFC 3550's
// probation: the next packet in order confirms it; without a key anyone can send anything).
//
// Where a packet lies in the stream (its extended sequence number, the AEAD nonce's input):
// the sequence tracker's reading (in order, late, or a jump forward of less than a cycle),
// or, when that is not the packet's place, the sender's stream position from the control
// channel (set_stream_position): after an outage of more than a cycle (65,536 datagrams)
// and for a decoder that joins a stream past its first cycle. With a key, a place is taken
// only when the packet's tag verifies there, so a forged jump moves nothing.
class PacketOpener {
 public:
  PacketOpener(std::optional<Key> key, std::uint32_t ssrc, std::uint8_t payload_type = kDefaultPayloadType,
               std::size_t tag_bytes = kTagBytes);
  // Order: RTP header rules, SSRC and payload type, replay window, tag; only then the
  // replay window and the sequence statistics move. Description datagrams (payload type 127,
  // the stream's sequence numbers) open too, marked; their prefix also places them.
  Result<OpenedPacket> open(std::span<const std::uint8_t> datagram);
  // The sender's next extended sequence number, as it last said (StreamPosition).
  void set_stream_position(std::uint64_t next_extended) noexcept { position_ = next_extended; }

  const SequenceTracker& sequence() const noexcept { return tracker_; }
  std::uint64_t rejected() const noexcept { return rejected_; }
  std::uint64_t auth_failures() const noexcept { return auth_failures_; }
  std::uint64_t replays() const noexcept { return replays_; }

 private:
  std::optional<Key> key_;
  std::uint32_t ssrc_;
  std::uint8_t payload_type_;
  std::size_t tag_bytes_;
  SequenceTracker tracker_;
  // The RTP header rules, this session's SSRC and payload type, room for a tag.
  Result<RtpHeader> header_of(std::span<const std::uint8_t> datagram) const;
  // Where the last stream position places sequence number seq, if that is ahead of all
  // received (a place behind is the replay window's to judge).
  std::optional<std::uint64_t> place_by_position(std::uint16_t seq) const noexcept;
  std::optional<std::uint64_t> position_;
  std::uint64_t rejected_ = 0, auth_failures_ = 0, replays_ = 0;
};

}  // namespace mbasic::protocol
