// ReorderBuffer: in order at once; after a gap the later items wait the delay, then go on
// without the missing one; a late one is refused; a full buffer goes on at once.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "mbasic/protocol/reorder_buffer.hpp"

namespace {

using mbasic::protocol::ReorderBuffer;

// Everything whose turn came at now_us, as "ext" or "ext*" (after a gap).
std::vector<std::string> drain(ReorderBuffer<int>& b, std::int64_t now_us, bool all = false) {
  std::vector<std::string> out;
  while (auto r = b.pop(now_us, all)) out.push_back(std::to_string(r->item) + (r->after_gap ? "*" : ""));
  return out;
}
using Lines = std::vector<std::string>;

TEST(ReorderBuffer, InOrderItemsPassStraightThrough) {
  ReorderBuffer<int> b(30000);
  for (int k = 10; k < 14; ++k) {
    ASSERT_TRUE(b.push(k, k, 0));
    EXPECT_EQ(drain(b, 0), Lines{std::to_string(k)});
  }
  EXPECT_TRUE(b.empty());
}

TEST(ReorderBuffer, ASwapIsMendedAndAGapWaitsTheDelay) {
  ReorderBuffer<int> b(30000);
  b.start_at(5);
  ASSERT_TRUE(b.push(6, 6, 1000));
  EXPECT_EQ(drain(b, 1000), Lines{});  // 5 may still come
  ASSERT_TRUE(b.push(5, 5, 2000));
  EXPECT_EQ(drain(b, 2000), (Lines{"5", "6"}));
  // 7 lost: 8 and 9 wait until 8 waited the delay, then go on without it.
  ASSERT_TRUE(b.push(8, 8, 10000));
  ASSERT_TRUE(b.push(9, 9, 20000));
  EXPECT_EQ(drain(b, 39999), Lines{});
  EXPECT_EQ(drain(b, 40000), (Lines{"8*", "9"}));
  // 7 comes after all: its turn passed, and nothing changes.
  EXPECT_FALSE(b.push(7, 7, 41000));
  EXPECT_TRUE(b.empty());
  ASSERT_TRUE(b.push(10, 10, 42000));
  EXPECT_EQ(drain(b, 42000), Lines{"10"});
}

TEST(ReorderBuffer, NoDelayNeverWaitsAndAFullBufferGoesOn) {
  ReorderBuffer<int> eager(0);
  eager.start_at(1);
  ASSERT_TRUE(eager.push(2, 2, 0));
  EXPECT_EQ(drain(eager, 0), Lines{"2*"});
  EXPECT_FALSE(eager.push(1, 1, 0));

  ReorderBuffer<int> small(1000000, 3);
  small.start_at(0);
  ASSERT_TRUE(small.push(2, 2, 0));
  ASSERT_TRUE(small.push(3, 3, 0));
  EXPECT_EQ(drain(small, 0), Lines{});
  ASSERT_TRUE(small.push(4, 4, 0));  // three held: the first goes on
  EXPECT_EQ(drain(small, 0), (Lines{"2*", "3", "4"}));
}

TEST(ReorderBuffer, AllReleasesEverythingAndResetStartsAgain) {
  ReorderBuffer<int> b(30000);
  b.start_at(0);
  ASSERT_TRUE(b.push(3, 3, 0));
  ASSERT_TRUE(b.push(1, 1, 0));
  EXPECT_EQ(drain(b, 0, true), (Lines{"1*", "3*"}));
  ASSERT_TRUE(b.push(9, 9, 0));
  b.reset(5000);
  EXPECT_TRUE(b.empty());
  EXPECT_EQ(b.delay_us(), 5000);
  ASSERT_TRUE(b.push(2, 2, 0));  // the first pushed sets the expected number
  EXPECT_EQ(drain(b, 0), Lines{"2"});
  // Each item comes out with its arrival time.
  ASSERT_TRUE(b.push(3, 3, 777));
  const auto r = b.pop(777);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->arrival_us, 777);
  // A duplicate of a held item replaces it: one comes out.
  ASSERT_TRUE(b.push(4, 40, 0));
  ASSERT_TRUE(b.push(4, 41, 0));
  EXPECT_EQ(b.size(), 1u);
}

}  // namespace
