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
