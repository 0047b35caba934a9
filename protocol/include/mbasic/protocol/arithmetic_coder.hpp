#pragma once
// An adaptive arithmetic coder (Witten-Neal-Cleary style, 32-bit, bit-wise output): symbols
// of 16 on adaptive distributions (what the frame codec codes its residuals with), bits on
// 12-bit adaptive probabilities, and equiprobable bypass bits.
//
// Why this coder (docs/protocol.md, "Entropy coding"): a predicted frame is only ~100 bits,
// so a byte-oriented range coder's 4-5 bytes of termination would cost a third of the
// packet. This coder terminates in 2 bits, shares the packet's bit stream with the raw
// header fields, and its decoder knows from its own state exactly how many bits the encoder
// wrote, so a truncated or overlong packet is detected exactly.

#include <array>
#include <bit>
#include <cstdint>

#include "mbasic/protocol/bit_io.hpp"

namespace mbasic::protocol {

// Probability that the next bit is 0, in 1/4096; adapts toward what it sees.
struct BitContext {
  std::uint16_t p0 = 2048;
  void update(unsigned bit) noexcept {
    // Shift 4: fast adaptation, since a chain of frames codes only a few hundred symbols.
    // Both updates round toward p0, so it stays within [15, 4081] by itself and neither
    // symbol's interval can vanish; the select compiles to a conditional move.
    const auto down = static_cast<std::uint16_t>(p0 - (p0 >> 4));
    const auto up = static_cast<std::uint16_t>(p0 + ((4096 - p0) >> 4));
    p0 = bit ? down : up;
  }
};

// An adaptive distribution over 16 symbols: cumulative frequencies in 1/32768, every
// symbol kept at least kMinFrequency wide so none can vanish. cdf[i] is the frequency of the
// symbols below i, without the floors; the floors add kMinFrequency per symbol on top (so
// cdf[16] = 32768 - 16 kMinFrequency). Adapts toward each coded symbol by 1/2^rate of the
// error, fast while the context is young (contexts reset at every key frame).
struct SymbolContext {
  static constexpr unsigned kSymbols = 16;
  static constexpr std::uint32_t kMinFrequency = 4;
  static constexpr std::int32_t kTotal = 32768 - kSymbols * kMinFrequency;
  std::array<std::int32_t, kSymbols + 1> cdf = initial();
  std::uint32_t count = 0;

  // The coded interval's lower end for symbol i (0..16), floors included, in 1/32768.
  std::uint32_t bound(unsigned i) const noexcept { return static_cast<std::uint32_t>(cdf[i]) + kMinFrequency * i; }
  void update(unsigned symbol) noexcept {
    const int rate = count < 20 ? 5 : 6;
    count += count < 20 ? 1 : 0;
    for (unsigned i = 1; i < kSymbols; ++i) {
      const std::int32_t target = i > symbol ? kTotal : 0;
      cdf[i] += (target - cdf[i]) >> rate;  // arithmetic shift (C++20): rounds toward -inf
    }
  }
  // Before any symbol: a two-sided geometric distribution around symbol 0, each next symbol
  // pair 3/5 as likely (symbols are ordered 0, +1, -1, +2, -2, ...; the last is the escape).
  static constexpr std::array<std::int32_t, kSymbols + 1> initial() {
    std::array<std::int64_t, kSymbols> weight{};
    std::int64_t w = 1 << 14, sum = 0;
    weight[0] = w;
    for (unsigned i = 1; i < kSymbols; ++i) {
      if (i % 2 == 1) w = w * 3 / 5;
      weight[i] = w;
    }
    for (auto v : weight) sum += v;
    std::array<std::int32_t, kSymbols + 1> c{};
    std::int64_t acc = 0;
    for (unsigned i = 0; i < kSymbols; ++i) {
      c[i] = static_cast<std::int32_t>(acc * kTotal / sum);
      acc += weight[i];
    }
    c[kSymbols] = kTotal;
    return c;
  }
};

class ArithmeticEncoder {
 public:
  explicit ArithmeticEncoder(BitWriter& out) noexcept : out_(out) {}
  void encode(unsigned bit, BitContext& ctx);
  void encode_bypass(unsigned bit);                         // probability 1/2, no adaptation
  void encode_symbol(unsigned symbol, SymbolContext& ctx);  // symbol < 16
  // Writes the 2 terminating bits (plus pending ones). Call once, last.
  void finish();

 private:
  void encode_with(unsigned bit, std::uint32_t p0);
  // Narrows the interval to [low, high] (inside the current one) and renormalises.
  void narrow(std::uint32_t low, std::uint32_t high);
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
  unsigned decode_symbol(SymbolContext& ctx) noexcept;
  // The bit position (from the start of the reader's buffer) just past the encoder's
  // terminating bits, derived from the decoder's own state: the exact payload length.
  std::size_t end_bit_position() const noexcept { return start_bit_ + shifts_ + 2; }
  // Whether the encoder's terminating bits (which the decoder can predict from its state)
  // are in the buffer as they should be; false for most truncated or altered streams.
  bool termination_matches() const noexcept;

 private:
  unsigned decode_with(std::uint32_t p0) noexcept;
  void narrow(std::uint32_t low, std::uint32_t high) noexcept;
  // The next n (0..31) bits past the end are zeros; a 64-bit window refilled by bytes.
  std::uint32_t take_bits(unsigned n) noexcept {
    const auto v = static_cast<std::uint32_t>((window_ >> 1) >> (63 - n));  // n = 0 gives 0
    window_ <<= n;
    available_ -= n;
    if (available_ < 32) refill();
    return v;
  }
  void refill() noexcept {
    while (available_ <= 56) {
      const std::uint64_t b = next_byte_ < in_.size_bits() / 8 ? in_.byte_at(next_byte_) : 0u;
      ++next_byte_;
      window_ |= b << (56 - available_);
      available_ += 8;
    }
  }
  BitReader& in_;
  std::uint64_t window_ = 0;
  unsigned available_ = 0;
  std::size_t next_byte_ = 0;
  std::size_t start_bit_;
  std::uint32_t low_ = 0, high_ = 0xFFFFFFFFu;
  std::uint32_t offset_ = 0;  // code value - low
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
  out_.put_run(!bit, pending_);
  pending_ = 0;
}

// Renormalisation in two batches instead of a bit-by-bit loop (the classic loop is the
// reference in tests/protocol/arithmetic_coder_test.cpp, and both write the same bits):
// first every leading bit where low and high agree is output (E1/E2), then every
// following position where low has 1 and high has 0 becomes a pending bit (E3). After the
// first batch the top bits differ, and E3 keeps them so, so no third batch is needed.
inline void ArithmeticEncoder::narrow(std::uint32_t low, std::uint32_t high) {
  low_ = low;
  high_ = high;
  const unsigned n = static_cast<unsigned>(std::countl_zero(low_ ^ high_));  // high > low
  if (pending_ == 0) {
    out_.put(n ? low_ >> (32 - n) : 0u, n);  // the common case: no pending bits to release
  } else if (n) {
    emit(low_ >> 31);
    out_.put((low_ >> (32 - n)) & ((1u << (n - 1)) - 1u), n - 1);
  }
  low_ <<= n;
  high_ = (high_ << n) | ((1u << n) - 1u);
  // After the first batch low's top bit is 0 and high's is 1, so these masks are no-ops
  // when m is 0.
  const unsigned m = static_cast<unsigned>(std::countl_zero(~(low_ << 1) | (high_ << 1)));
  pending_ += m;
  low_ = (low_ << m) & 0x7FFFFFFFu;
  high_ = (high_ << m) | ((1u << m) - 1u) | 0x80000000u;
}

inline void ArithmeticEncoder::encode_with(unsigned bit, std::uint32_t p0) {
  const std::uint32_t split = arithmetic_detail::split_point(low_, high_, p0);
  // Written so the compiler can use conditional moves: the bit is unpredictable.
  narrow(bit ? split + 1 : low_, bit ? high_ : split);
}

// A symbol takes [low + range * bound(s) / 32768, low + range * bound(s + 1) / 32768 - 1]:
// every symbol at least kMinFrequency / 32768 of a range over 2^30, so never empty.
inline void ArithmeticEncoder::encode_symbol(unsigned symbol, SymbolContext& ctx) {
  const std::uint64_t range = std::uint64_t{high_} - low_ + 1;  // up to 2^32
  const std::uint64_t lo = (range * ctx.bound(symbol)) >> 15, hi = (range * ctx.bound(symbol + 1)) >> 15;
  narrow(static_cast<std::uint32_t>(low_ + lo), static_cast<std::uint32_t>(low_ + hi - 1));
  ctx.update(symbol);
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

inline ArithmeticDecoder::ArithmeticDecoder(BitReader& in) noexcept : in_(in), start_bit_(in.bit_position()) {
  std::size_t pos = start_bit_;
  for (; pos & 7; ++pos, ++available_) window_ |= std::uint64_t{in_.bit_at(pos)} << (63 - available_);
  next_byte_ = pos >> 3;
  refill();
  offset_ = take_bits(16) << 16;  // low is 0: the offset is the code value
  offset_ |= take_bits(16);
}

// The decoder's twin of the batched renormalisation above. It keeps the offset of the code
// value from low instead of the code value itself: every renormalisation step maps low,
// high and the code value by the same x -> 2x - c, so the offset only doubles and takes the
// next input bit, and a decision compares it with an interval's size without waiting for
// low. low and high are still tracked, only to count the shifts exactly as the encoder does.
inline void ArithmeticDecoder::narrow(std::uint32_t low, std::uint32_t high) noexcept {
  low_ = low;
  high_ = high;
  const unsigned n = static_cast<unsigned>(std::countl_zero(low_ ^ high_));
  low_ <<= n;
  high_ = (high_ << n) | ((1u << n) - 1u);
  pending_ = n ? 0 : pending_;
  const unsigned m = static_cast<unsigned>(std::countl_zero(~(low_ << 1) | (high_ << 1)));
  low_ = (low_ << m) & 0x7FFFFFFFu;
  high_ = (high_ << m) | ((1u << m) - 1u) | 0x80000000u;
  // n + m <= 16 (no interval is narrower than about 2^30 * 4 / 32768 = 2^17 before
  // renormalising), and the offset stays below the interval's size, so it never overflows.
  offset_ = (offset_ << (n + m)) | take_bits(n + m);
  shifts_ += n + m;
  pending_ += m;
}

inline unsigned ArithmeticDecoder::decode_with(std::uint32_t p0) noexcept {
  const std::uint64_t range = std::uint64_t{high_} - low_ + 1;
  const auto zero_size = static_cast<std::uint32_t>((range * p0) >> 12);
  const unsigned bit = offset_ >= zero_size ? 1u : 0u;
  offset_ = bit ? offset_ - zero_size : offset_;
  narrow(bit ? low_ + zero_size : low_, bit ? high_ : low_ + zero_size - 1);
  return bit;
}

inline unsigned ArithmeticDecoder::decode_symbol(SymbolContext& ctx) noexcept {
  const std::uint64_t range = std::uint64_t{high_} - low_ + 1;
  // The likeliest symbols come first, so the search is short; bound(16) is the whole range
  // and the offset is below it, so it ends by symbol 15.
  unsigned symbol = 0;
  std::uint64_t lo = 0, hi = (range * ctx.bound(1)) >> 15;
  while (offset_ >= hi) {
    ++symbol;
    lo = hi;
    hi = (range * ctx.bound(symbol + 1)) >> 15;
  }
  offset_ -= static_cast<std::uint32_t>(lo);
  narrow(static_cast<std::uint32_t>(low_ + lo), static_cast<std::uint32_t>(low_ + hi - 1));
  ctx.update(symbol);
  return symbol;
}

inline unsigned ArithmeticDecoder::decode(BitContext& ctx) noexcept {
  const unsigned bit = decode_with(ctx.p0);
  ctx.update(bit);
  return bit;
}

inline unsigned ArithmeticDecoder::decode_bypass() noexcept { return decode_with(2048); }

}  // namespace mbasic::protocol
