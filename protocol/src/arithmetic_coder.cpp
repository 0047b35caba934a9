#include "mbasic/protocol/arithmetic_coder.hpp"

namespace mbasic::protocol {
namespace {
constexpr std::uint32_t kHalf = 0x80000000u;
constexpr std::uint32_t kQuarter = 0x40000000u;
constexpr std::uint32_t kThreeQuarters = 0xC0000000u;

// The split point: [low, split] codes 0, [split + 1, high] codes 1. Both sides compute it
// identically in 64-bit integer arithmetic.
inline std::uint32_t split_point(std::uint32_t low, std::uint32_t high, std::uint32_t p0) {
  const std::uint64_t range = std::uint64_t{high} - low + 1;
  return low + static_cast<std::uint32_t>((range * p0) >> 12) - 1;
}
}  // namespace

void ArithmeticEncoder::emit(unsigned bit) {
  out_.put_bit(bit);
  for (; pending_ > 0; --pending_) out_.put_bit(!bit);
}

void ArithmeticEncoder::encode_with(unsigned bit, std::uint32_t p0) {
  const std::uint32_t split = split_point(low_, high_, p0);
  if (bit) low_ = split + 1;
  else high_ = split;
  for (;;) {
    if (high_ < kHalf) {
      emit(0);
    } else if (low_ >= kHalf) {
      emit(1);
      low_ -= kHalf;
      high_ -= kHalf;
    } else if (low_ >= kQuarter && high_ < kThreeQuarters) {
      ++pending_;
      low_ -= kQuarter;
      high_ -= kQuarter;
    } else {
      break;
    }
    low_ <<= 1;
    high_ = (high_ << 1) | 1u;
  }
}

void ArithmeticEncoder::encode(unsigned bit, BitContext& ctx) {
  encode_with(bit, ctx.p0);
  ctx.update(bit);
}

void ArithmeticEncoder::encode_bypass(unsigned bit) { encode_with(bit, 2048); }

void ArithmeticEncoder::finish() {
  // After renormalisation low < 1/2 <= high and the interval is wider than a quarter, so
  // "01" (then zero padding) or "10" lies inside it.
  ++pending_;
  emit(low_ < kQuarter ? 0 : 1);
}

ArithmeticDecoder::ArithmeticDecoder(BitReader& in) noexcept
    : in_(in), start_bit_(in.bit_position()) {
  for (int i = 0; i < 32; ++i) code_ = (code_ << 1) | in_.get_bit_or_zero();
}

unsigned ArithmeticDecoder::decode_with(std::uint32_t p0) noexcept {
  const std::uint32_t split = split_point(low_, high_, p0);
  const unsigned bit = code_ > split ? 1u : 0u;
  if (bit) low_ = split + 1;
  else high_ = split;
  for (;;) {
    if (high_ < kHalf) {
      pending_ = 0;
    } else if (low_ >= kHalf) {
      low_ -= kHalf;
      high_ -= kHalf;
      code_ -= kHalf;
      pending_ = 0;
    } else if (low_ >= kQuarter && high_ < kThreeQuarters) {
      low_ -= kQuarter;
      high_ -= kQuarter;
      code_ -= kQuarter;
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

bool ArithmeticDecoder::termination_matches() const noexcept {
  // The encoder's finish() wrote b then (pending + 1) times !b, ending at end_bit_position().
  const std::size_t end = end_bit_position();
  const std::size_t count = pending_ + 2;
  if (end > in_.size_bits() || count > end) return false;
  const unsigned b = low_ < kQuarter ? 0u : 1u;
  for (std::size_t i = 0; i < count; ++i)
    if (in_.bit_at(end - count + i) != (i == 0 ? b : 1u - b)) return false;
  return true;
}

unsigned ArithmeticDecoder::decode(BitContext& ctx) noexcept {
  const unsigned bit = decode_with(ctx.p0);
  ctx.update(bit);
  return bit;
}

unsigned ArithmeticDecoder::decode_bypass() noexcept { return decode_with(2048); }

}  // namespace mbasic::protocol
