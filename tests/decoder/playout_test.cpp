// The decoder's playout: what it adds to the receive core (stream_player_test.cpp tests the
// core): the --params-out lines, the summary, concealment's count, the session's exit codes.
#include <gtest/gtest.h>

#include <string>

#include "codec_points.hpp"
#include "mbasic/protocol.hpp"
#include "playout.hpp"
#include "stream_lines.hpp"

namespace mbasic::decoder {
namespace {

constexpr std::uint32_t kSsrc = 0x1234abcd;

StreamSession session() {
  StreamSession s;
  s.ssrc = kSsrc;
  s.calibration = {800, 800, 320, 240, 640, 480, {}, {}};
  return s;
}

TEST(Playout, EachFrameWritesItsParamsLineAndTheSummaryCountsTheStream) {
  DecoderOptions o;
  o.daemon.render = "none";
  o.daemon.params_out = (mbasic::testing::scratch_dir() / "playout_params.jsonl").string();
  int code = 0;
  auto play = Playout::create(o, std::nullopt, code);
  ASSERT_TRUE(play) << play.error().message;
  ASSERT_TRUE((*play)->start_session(session(), code));
  auto encoder = protocol::FrameEncoder::create(protocol::CodecSettings{});
  ASSERT_TRUE(encoder);
  protocol::PacketSealer sealer(std::nullopt, kSsrc, 100);
  std::vector<std::uint64_t> hashes;
  for (int i = 0; i < 3; ++i) {
    auto e =
        encoder->encode({mbasic::testing::codec_points(static_cast<float>(i)), static_cast<std::uint32_t>(3000 * i)});
    ASSERT_TRUE(e) << e.error().message;
    hashes.push_back(encoder->state_hash());
    auto d = sealer.seal(e->bytes, static_cast<std::uint32_t>(3000 * i), e->type == protocol::FrameType::key);
    ASSERT_TRUE(d);
    EXPECT_EQ((*play)->on_datagram(*d, 1000 * i), Playout::Outcome::decoded);
  }
  (*play)->write_summary();
  const auto lines = mbasic::testing::json_lines(o.daemon.params_out);
  ASSERT_EQ(lines.size(), 4u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(lines[i]["kind"], "params");
    EXPECT_EQ(lines[i]["ts90k"], 3000 * i);
    EXPECT_EQ(lines[i]["state_hash"], hashes[i]);
    EXPECT_EQ(lines[i]["recv_us"], 1000 * i);
    EXPECT_TRUE(lines[i]["params"].contains("jaw"));
    EXPECT_TRUE(lines[i]["pose"].contains("yaw"));
  }
  EXPECT_EQ(lines[3]["kind"], "summary");
  EXPECT_EQ(lines[3]["decoded"], 3);
  EXPECT_EQ(lines[3]["datagrams"], 3);
  EXPECT_EQ(lines[3]["rendered"], 0);  // --render none
}

// A datagram that does not decode is concealed (the held face), and counted so.
TEST(Playout, AnUndecodableDatagramIsConcealed) {
  DecoderOptions o;
  o.daemon.render = "none";
  o.daemon.playout_delay_ms = 0;
  int code = 0;
  auto play = Playout::create(o, std::nullopt, code);
  ASSERT_TRUE(play) << play.error().message;
  ASSERT_TRUE((*play)->start_session(session(), code));
  auto encoder = protocol::FrameEncoder::create(protocol::CodecSettings{});
  protocol::PacketSealer sealer(std::nullopt, kSsrc, 100);
  for (int i = 0; i < 7; ++i) {
    auto e = encoder->encode(
        {mbasic::testing::codec_points(3.0f * static_cast<float>(i)), static_cast<std::uint32_t>(3000 * i)});
    auto d = sealer.seal(e->bytes, static_cast<std::uint32_t>(3000 * i), e->type == protocol::FrameType::key);
    if (i >= 2 && i <= 5) continue;
    (void)(*play)->on_datagram(*d, 1000 * i);
  }
  EXPECT_EQ((*play)->counters().concealed, 1u);
  EXPECT_EQ((*play)->counters().stream.undecodable, 1u);
}

TEST(Playout, AnUnusableCameraIsExitEleven) {
  DecoderOptions o;
  o.daemon.render = "none";
  int code = 0;
  auto play = Playout::create(o, std::nullopt, code);
  ASSERT_TRUE(play) << play.error().message;
  StreamSession s = session();
  s.calibration.fx = -1;
  EXPECT_FALSE((*play)->start_session(s, code));
  EXPECT_EQ(code, 11);
  EXPECT_FALSE((*play)->in_session());
}

}  // namespace
}  // namespace mbasic::decoder
