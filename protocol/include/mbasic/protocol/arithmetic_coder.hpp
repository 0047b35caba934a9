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

}  // namespace mbasic::protocol
