#include "mbasic/protocol/bit_io.hpp"

#include <gtest/gtest.h>

namespace mbasic::protocol {
namespace {

TEST(BitIo, WritesAndReadsFieldsMsbFirst) {
  BitWriter w;
  w.put(0b101, 3);
  w.put(0xABCD, 16);
  w.put_bit(true);
  w.put(0xFFFFFFFFu, 32);
  w.align();
  w.put(7, 4);
  ASSERT_EQ(w.bytes().size(), 8u);
  EXPECT_EQ(w.bytes()[0], 0b10110101);  // 101 then the top of 0xABCD = 1010 1...
  BitReader r(w.bytes());
  EXPECT_EQ(r.get(3), 0b101u);
  EXPECT_EQ(r.get(16), 0xABCDu);
  EXPECT_TRUE(r.get_bit());
  EXPECT_EQ(r.get(32), 0xFFFFFFFFu);
  r.align();
  EXPECT_EQ(r.get(4), 7u);
  EXPECT_FALSE(r.error());
}

TEST(BitIo, ReadingPastTheEndIsStickyAndReturnsZero) {
  const std::uint8_t data[2] = {0xFF, 0xFF};
  BitReader r(data);
  EXPECT_EQ(r.get(12), 0xFFFu);
  EXPECT_EQ(r.get(5), 0u);  // only 4 bits left
  EXPECT_TRUE(r.error());
  EXPECT_EQ(r.get(1), 0u);  // still failing, even though a bit would fit
  EXPECT_TRUE(r.error());
  EXPECT_EQ(r.bits_left(), 0u);
  EXPECT_TRUE(r.rest_bytes().empty());
}

TEST(BitIo, EmptyInput) {
  BitReader r(std::span<const std::uint8_t>{});
  EXPECT_EQ(r.get(0), 0u);
  EXPECT_FALSE(r.error());
  r.get(1);
  EXPECT_TRUE(r.error());
}

}  // namespace
}  // namespace mbasic::protocol
