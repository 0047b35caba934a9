#include "mbasic/protocol/rtp.hpp"

#include <string>

namespace mbasic::protocol {

std::array<std::uint8_t, kRtpHeaderBytes> serialize(const RtpHeader& h) noexcept {
  std::array<std::uint8_t, kRtpHeaderBytes> b{};
  b[0] = 0x80;  // V=2, P=0, X=0, CC=0
  b[1] = static_cast<std::uint8_t>((h.marker ? 0x80 : 0) | (h.payload_type & 0x7F));
  b[2] = static_cast<std::uint8_t>(h.sequence >> 8);
  b[3] = static_cast<std::uint8_t>(h.sequence);
  for (int i = 0; i < 4; ++i) {
    b[4 + i] = static_cast<std::uint8_t>(h.timestamp >> (24 - 8 * i));
    b[8 + i] = static_cast<std::uint8_t>(h.ssrc >> (24 - 8 * i));
  }
  return b;
}

Result<RtpHeader> parse_rtp_header(std::span<const std::uint8_t> d) {
  auto fail = [](int rule, const std::string& what) {
    return make_error(ErrorCode::malformed_packet, "[R" + std::to_string(rule) + "] " + what, rule);
  };
  if (d.size() < kRtpHeaderBytes) return fail(20, "datagram shorter than an RTP header");
  if (d.size() > kMaxDatagramBytes) return fail(20, "datagram longer than 1200 bytes");
  if ((d[0] >> 6) != 2) return fail(21, "RTP version is not 2");
  if (d[0] & 0x3F) return fail(22, "RTP padding, extension or CSRCs are not used by this stream");
  RtpHeader h;
  h.marker = d[1] & 0x80;
  h.payload_type = d[1] & 0x7F;
  h.sequence = static_cast<std::uint16_t>(d[2] << 8 | d[3]);
  h.timestamp = std::uint32_t{d[4]} << 24 | std::uint32_t{d[5]} << 16 | std::uint32_t{d[6]} << 8 | d[7];
  h.ssrc = std::uint32_t{d[8]} << 24 | std::uint32_t{d[9]} << 16 | std::uint32_t{d[10]} << 8 | d[11];
  return h;
}

void SequenceTracker::init(std::uint16_t seq) noexcept {
  max_seq_ = seq;
  bad_seq_ = 0x10001;
  // base_ext_: where the loss count starts (the first packet, or a resync backwards).
  base_ext_ = cycles_ + seq;
  history_ = 1;
}

std::uint64_t nearest_extended(std::uint64_t reference, std::uint16_t seq) noexcept {
  const auto offset =
      static_cast<std::int16_t>(static_cast<std::uint16_t>(seq - static_cast<std::uint16_t>(reference)));
  if (offset < 0 && reference < static_cast<std::uint64_t>(-offset)) return seq;  // before the stream's first cycle
  return reference + static_cast<std::uint64_t>(static_cast<std::int64_t>(offset));
}

std::uint64_t SequenceTracker::forward_extended(std::uint16_t seq) const noexcept {
  if (!started_) return seq;
  return cycles_ + max_seq_ + static_cast<std::uint16_t>(seq - max_seq_);
}

void SequenceTracker::resync(std::uint64_t ext) noexcept {
  const auto seq = static_cast<std::uint16_t>(ext & 0xFFFFu);
  if (started_ && probation_ == 0 && ext > highest_extended()) {
    seen_and_mark(ext);
    cycles_ = ext - seq;
    max_seq_ = seq;
    bad_seq_ = 0x10001;
    ++received_;
    ++resyncs_;
    return;
  }
  if (started_) ++resyncs_;
  started_ = true;
  probation_ = 0;
  cycles_ = ext - seq;
  init(seq);
  received_ = 1;
}

std::uint64_t SequenceTracker::estimate_extended(std::uint16_t seq) const noexcept {
  if (!started_) return seq;
  const std::uint16_t udelta = static_cast<std::uint16_t>(seq - max_seq_);
  if (udelta < kMaxDropout) return cycles_ + max_seq_ + udelta;
  // Behind (late or duplicate) by 65536 - udelta.
  const std::uint64_t back = 65536u - udelta;
  const std::uint64_t high = cycles_ + max_seq_;
  return high >= back ? high - back : seq;
}

bool SequenceTracker::seen_and_mark(std::uint64_t ext) noexcept {
  const std::uint64_t high = highest_extended();
  if (ext > high) {
    const std::uint64_t shift = ext - high;
    history_ = shift >= 64 ? 0 : history_ << shift;
    history_ |= 1;
    return false;
  }
  const std::uint64_t back = high - ext;
  if (back >= 64) return true;  // unknowable: treat as seen
  const std::uint64_t bit = std::uint64_t{1} << back;
  const bool seen = history_ & bit;
  history_ |= bit;
  return seen;
}

SequenceTracker::Verdict SequenceTracker::update(std::uint16_t seq, std::uint64_t* extended) noexcept {
  if (!started_) {
    started_ = true;
    if (confirmed_) {
      probation_ = 0;
      init(seq);
      received_ = 1;
      if (extended) *extended = highest_extended();
      return Verdict::accepted;
    }
    max_seq_ = static_cast<std::uint16_t>(seq - 1);
    probation_ = kMinSequential;
  }
  const std::uint16_t udelta = static_cast<std::uint16_t>(seq - max_seq_);
  if (probation_ > 0) {
    if (seq == static_cast<std::uint16_t>(max_seq_ + 1)) {
      --probation_;
      max_seq_ = seq;
      if (probation_ == 0) {
        init(seq);
        ++received_;
        if (extended) *extended = highest_extended();
        return Verdict::accepted;
      }
    } else {
      probation_ = kMinSequential - 1;
      max_seq_ = seq;
    }
    return Verdict::probation;
  }
  if (udelta == 0) {
    ++duplicates_;
    return Verdict::duplicate;
  }
  if (udelta < kMaxDropout) return accept_forward(seq, udelta, extended);
  if (udelta <= 65536u - kMaxMisorder) {
    // A very large jump: resync only when the next packet confirms it, read as a jump
    // forward (RFC 3550 starts a fresh count here; the extended number must go on from the
    // sender's, which names the AEAD nonce). A gap of more than a cycle is beyond any
    // receiver's guess: the sender's stream position (PacketOpener) says where it is.
    if (seq == bad_seq_) {
      ++resyncs_;
      bad_seq_ = 0x10001;
      return accept_forward(seq, udelta, extended);
    }
    bad_seq_ = (seq + 1u) & 0xFFFFu;
    return Verdict::probation;
  }
  // Behind: late or duplicate.
  const std::uint64_t ext = estimate_extended(seq);
  if (highest_extended() - ext >= 64) {
    ++late_;
    return Verdict::too_old;
  }
  if (seen_and_mark(ext)) {
    ++duplicates_;
    return Verdict::duplicate;
  }
  ++late_;
  ++received_;
  if (ext < base_ext_) base_ext_ = ext;  // reordered ahead of the first one received
  if (extended) *extended = ext;
  return Verdict::late;
}

SequenceTracker::Verdict SequenceTracker::accept_forward(std::uint16_t seq, std::uint16_t udelta,
                                                         std::uint64_t* extended) noexcept {
  // In order, with a gap. The history shifts before the cycle count moves.
  const std::uint64_t ext = cycles_ + max_seq_ + udelta;
  seen_and_mark(ext);
  if (seq < max_seq_) cycles_ += 65536;
  max_seq_ = seq;
  ++received_;
  if (extended) *extended = ext;
  return Verdict::accepted;
}

std::int64_t SequenceTracker::lost() const noexcept {
  if (!started_ || probation_ > 0) return 0;
  const std::int64_t expected = static_cast<std::int64_t>(highest_extended() - base_ext_ + 1);
  return expected - static_cast<std::int64_t>(received_);
}

}  // namespace mbasic::protocol
