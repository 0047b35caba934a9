#pragma once
// An adaptive binary arithmetic coder (Witten-Neal-Cleary style, 32-bit, bit-wise output)
// with 12-bit adaptive probability contexts.
//
// Why this coder (docs/protocol.md, "Entropy coding"): a predicted frame is only ~100 bits,
// so a byte-oriented range coder's 4-5 bytes of termination would cost a third of the
// packet. This coder terminates in 2 bits, shares the packet's bit stream with the raw
// header fields, and its decoder knows from its own state exactly how many bits the encoder
// wrote, so a truncated or overlong packet is detected exactly.

#include <cstdint>

#include "mbasic/protocol/bit_io.hpp"

namespace mbasic::protocol {

// Probability that the next bit is 0, in 1/4096; adapts toward what it sees.
struct BitContext {
  std::uint16_t p0 = 2048;
  void update(unsigned bit) noexcept {
    // Shift 4: fast adaptation, since a chain of frames codes only a few hundred symbols.
    if (bit) p0 = static_cast<std::uint16_t>(p0 - (p0 >> 4));
    else p0 = static_cast<std::uint16_t>(p0 + ((4096 - p0) >> 4));
    if (p0 < 32) p0 = 32;
    if (p0 > 4064) p0 = 4064;
  }
};

class ArithmeticEncoder {
 public:
  explicit ArithmeticEncoder(BitWriter& out) noexcept : out_(out) {}
  void encode(unsigned bit, BitContext& ctx);
  void encode_bypass(unsigned bit);  // probability 1/2, no adaptation
  // Writes the 2 terminating bits (plus pending ones). Call once, last.
  void finish();

 private:
  void encode_with(unsigned bit, std::uint32_t p0);
  void emit(unsigned bit);
  BitWriter& out_;
  std::uint32_t low_ = 0, high_ = 0xFFFFFFFFu;
  std::uint32_t pending_ = 0;
};

class ArithmeticDecoder {
 public:
  // Starts decoding at the reader's current bit position.
  explicit ArithmeticDecoder(BitReader& in) noexcept;
  unsigned decode(BitContext& ctx) noexcept;
  unsigned decode_bypass() noexcept;
  // The bit position (from the start of the reader's buffer) just past the encoder's
  // terminating bits, derived from the decoder's own state: the exact payload length.
  std::size_t end_bit_position() const noexcept { return start_bit_ + shifts_ + 2; }
  // Whether the encoder's terminating bits (which the decoder can predict from its state)
  // are in the buffer as they should be; false for most truncated or altered streams.
  bool termination_matches() const noexcept;

 private:
  unsigned decode_with(std::uint32_t p0) noexcept;
  BitReader& in_;
  std::size_t start_bit_;
  std::uint32_t low_ = 0, high_ = 0xFFFFFFFFu, code_ = 0;
  std::size_t shifts_ = 0;
  std::size_t pending_ = 0;  // mirrors the encoder's count of undecided bits
};

// Hot paths, inline: a frame makes a few hundred binary decisions on each side.
namespace arithmetic_detail {
inline constexpr std::uint32_t kHalf = 0x80000000u;
inline constexpr std::uint32_t kQuarter = 0x40000000u;
inline constexpr std::uint32_t kThreeQuarters = 0xC0000000u;

// The split point: [low, split] codes 0, [split + 1, high] codes 1. Both sides compute it
// identically in 64-bit integer arithmetic.
inline std::uint32_t split_point(std::uint32_t low, std::uint32_t high, std::uint32_t p0) {
  const std::uint64_t range = std::uint64_t{high} - low + 1;
  return low + static_cast<std::uint32_t>((range * p0) >> 12) - 1;
}
}  // namespace arithmetic_detail

inline void ArithmeticEncoder::emit(unsigned bit) {
  out_.put_bit(bit);
  for (; pending_ > 0; --pending_) out_.put_bit(!bit);
}

inline void ArithmeticEncoder::encode_with(unsigned bit, std::uint32_t p0) {
  const std::uint32_t split = arithmetic_detail::split_point(low_, high_, p0);
  if (bit) low_ = split + 1;
  else high_ = split;
  for (;;) {
    if (high_ < arithmetic_detail::kHalf) {
      emit(0);
    } else if (low_ >= arithmetic_detail::kHalf) {
      emit(1);
      low_ -= arithmetic_detail::kHalf;
      high_ -= arithmetic_detail::kHalf;
    } else if (low_ >= arithmetic_detail::kQuarter && high_ < arithmetic_detail::kThreeQuarters) {
      ++pending_;
      low_ -= arithmetic_detail::kQuarter;
      high_ -= arithmetic_detail::kQuarter;
    } else {
      break;
    }
    low_ <<= 1;
    high_ = (high_ << 1) | 1u;
  }
}

inline void ArithmeticEncoder::encode(unsigned bit, BitContext& ctx) {
  encode_with(bit, ctx.p0);
  ctx.update(bit);
}

inline void ArithmeticEncoder::encode_bypass(unsigned bit) { encode_with(bit, 2048); }

inline void ArithmeticEncoder::finish() {
  // After renormalisation low < 1/2 <= high and the interval is wider than a quarter, so
  // "01" (then zero padding) or "10" lies inside it.
  ++pending_;
  emit(low_ < arithmetic_detail::kQuarter ? 0 : 1);
}

inline ArithmeticDecoder::ArithmeticDecoder(BitReader& in) noexcept
    : in_(in), start_bit_(in.bit_position()) {
  for (int i = 0; i < 32; ++i) code_ = (code_ << 1) | in_.get_bit_or_zero();
}

inline unsigned ArithmeticDecoder::decode_with(std::uint32_t p0) noexcept {
  const std::uint32_t split = arithmetic_detail::split_point(low_, high_, p0);
  const unsigned bit = code_ > split ? 1u : 0u;
  if (bit) low_ = split + 1;
  else high_ = split;
  for (;;) {
    if (high_ < arithmetic_detail::kHalf) {
      pending_ = 0;
    } else if (low_ >= arithmetic_detail::kHalf) {
      low_ -= arithmetic_detail::kHalf;
      high_ -= arithmetic_detail::kHalf;
      code_ -= arithmetic_detail::kHalf;
      pending_ = 0;
    } else if (low_ >= arithmetic_detail::kQuarter && high_ < arithmetic_detail::kThreeQuarters) {
      low_ -= arithmetic_detail::kQuarter;
      high_ -= arithmetic_detail::kQuarter;
      code_ -= arithmetic_detail::kQuarter;
      ++pending_;
    } else {
      break;
    }
    low_ <<= 1;
    high_ = (high_ << 1) | 1u;
    code_ = (code_ << 1) | in_.get_bit_or_zero();
    ++shifts_;
  }
  return bit;
}

inline unsigned ArithmeticDecoder::decode(BitContext& ctx) noexcept {
  const unsigned bit = decode_with(ctx.p0);
  ctx.update(bit);
  return bit;
}

inline unsigned ArithmeticDecoder::decode_bypass() noexcept { return decode_with(2048); }

}  // namespace mbasic::protocol
