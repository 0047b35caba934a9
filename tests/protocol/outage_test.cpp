// A stream's place after outages of any length, on the path the decoder uses
// (PacketOpener::open), keyed and not: the tracker's reading within a cycle, the sender's
// stream position beyond one; forged jumps move nothing.
#include <gtest/gtest.h>

#include "mbasic/protocol/secure.hpp"

namespace mbasic::protocol {
namespace {

constexpr std::uint32_t kSsrc = 0x5EC0DE01;
const std::vector<std::uint8_t> kPayload = {1, 2, 3, 4, 5, 6, 7, 8};

Key key_of(std::uint8_t fill) {
  Key k{};
  k.fill(fill);
  return k;
}

// The datagram the sender seals at extended number ext. Sealing is deterministic (the nonce
// is the SSRC and the extended number), so a sealer started at ext gives exactly what the
// stream's own sealer gives there: an outage of a million datagrams costs nothing to build.
std::vector<std::uint8_t> datagram_at(std::optional<Key> key, std::uint64_t ext, std::uint32_t ssrc = kSsrc) {
  PacketSealer sealer(key, ssrc, ext);
  return sealer.seal(kPayload, static_cast<std::uint32_t>(ext * 3000), false).value();
}

// Opens datagrams from..to-1 and expects each at its own place.
void expect_open_run(PacketOpener& opener, std::optional<Key> key, std::uint64_t from, std::uint64_t to) {
  for (std::uint64_t e = from; e < to; ++e) {
    auto p = opener.open(datagram_at(key, e));
    ASSERT_TRUE(p.ok()) << "ext " << e << ": " << p.error().message;
    EXPECT_EQ(p->extended_sequence, e);
    EXPECT_EQ(p->payload, kPayload);
  }
}

struct OutageCase {
  bool keyed;
  std::uint64_t gap;  // datagrams lost
};

class Outage : public ::testing::TestWithParam<OutageCase> {};

// The encoder tells its position in answer to every receiver report, so a decoder in an
// outage keeps hearing it over TCP; the first datagram after the outage opens at its place.
TEST_P(Outage, TheFirstDatagramAfterItOpensWithTheStreamPosition) {
  const auto [keyed, gap] = GetParam();
  const std::optional<Key> key = keyed ? std::optional<Key>(key_of(3)) : std::nullopt;
  const std::uint64_t start = 65500;  // a wrap inside the first run
  PacketOpener opener(key, kSsrc);
  expect_open_run(opener, key, start, start + 60);
  const std::uint64_t resume = start + 60 + gap;
  opener.set_stream_position(resume - 20);  // the last position told, a moment before the end
  expect_open_run(opener, key, resume, resume + 10);
  // The lost datagrams count as lost, and the last one is not taken twice. With a key, the
  // last one before the outage is refused too; without one, a datagram from nearly a cycle
  // back cannot be told from a new one (nothing authenticates its number).
  EXPECT_EQ(opener.sequence().lost(), static_cast<std::int64_t>(gap));
  EXPECT_EQ(opener.sequence().highest_extended(), resume + 9);
  EXPECT_FALSE(opener.open(datagram_at(key, resume + 9)).ok());
  if (keyed) {
    EXPECT_FALSE(opener.open(datagram_at(key, start + 59)).ok());
  }
}

// 100 datagrams, just past the dropout (3000), a wrap with the tracker reading "behind"
// (65,536 - 50), a cycle and a half, 20 cycles (12 hours at 30 frames/s), and exactly one
// cycle plus 10 (the tracker reads an in-order step of 10).
INSTANTIATE_TEST_SUITE_P(Lengths, Outage,
                         ::testing::Values(OutageCase{true, 100}, OutageCase{true, 3500}, OutageCase{true, 65486},
                                           OutageCase{true, 98304}, OutageCase{true, 20 * 65536 + 77},
                                           OutageCase{true, 65546}, OutageCase{false, 100}, OutageCase{false, 3500},
                                           OutageCase{false, 65486}, OutageCase{false, 98304},
                                           OutageCase{false, 20 * 65536 + 77}));

// Without a position (a capture replayed, an encoder that never said), a jump of less than a
// cycle is still found: with a key the tag proves the forward reading at once; without one
// the next datagram confirms it (RFC 3550's probation, kept in the opener's own state).
TEST(Outage, WithoutAPositionAJumpOfLessThanACycleIsReadForward) {
  const Key key = key_of(5);
  {
    PacketOpener opener(key, kSsrc);
    expect_open_run(opener, key, 100, 110);
    expect_open_run(opener, key, 110 + 3500, 110 + 3510);
    EXPECT_EQ(opener.sequence().lost(), 3500);
    EXPECT_EQ(opener.sequence().resyncs(), 1u);
  }
  {
    PacketOpener opener(std::nullopt, kSsrc);
    expect_open_run(opener, std::nullopt, 100, 110);
    auto first = opener.open(datagram_at(std::nullopt, 4000));
    ASSERT_FALSE(first.ok());
    EXPECT_EQ(first.error().detail, 28);
    expect_open_run(opener, std::nullopt, 4001, 4010);
    EXPECT_EQ(opener.sequence().resyncs(), 1u);
  }
  // With a key and no position, more than a cycle cannot be placed: refused, state unchanged.
  PacketOpener opener(key, kSsrc);
  expect_open_run(opener, key, 100, 110);
  auto far = opener.open(datagram_at(key, 110 + 70000));
  ASSERT_FALSE(far.ok());
  EXPECT_EQ(far.error().code, ErrorCode::auth_failed);
  EXPECT_EQ(opener.sequence().highest_extended(), 109u);
  expect_open_run(opener, key, 110, 112);  // the stream goes on where it was
}

// A decoder that joins a stream past its first cycle: the position that came with the
// session's parameters places its first datagram.
TEST(Outage, ADecoderJoiningPastTheFirstCycleNeedsThePosition) {
  const Key key = key_of(6);
  const std::uint64_t at = 7 * 65536 + 1234;
  PacketOpener blind(key, kSsrc);
  auto r = blind.open(datagram_at(key, at));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::auth_failed);
  EXPECT_FALSE(blind.sequence().started());

  PacketOpener told(key, kSsrc);
  told.set_stream_position(at - 3);
  expect_open_run(told, key, at, at + 5);
  EXPECT_EQ(told.sequence().lost(), 0);
}

// Forged datagrams that claim a large jump, each placed by every reading the opener tries:
// none is accepted and nothing moves (the highest number, the counts, the next genuine one).
TEST(Outage, ForgedJumpsMoveNothing) {
  const Key key = key_of(7);
  const std::uint64_t base = 2 * 65536 + 1000;
  PacketOpener opener(key, kSsrc);
  opener.set_stream_position(base);
  expect_open_run(opener, key, base, base + 10);
  const auto received = opener.sequence().received();
  const Key wrong = key_of(8);
  for (std::uint64_t jump : {3001ull, 30000ull, 65000ull, 65536ull, 100000ull}) {
    auto bad_tag = datagram_at(key, base + 10 + jump);
    bad_tag.back() ^= 1;
    for (const auto& forged :
         {datagram_at(wrong, base + 10 + jump), bad_tag, datagram_at(key, base + 10 + jump, kSsrc ^ 1)}) {
      EXPECT_FALSE(opener.open(forged).ok()) << jump;
      EXPECT_EQ(opener.sequence().received(), received);
      EXPECT_EQ(opener.sequence().highest_extended(), base + 9);
      EXPECT_EQ(opener.sequence().resyncs(), 0u);
    }
  }
  // A false position (the control channel is authenticated, but say it lied) cannot place a
  // genuine datagram anywhere but where its tag verifies.
  opener.set_stream_position(base + 5 * 65536);
  expect_open_run(opener, key, base + 10, base + 13);
  // A datagram of this stream from a cycle earlier, replayed: its number looks new, its tag
  // fails there.
  opener.set_stream_position(base + 13);
  auto old = opener.open(datagram_at(key, base + 20 - 65536));
  ASSERT_FALSE(old.ok());
  EXPECT_EQ(old.error().code, ErrorCode::auth_failed);
  EXPECT_EQ(opener.sequence().highest_extended(), base + 12);
  EXPECT_EQ(opener.auth_failures(), 5u * 2 + 1);
}

TEST(NearestExtended, PicksTheCycleNearestTheReference) {
  EXPECT_EQ(nearest_extended(65536 * 3 + 10, 5), 65536u * 3 + 5);
  EXPECT_EQ(nearest_extended(65536 * 3 + 10, 65530), 65536u * 3 - 6);
  EXPECT_EQ(nearest_extended(65536 * 3 + 65530, 4), 65536u * 4 + 4);
  EXPECT_EQ(nearest_extended(3, 65530), 65530u);  // nothing before the first cycle
}

}  // namespace
}  // namespace mbasic::protocol
