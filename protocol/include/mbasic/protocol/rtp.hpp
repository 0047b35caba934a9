#pragma once
// RTP (RFC 3550) framing for the parameter stream, and the receiver's sequence bookkeeping
// (appendix A.1). Pure: no sockets, no clock.

#include <array>
#include <cstdint>
#include <span>

#include "mbasic/common/result.hpp"

namespace mbasic::protocol {

inline constexpr std::size_t kRtpHeaderBytes = 12;
inline constexpr std::uint8_t kDefaultPayloadType = 96;  // first dynamic payload type
inline constexpr std::size_t kMaxDatagramBytes = 1200;   // never send more
// Extended sequence numbers (rollover count << 16 | sequence) have 48 bits: the AEAD nonce's.
inline constexpr std::uint64_t kMaxExtendedSequence = (std::uint64_t{1} << 48) - 1;

struct RtpHeader {
  bool marker = false;  // set on key frames
  std::uint8_t payload_type = kDefaultPayloadType;
  std::uint16_t sequence = 0;
  std::uint32_t timestamp = 0;  // 90 kHz
  std::uint32_t ssrc = 0;
};

std::array<std::uint8_t, kRtpHeaderBytes> serialize(const RtpHeader& header) noexcept;
// Version 2, no padding, no extension, no CSRCs (this stream never uses them): anything
// else is refused ([R20]-[R22] of docs/protocol.md).
Result<RtpHeader> parse_rtp_header(std::span<const std::uint8_t> datagram);

// RFC 3550 A.1 sequence tracking, with a 64-packet history to tell duplicates from late
// packets. Counters follow the RFC's definitions (lost = expected - received, may be < 0
// with duplicates, so duplicates are counted apart and not received).
// The extended number nearest to reference (within half a cycle) whose low 16 bits are seq:
// where a packet lies when the sender said, moments ago, that it was at reference.
std::uint64_t nearest_extended(std::uint64_t reference, std::uint16_t seq) noexcept;

class SequenceTracker {
 public:
  enum class Verdict {
    accepted,   // new, in order or within the misorder window and not seen before
    late,       // arrived after a later one; still new (accepted for playout if wanted)
    duplicate,  // seen before
    too_old,    // older than the history: cannot tell, dropped
    probation,  // a new source or a big jump not yet confirmed by a following packet
  };
  static constexpr std::uint32_t kMaxDropout = 3000;
  static constexpr std::uint32_t kMaxMisorder = 100;
  static constexpr int kMinSequential = 2;

  // confirmed_source: the source was announced on the authenticated control channel, so its
  // first packet starts the sequence at once (no probation, which would cost the key frame).
  explicit SequenceTracker(bool confirmed_source = false) noexcept : confirmed_(confirmed_source) {}

  // Classifies sequence number seq and updates the state. extended receives the 32-bit
  // extended sequence (cycles << 16 | seq) for accepted and late packets.
  Verdict update(std::uint16_t seq, std::uint64_t* extended = nullptr) noexcept;
  // Peeks at the extended sequence a packet would have, without changing anything (the
  // authentication step needs it before the packet is trusted).
  std::uint64_t estimate_extended(std::uint16_t seq) const noexcept;
  // The extended number of seq read as a jump forward of less than one cycle from the
  // highest received (seq itself before the first packet).
  std::uint64_t forward_extended(std::uint16_t seq) const noexcept;
  // Places the stream at extended number ext, proven by the caller (the packet's tag, or the
  // sender's stream position): after a long outage, or at a first packet the sender numbered
  // past a rollover. Forward of the highest, the numbers between count as lost; backward, the
  // statistics start again there.
  void resync(std::uint64_t ext) noexcept;

  std::uint64_t highest_extended() const noexcept { return cycles_ + max_seq_; }
  std::int64_t lost() const noexcept;
  std::uint64_t received() const noexcept { return received_; }
  std::uint64_t late() const noexcept { return late_; }
  std::uint64_t duplicates() const noexcept { return duplicates_; }
  std::uint64_t resyncs() const noexcept { return resyncs_; }
  bool started() const noexcept { return started_; }

 private:
  void init(std::uint16_t seq) noexcept;
  Verdict accept_forward(std::uint16_t seq, std::uint16_t udelta, std::uint64_t* extended) noexcept;
  bool seen_and_mark(std::uint64_t ext) noexcept;  // true if already seen
  bool confirmed_ = false;
  bool started_ = false;
  std::uint16_t max_seq_ = 0;
  std::uint64_t cycles_ = 0;
  std::uint32_t bad_seq_ = 0x10001;  // impossible value
  int probation_ = kMinSequential;
  std::uint64_t base_ext_ = 0;
  std::uint64_t received_ = 0, late_ = 0, duplicates_ = 0, resyncs_ = 0;
  std::uint64_t history_ = 0;  // bit i: highest_extended() - i was received
};

}  // namespace mbasic::protocol
