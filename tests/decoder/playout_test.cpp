// The decoder's playout: datagrams that arrive before the session's parameters.
#include <gtest/gtest.h>

#include "mbasic/protocol.hpp"
#include "playout.hpp"

namespace mbasic::decoder {
namespace {

// A face's 22 points in a 640x480 frame (their layout only: the codec and the session are
// under test here, not the reconstruction).
FeaturePointSet some_points(float shift) {
  FeaturePointSet p;
  int k = 0;
  for (const auto& row : feature_point_table()) {
    p.set(row.id, Vec2(260.0f + 12.0f * (k % 10) + shift, 180.0f + 14.0f * (k / 10)), 1.0f);
    ++k;
  }
  return p;
}

// The encoder's first key frame can overtake the session's parameters (UDP and TCP are
// separate queues): it is held until the session is there, not dropped (which left the
// frames after it without their reference until a key frame request was answered).
TEST(Playout, DatagramsBeforeTheSessionAreHeldAndPlayedOnceItStarts) {
  DecoderOptions o;
  o.daemon.render = "none";
  int code = 0;
  auto play = Playout::create(o, code);
  ASSERT_TRUE(play) << play.error().message;
  auto encoder = protocol::FrameEncoder::create(protocol::CodecSettings{});
  ASSERT_TRUE(encoder);
  constexpr std::uint32_t kSsrc = 0x1234abcd;
  protocol::PacketSealer sealer(std::nullopt, kSsrc, 100);
  std::vector<std::vector<std::uint8_t>> datagrams;
  for (int i = 0; i < 3; ++i) {
    auto e = encoder->encode({some_points(static_cast<float>(i)), static_cast<std::uint32_t>(3000 * i)});
    ASSERT_TRUE(e) << e.error().message;
    EXPECT_EQ(e->type == protocol::FrameType::key, i == 0);
    auto d = sealer.seal(e->bytes, static_cast<std::uint32_t>(3000 * i), e->type == protocol::FrameType::key);
    ASSERT_TRUE(d);
    datagrams.push_back(std::move(*d));
  }
  // The key frame and the next frame come first.
  EXPECT_EQ((*play)->on_datagram(datagrams[0], 0), Playout::Outcome::buffered);
  EXPECT_EQ((*play)->on_datagram(datagrams[1], 1000), Playout::Outcome::buffered);
  EXPECT_FALSE((*play)->in_session());
  const protocol::Calibration c{800, 800, 320, 240, 640, 480, {}, {}};
  ASSERT_TRUE((*play)->start_session(kSsrc, protocol::kDefaultPayloadType, PointProfile::paper, c, std::nullopt, code));
  const auto released = (*play)->release_early();
  EXPECT_NE(released, Playout::Outcome::need_key_frame);
  EXPECT_NE(released, Playout::Outcome::dropped);
  EXPECT_NE((*play)->on_datagram(datagrams[2], 2000), Playout::Outcome::need_key_frame);
  const auto& n = (*play)->counters();
  EXPECT_EQ(n.datagrams, 3u);
  EXPECT_EQ(n.decoded, 3u);  // the held key frame, the held predicted one, and the live one
  EXPECT_EQ(n.undecodable, 0u);
  EXPECT_EQ(n.rejected, 0u);
  ASSERT_NE((*play)->sequence(), nullptr);
  // Nothing held twice: a second release has nothing to play.
  EXPECT_EQ((*play)->release_early(), Playout::Outcome::buffered);
  EXPECT_EQ((*play)->counters().datagrams, 3u);
}

// Datagrams lost in a run of 4 (version 2's frame number counts mod 4): the predicted frame
// after the gap carries the number the decoder expects, and only the RTP numbers' gap tells
// that its reference is gone. It must wait for a key frame, not decode against a stale state.
TEST(Playout, APredictedFrameAfterAGapOfFourWaitsForAKeyFrame) {
  DecoderOptions o;
  o.daemon.render = "none";
  o.daemon.playout_delay_ms = 0;  // go on past the gap at once
  int code = 0;
  auto play = Playout::create(o, code);
  ASSERT_TRUE(play) << play.error().message;
  auto encoder = protocol::FrameEncoder::create(protocol::CodecSettings{});
  ASSERT_TRUE(encoder);
  constexpr std::uint32_t kSsrc = 0x51;
  protocol::PacketSealer sealer(std::nullopt, kSsrc, 100);
  const protocol::Calibration c{800, 800, 320, 240, 640, 480, {}, {}};
  ASSERT_TRUE((*play)->start_session(kSsrc, protocol::kDefaultPayloadType, PointProfile::paper, c, std::nullopt, code));
  for (int i = 0; i < 7; ++i) {
    // A face that moves, so a stale reference would decode to other points.
    auto e = encoder->encode({some_points(3.0f * static_cast<float>(i)), static_cast<std::uint32_t>(3000 * i)});
    ASSERT_TRUE(e) << e.error().message;
    auto d = sealer.seal(e->bytes, static_cast<std::uint32_t>(3000 * i), e->type == protocol::FrameType::key);
    ASSERT_TRUE(d);
    if (i >= 2 && i <= 5) continue;  // frames 2..5 lost: frame 6's number is 2 mod 4, as frame 2's
    const auto out = (*play)->on_datagram(*d, 1000 * i);
    (void)(*play)->on_tick(1000 * i + 1);
    if (i == 6) {
      EXPECT_EQ(out, Playout::Outcome::need_key_frame);
    }
  }
  const auto& n = (*play)->counters();
  EXPECT_EQ(n.decoded, 2u);  // the key frame and frame 1; frame 6 not
  EXPECT_EQ(n.undecodable, 1u);
}

}  // namespace
}  // namespace mbasic::decoder
