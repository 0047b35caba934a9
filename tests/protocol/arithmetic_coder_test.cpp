#include "mbasic/protocol/arithmetic_coder.hpp"

#include <random>

#include <gtest/gtest.h>

namespace mbasic::protocol {
namespace {

TEST(ArithmeticCoder, RoundTripsSkewedAndBypassBitsAndKnowsItsLength) {
  for (unsigned seed : {1u, 2u, 3u, 4u}) {
    std::mt19937 rng(seed);
    std::vector<unsigned> bits;
    const int n = 50 + seed * 500;
    for (int i = 0; i < n; ++i) bits.push_back((rng() % 100) < (seed * 20) ? 1u : 0u);
    BitWriter w;
    w.put(0x5, 3);  // a raw header before the coded part
    ArithmeticEncoder enc(w);
    std::array<BitContext, 2> ctx_enc{};
    for (int i = 0; i < n; ++i) {
      if (i % 7 == 0) enc.encode_bypass(bits[i]);
      else enc.encode(bits[i], ctx_enc[i & 1]);
    }
    enc.finish();
    const std::size_t written_bits = w.bit_count();
    BitReader r(w.bytes());
    EXPECT_EQ(r.get(3), 0x5u);
    ArithmeticDecoder dec(r);
    std::array<BitContext, 2> ctx_dec{};
    for (int i = 0; i < n; ++i) {
      const unsigned b = (i % 7 == 0) ? dec.decode_bypass() : dec.decode(ctx_dec[i & 1]);
      ASSERT_EQ(b, bits[i]) << "seed " << seed << " bit " << i;
    }
    EXPECT_EQ(dec.end_bit_position(), written_bits) << "seed " << seed;
  }
}

TEST(ArithmeticCoder, SkewedInputCompresses) {
  BitWriter w;
  ArithmeticEncoder enc(w);
  BitContext ctx;
  for (int i = 0; i < 1000; ++i) enc.encode(i % 50 == 0, ctx);
  enc.finish();
  // 1000 bits at p(1) = 2% carry about 141 bits of information.
  EXPECT_LT(w.bit_count(), 260u);
}

}  // namespace
}  // namespace mbasic::protocol

namespace mbasic::protocol {
namespace {

// The textbook bit-by-bit renormalisation (Witten, Neal and Cleary), kept as the reference
// for the batched fast path in arithmetic_coder.hpp: both must write identical bits.
class ReferenceEncoder {
 public:
  explicit ReferenceEncoder(std::vector<unsigned>& out) : out_(out) {}
  void encode(unsigned bit, std::uint32_t p0) {
    const std::uint64_t range = std::uint64_t{high_} - low_ + 1;
    const std::uint32_t split = low_ + static_cast<std::uint32_t>((range * p0) >> 12) - 1;
    if (bit) low_ = split + 1;
    else high_ = split;
    renormalise();
  }
  // A symbol's interval from its cumulative bounds in 1/32768, as the spec writes it.
  void encode_symbol(std::uint32_t bound_lo, std::uint32_t bound_hi) {
    const std::uint64_t range = std::uint64_t{high_} - low_ + 1;
    const std::uint64_t base = low_;
    low_ = static_cast<std::uint32_t>(base + ((range * bound_lo) >> 15));
    high_ = static_cast<std::uint32_t>(base + ((range * bound_hi) >> 15) - 1);
    renormalise();
  }
  void renormalise() {
    for (;;) {
      if (high_ < 0x80000000u) {
        emit(0);
      } else if (low_ >= 0x80000000u) {
        emit(1);
        low_ -= 0x80000000u;
        high_ -= 0x80000000u;
      } else if (low_ >= 0x40000000u && high_ < 0xC0000000u) {
        ++pending_;
        low_ -= 0x40000000u;
        high_ -= 0x40000000u;
      } else {
        break;
      }
      low_ <<= 1;
      high_ = (high_ << 1) | 1u;
    }
  }
  void finish() {
    ++pending_;
    emit(low_ < 0x40000000u ? 0 : 1);
  }

 private:
  void emit(unsigned b) {
    out_.push_back(b);
    for (; pending_ > 0; --pending_) out_.push_back(!b);
  }
  std::vector<unsigned>& out_;
  std::uint32_t low_ = 0, high_ = 0xFFFFFFFFu, pending_ = 0;
};

TEST(ArithmeticCoder, FastPathWritesExactlyTheReferenceBits) {
  for (unsigned seed = 1; seed <= 200; ++seed) {
    std::mt19937 rng(seed);
    BitWriter w;
    ArithmeticEncoder fast(w);
    std::vector<unsigned> reference_bits;
    ReferenceEncoder reference(reference_bits);
    BitContext ctx;
    const int n = 1 + static_cast<int>(rng() % 2000);
    // Skewed, balanced and extreme probabilities, so long pending runs occur too.
    const unsigned skew = rng() % 3;
    for (int i = 0; i < n; ++i) {
      const unsigned bit = skew == 0 ? (rng() % 64 == 0) : skew == 1 ? (rng() & 1) : (rng() % 1000 != 0);
      const std::uint32_t p0 = ctx.p0;
      fast.encode(bit, ctx);
      reference.encode(bit, p0);
    }
    fast.finish();
    reference.finish();
    ASSERT_EQ(w.bit_count(), reference_bits.size()) << "seed " << seed;
    BitReader r(w.bytes());
    for (std::size_t i = 0; i < reference_bits.size(); ++i)
      ASSERT_EQ(r.get(1), reference_bits[i]) << "seed " << seed << " bit " << i;
  }
}

// Symbols interleaved with binary and bypass decisions, as a frame codes them: the batched
// renormalisation writes what the textbook loop writes, and the decoder reads every symbol
// back and knows the exact length.
TEST(ArithmeticCoder, SymbolsMatchTheReferenceAndRoundTrip) {
  for (unsigned seed = 1; seed <= 200; ++seed) {
    std::mt19937 rng(seed);
    BitWriter w;
    w.put(0x3, 2);
    ArithmeticEncoder fast(w);
    std::vector<unsigned> reference_bits{1, 1};
    ReferenceEncoder reference(reference_bits);
    SymbolContext ctx;
    BitContext bit_ctx;
    const int n = 1 + static_cast<int>(rng() % 600);
    // Narrow (mostly symbol 0), wide (uniform) and extreme (only the escape, the rarest at first).
    const unsigned kind = rng() % 3;
    std::vector<unsigned> coded;
    for (int i = 0; i < n; ++i) {
      if (i % 5 == 4) {
        const unsigned bit = rng() & 1;
        const std::uint32_t p0 = bit_ctx.p0;
        fast.encode(bit, bit_ctx);
        reference.encode(bit, p0);
        coded.push_back(100 + bit);
        continue;
      }
      const unsigned sym = kind == 0 ? (rng() % 8 == 0 ? rng() % 16 : 0u) : kind == 1 ? rng() % 16 : 15u;
      reference.encode_symbol(ctx.bound(sym), ctx.bound(sym + 1));
      fast.encode_symbol(sym, ctx);
      coded.push_back(sym);
    }
    fast.finish();
    reference.finish();
    const std::size_t written = w.bit_count();
    ASSERT_EQ(written, reference_bits.size()) << "seed " << seed;
    BitReader check(w.bytes());
    for (std::size_t i = 0; i < reference_bits.size(); ++i)
      ASSERT_EQ(check.get(1), reference_bits[i]) << "seed " << seed << " bit " << i;

    BitReader r(w.bytes());
    r.get(2);
    ArithmeticDecoder dec(r);
    SymbolContext dctx;
    BitContext dbit;
    for (std::size_t i = 0; i < coded.size(); ++i) {
      const unsigned got = coded[i] >= 100 ? 100 + dec.decode(dbit) : dec.decode_symbol(dctx);
      ASSERT_EQ(got, coded[i]) << "seed " << seed << " symbol " << i;
    }
    EXPECT_EQ(dec.end_bit_position(), written) << "seed " << seed;
    EXPECT_TRUE(dec.termination_matches()) << "seed " << seed;
  }
}

// However long one symbol repeats, every other symbol keeps its floor, so none can become
// uncodable; and the repeated one comes to cost far less than its 4 bits.
TEST(ArithmeticCoder, SymbolModelKeepsEverySymbolCodable) {
  SymbolContext ctx;
  BitWriter w;
  ArithmeticEncoder enc(w);
  for (int i = 0; i < 5000; ++i) enc.encode_symbol(3, ctx);
  for (unsigned i = 0; i < SymbolContext::kSymbols; ++i) {
    EXPECT_GE(ctx.bound(i + 1) - ctx.bound(i), SymbolContext::kMinFrequency) << "symbol " << i;
    EXPECT_LE(ctx.bound(i), ctx.bound(i + 1));
  }
  EXPECT_EQ(ctx.bound(SymbolContext::kSymbols), 32768u);
  EXPECT_EQ(ctx.bound(0), 0u);
  enc.encode_symbol(15, ctx);  // the rarest now: still codes and decodes
  enc.finish();
  EXPECT_LT(w.bit_count(), 5000u / 4);
  BitReader r(w.bytes());
  ArithmeticDecoder dec(r);
  SymbolContext dctx;
  for (int i = 0; i < 5000; ++i) ASSERT_EQ(dec.decode_symbol(dctx), 3u);
  EXPECT_EQ(dec.decode_symbol(dctx), 15u);
  EXPECT_EQ(dec.end_bit_position(), w.bit_count());
}

}  // namespace
}  // namespace mbasic::protocol
