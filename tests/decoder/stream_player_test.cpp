// The receive core (decoder/stream_player.hpp) every viewer runs: sessions out of band and in
// band, reorder, loss, late datagrams, the gap's key-frame wait, forgeries, replays, joined
// datagrams paced or at once. The datagrams are the real codec's and sealer's; a recording
// sink stands for the display.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "codec_points.hpp"
#include "default_head.hpp"
#include "mbasic/decoder/stream_player.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::decoder {
namespace {

using O = StreamOutcome;
constexpr std::uint32_t kSsrc = 0x5eed0001;
constexpr std::uint32_t kTicks = 3000;  // 90 kHz at 30 frames a second
const protocol::Key kPsk = [] {
  protocol::Key k{};
  k.fill(0x42);
  return k;
}();
const protocol::SessionNonce kNonce = [] {
  protocol::SessionNonce n{};
  n.fill(0x17);
  return n;
}();

protocol::Calibration camera_calibration() { return {800, 800, 320, 240, 640, 480, {}, {}}; }

const FaceModel& face() { return mbasic::testing::default_face(); }

// What the core played, in order.
struct Recorder : StreamSink {
  std::vector<std::uint32_t> frames;  // timestamps
  std::vector<std::uint64_t> hashes;
  std::vector<bool> keys;
  std::vector<std::string> events;  // "session", "frame", "undecodable", "neutral", "refused"
  int sessions = 0, undecodable = 0, neutral = 0, refused = 0;
  bool refuse_sessions = false;
  Result<void> on_session(const StreamSession&, const PinholeCamera&) override {
    if (refuse_sessions) return make_error(ErrorCode::io_error, "the display cannot follow");
    ++sessions;
    events.push_back("session");
    return {};
  }
  void on_frame(const PlayedFrame& f) override {
    frames.push_back(f.frame.timestamp);
    hashes.push_back(f.state_hash);
    keys.push_back(f.key);
    events.push_back("frame");
  }
  void on_undecodable(const Error&, bool) override {
    ++undecodable;
    events.push_back("undecodable");
  }
  void on_neutral_frame(const protocol::Calibration&) override {
    ++neutral;
    events.push_back("neutral");
  }
  void on_refused(const Error&) override {
    ++refused;
    events.push_back("refused");
  }
};

// The encoder's side: frames, sealed, and the stream's description.
struct Sender {
  protocol::FrameEncoder encoder = *protocol::FrameEncoder::create(protocol::CodecSettings{});
  protocol::PacketSealer sealer;
  std::vector<std::uint64_t> hashes;  // the encoder's state after each frame
  std::uint32_t ssrc;
  std::optional<protocol::Key> key;
  explicit Sender(std::optional<protocol::Key> psk = std::nullopt, std::uint32_t s = kSsrc, std::uint64_t first = 1000)
      : sealer(psk ? std::optional(protocol::derive_media_key(*psk, kNonce, s)) : std::nullopt, s, first),
        ssrc(s),
        key(psk) {}
  // Frame i, alone in its datagram.
  std::vector<std::uint8_t> frame(int i) { return joined({i}); }
  // Frames in one datagram (--frames-per-packet).
  std::vector<std::uint8_t> joined(std::vector<int> is) {
    std::vector<protocol::EncodedFrame> encoded;
    for (int i : is) {
      auto e = encoder.encode(
          {mbasic::testing::codec_points(2.0f * static_cast<float>(i)), kTicks * static_cast<std::uint32_t>(i)});
      EXPECT_TRUE(e) << e.error().message;
      hashes.push_back(encoder.state_hash());
      encoded.push_back(std::move(*e));
    }
    auto payload = encoded.size() == 1 ? encoded[0].bytes : *protocol::join_frames(encoded);
    auto d = sealer.seal(payload, kTicks * static_cast<std::uint32_t>(is.front()),
                         encoded[0].type == protocol::FrameType::key);
    EXPECT_TRUE(d);
    return *d;
  }
  protocol::StreamDescription description() const {
    protocol::StreamDescription d;
    d.params.ssrc = ssrc;
    d.params.secure = key.has_value();
    d.calibration = camera_calibration();
    return d;
  }
  // The description's datagrams (one fragment: the calibration has no JPEG).
  std::vector<std::vector<std::uint8_t>> describe(const protocol::StreamDescription& d, std::uint16_t revision = 1) {
    auto fragments = *protocol::fragment_description(protocol::serialize_description(d),
                                                     protocol::DescriptionKind::session, revision);
    std::vector<std::vector<std::uint8_t>> out;
    for (const auto& f : fragments) out.push_back(*sealer.seal_description(f, 0, kNonce));
    return out;
  }
  std::vector<std::vector<std::uint8_t>> describe() { return describe(description()); }
};

StreamSession out_of_band_session() {
  StreamSession s;
  s.ssrc = kSsrc;
  s.calibration = camera_calibration();
  return s;
}

StreamSettings settings(std::int64_t delay_us = 30000, bool in_band = false) {
  StreamSettings s;
  s.playout_delay_us = delay_us;
  s.in_band = in_band;
  return s;
}

TEST(StreamPlayer, InOrderEveryFramePlaysExactlyAndTheHeadIsDeformed) {
  Recorder r;
  StreamPlayer p(face(), settings(), r);
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  Sender s;
  for (int i = 0; i < 10; ++i) EXPECT_EQ(p.on_datagram(s.frame(i), 1000 * i), O::decoded);
  EXPECT_EQ(r.hashes, s.hashes);
  EXPECT_TRUE(r.keys.front());
  EXPECT_EQ(p.counters().decoded, 10u);
  EXPECT_EQ(p.counters().key_frames, 1u);
  ASSERT_TRUE(p.latest());
  std::vector<glm::vec3> expected;
  face().deform(p.latest()->params, expected);
  EXPECT_EQ(p.deformed(), expected);
}

TEST(StreamPlayer, SwappedDatagramsArePutBackInOrder) {
  Recorder r;
  StreamPlayer p(face(), settings(), r);
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  Sender s;
  std::vector<std::vector<std::uint8_t>> d;
  for (int i = 0; i < 6; ++i) d.push_back(s.frame(i));
  std::swap(d[2], d[3]);
  for (int i = 0; i < 6; ++i) (void)p.on_datagram(d[i], 1000 * i);
  EXPECT_EQ(r.frames, (std::vector<std::uint32_t>{0, kTicks, 2 * kTicks, 3 * kTicks, 4 * kTicks, 5 * kTicks}));
  EXPECT_EQ(r.hashes, s.hashes);
  EXPECT_EQ(p.counters().gaps, 0u);
}

TEST(StreamPlayer, ALostDatagramIsWaitedForTheDelayThenTheNextPredictedFrameWaitsForAKeyFrame) {
  Recorder r;
  StreamPlayer p(face(), settings(30000), r);
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  Sender s;
  (void)p.on_datagram(s.frame(0), 0);
  (void)p.on_datagram(s.frame(1), 1000);
  (void)s.frame(2);  // lost
  EXPECT_EQ(p.on_datagram(s.frame(3), 3000), O::held);
  EXPECT_EQ(p.on_tick(20000), O::held);  // still waiting for frame 2
  EXPECT_EQ(p.on_tick(33001), O::need_key_frame);
  EXPECT_EQ(p.counters().gaps, 1u);
  EXPECT_EQ(p.counters().undecodable, 1u);
  EXPECT_EQ(r.frames.size(), 2u);
  // A key frame mends it.
  s.encoder.request_key_frame();
  EXPECT_EQ(p.on_datagram(s.frame(4), 40000), O::decoded);
  EXPECT_TRUE(r.keys.back());
  EXPECT_EQ(r.hashes.back(), s.hashes.back());
}

TEST(StreamPlayer, ADatagramAfterItsTurnIsDroppedAndCounted) {
  Recorder r;
  StreamPlayer p(face(), settings(0), r);  // no delay: a gap is given up at once
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  Sender s;
  const auto d0 = s.frame(0), d1 = s.frame(1), d2 = s.frame(2);
  (void)p.on_datagram(d0, 0);
  (void)p.on_datagram(d2, 1000);  // frame 1 given up
  EXPECT_EQ(p.on_datagram(d1, 2000), O::dropped);
  EXPECT_EQ(p.counters().too_late, 1u);
  EXPECT_EQ(p.counters().gaps, 1u);
}

// Version 2's frame number counts mod 4: after a gap of four the predicted frame carries the
// number the decoder expects, and only the RTP numbers' gap tells that its reference is gone.
TEST(StreamPlayer, APredictedFrameAfterAGapOfFourWaitsForAKeyFrame) {
  Recorder r;
  StreamPlayer p(face(), settings(0), r);
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  Sender s;
  for (int i = 0; i < 7; ++i) {
    const auto d = s.frame(i);
    if (i >= 2 && i <= 5) continue;
    const auto out = p.on_datagram(d, 1000 * i);
    if (i == 6) {
      EXPECT_EQ(out, O::need_key_frame);
    }
  }
  EXPECT_EQ(p.counters().decoded, 2u);
  EXPECT_EQ(p.counters().undecodable, 1u);
}

TEST(StreamPlayer, ForgedAndReplayedDatagramsChangeNothing) {
  Recorder r;
  StreamSession session = out_of_band_session();
  session.media_key = protocol::derive_media_key(kPsk, kNonce, kSsrc);
  StreamPlayer p(face(), settings(), r);
  ASSERT_TRUE(p.start_session(session));
  Sender s(kPsk);
  const auto d0 = s.frame(0);
  EXPECT_EQ(p.on_datagram(d0, 0), O::decoded);
  auto forged = s.frame(1);
  forged.back() ^= 1;
  EXPECT_EQ(p.on_datagram(forged, 1000), O::rejected);
  EXPECT_EQ(p.on_datagram(d0, 1500), O::dropped);  // a replay
  EXPECT_EQ(p.on_datagram(std::vector<std::uint8_t>{1, 2, 3}, 1600), O::rejected);
  EXPECT_EQ(p.counters().rejected, 2u);
  EXPECT_EQ(p.counters().replayed, 1u);
  EXPECT_EQ(r.refused, 2);
  EXPECT_EQ(p.counters().decoded, 1u);
  // The stream goes on as if they had never come (frame 1 is lost: a key frame after it).
  s.encoder.request_key_frame();
  (void)p.on_datagram(s.frame(2), 100000);
  EXPECT_EQ(p.on_tick(200000), O::decoded);
  EXPECT_EQ(r.hashes.back(), s.hashes.back());
}

TEST(StreamPlayer, OutOfBandTheDatagramsBeforeTheSessionAreHeldAndPlayedOnceItStarts) {
  Recorder r;
  StreamPlayer p(face(), settings(), r);
  Sender s;
  EXPECT_EQ(p.on_datagram(s.frame(0), 0), O::held);
  EXPECT_EQ(p.on_datagram(s.frame(1), 1000), O::held);
  EXPECT_FALSE(p.in_session());
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  EXPECT_EQ(p.release_early(), O::decoded);
  EXPECT_EQ(p.on_datagram(s.frame(2), 2000), O::decoded);
  EXPECT_EQ(r.hashes, s.hashes);
  EXPECT_EQ(p.release_early(), O::held);  // nothing held twice
  EXPECT_EQ(p.counters().datagrams, 3u);
}

TEST(StreamPlayer, OutOfBandAtMostTwoSecondsAreHeldBeforeTheSession) {
  Recorder r;
  StreamPlayer p(face(), settings(), r);
  Sender s;
  for (std::size_t i = 0; i < StreamSettings::kEarlyHeld; ++i) EXPECT_EQ(p.on_datagram(s.frame(int(i)), 0), O::held);
  EXPECT_EQ(p.on_datagram(s.frame(int(StreamSettings::kEarlyHeld)), 0), O::dropped);
}

TEST(StreamPlayer, AnUnusableCameraOrARefusingDisplayStartsNoSession) {
  Recorder r;
  StreamPlayer p(face(), settings(), r);
  StreamSession bad = out_of_band_session();
  bad.calibration.width = 0;
  EXPECT_FALSE(p.start_session(bad));
  r.refuse_sessions = true;
  EXPECT_FALSE(p.start_session(out_of_band_session()));
  EXPECT_FALSE(p.in_session());
  EXPECT_EQ(p.counters().sessions, 0u);
}

TEST(StreamPlayer, InBandTheDescriptionStartsTheSessionAndWhatCameBeforeWaits) {
  Recorder r;
  StreamSettings st = settings(30000, true);
  st.psk = kPsk;
  StreamPlayer p(face(), st, r);
  Sender s(kPsk);
  EXPECT_EQ(p.on_datagram(s.frame(0), 0), O::waiting);  // cannot be checked yet
  const auto description = s.describe();
  ASSERT_EQ(description.size(), 1u);
  EXPECT_EQ(p.on_datagram(description[0], 1000), O::session);
  ASSERT_TRUE(p.in_session());
  EXPECT_EQ(p.session().encoder_nonce, kNonce);
  EXPECT_TRUE(p.session().media_key);
  s.encoder.request_key_frame();
  EXPECT_EQ(p.on_datagram(s.frame(1), 2000), O::decoded);
  EXPECT_TRUE(r.keys.front());
  EXPECT_EQ(r.hashes.back(), s.hashes.back());
  EXPECT_EQ(p.counters().sessions, 1u);
  EXPECT_EQ(p.counters().datagrams, 3u);
  EXPECT_EQ(r.events, (std::vector<std::string>{"session", "frame"}));
}

TEST(StreamPlayer, InASessionTheCarouselGivesTheNeutralFrameOnceWhole) {
  Recorder r;
  StreamPlayer p(face(), settings(30000, true), r);
  Sender s;
  ASSERT_EQ(p.on_datagram(s.describe()[0], 0), O::session);
  protocol::Calibration neutral = camera_calibration();
  neutral.neutral = mbasic::testing::codec_points(0);
  neutral.jpeg.assign(3000, 0xab);  // three fragments' worth, after JPEG's start of image
  neutral.jpeg[0] = 0xFF;
  neutral.jpeg[1] = 0xD8;
  auto fragments = *protocol::fragment_description(protocol::serialize_neutral_frame(neutral),
                                                   protocol::DescriptionKind::neutral_frame, 1);
  ASSERT_EQ(fragments.size(), 3u);
  EXPECT_EQ(p.on_datagram(*s.sealer.seal_description(fragments[0], 0, kNonce), 1000), O::described);
  EXPECT_EQ(p.on_datagram(*s.sealer.seal_description(fragments[1], 0, kNonce), 2000), O::described);
  EXPECT_EQ(p.on_datagram(*s.sealer.seal_description(fragments[2], 0, kNonce), 3000), O::neutral_frame);
  EXPECT_EQ(r.events, (std::vector<std::string>{"session", "neutral"}));
  EXPECT_EQ(p.counters().neutral_frames, 1u);
  EXPECT_EQ(p.counters().descriptions, 3u);
}

TEST(StreamPlayer, InBandTheWrongKeySeesNothingAndAForgedDescriptionIsRefused) {
  Recorder r;
  StreamSettings st = settings(30000, true);
  protocol::Key wrong = kPsk;
  wrong[0] ^= 1;
  st.psk = wrong;
  StreamPlayer p(face(), st, r);
  Sender s(kPsk);
  EXPECT_EQ(p.on_datagram(s.describe()[0], 0), O::rejected);
  EXPECT_EQ(p.on_datagram(s.frame(0), 1000), O::waiting);
  EXPECT_FALSE(p.in_session());
  EXPECT_EQ(r.refused, 1);
  // A description that names another SSRC than its datagram's ([R37]).
  Recorder r2;
  StreamSettings st2 = settings(30000, true);
  st2.psk = kPsk;
  StreamPlayer q(face(), st2, r2);
  auto other = s.description();
  other.params.ssrc = kSsrc + 1;
  EXPECT_EQ(q.on_datagram(s.describe(other, 2)[0], 0), O::rejected);
  EXPECT_FALSE(q.in_session());
}

TEST(StreamPlayer, InBandADescriptionOfAnotherSsrcStartsTheNextSessionAndANewKeyEndsIt) {
  Recorder r;
  StreamSettings st = settings(30000, true);
  StreamPlayer p(face(), st, r);  // unauthenticated
  Sender first(std::nullopt, kSsrc), second(std::nullopt, kSsrc + 7, 5000);
  EXPECT_EQ(p.on_datagram(first.describe()[0], 0), O::session);
  EXPECT_EQ(p.on_datagram(first.frame(0), 1000), O::decoded);
  EXPECT_EQ(p.on_datagram(second.describe()[0], 2000), O::session);
  EXPECT_EQ(p.ssrc(), kSsrc + 7);
  EXPECT_EQ(p.on_datagram(first.frame(1), 3000), O::rejected);  // the old stream's
  EXPECT_EQ(p.on_datagram(second.frame(0), 4000), O::decoded);
  EXPECT_EQ(p.counters().sessions, 2u);
  p.set_key(kPsk);
  EXPECT_FALSE(p.in_session());
  EXPECT_EQ(p.on_datagram(second.frame(1), 5000), O::waiting);
}

TEST(StreamPlayer, AJoinedDatagramsFramesPlayAtOnceOrPacedAtTheirCaptureTimes) {
  Sender s1, s2;
  const auto once = s1.joined({0, 1, 2});
  const auto paced_datagram = s2.joined({0, 1, 2});
  Recorder at_once;
  StreamPlayer p(face(), settings(), at_once);
  ASSERT_TRUE(p.start_session(out_of_band_session()));
  EXPECT_EQ(p.on_datagram(once, 0), O::decoded);
  EXPECT_EQ(at_once.frames.size(), 3u);
  EXPECT_EQ(at_once.hashes, s1.hashes);

  Recorder paced;
  StreamSettings st = settings();
  st.pace_joined_frames = true;
  StreamPlayer q(face(), st, paced);
  ASSERT_TRUE(q.start_session(out_of_band_session()));
  EXPECT_EQ(q.on_datagram(paced_datagram, 0), O::decoded);
  EXPECT_EQ(paced.frames.size(), 1u);
  EXPECT_EQ(q.on_tick(33000), O::held);  // frame 1 is due at 33.3 ms
  EXPECT_EQ(q.on_tick(33334), O::decoded);
  EXPECT_EQ(paced.frames.size(), 2u);
  EXPECT_EQ(q.flush(), O::decoded);
  EXPECT_EQ(paced.hashes, s2.hashes);
}

TEST(StreamPlayer, OutcomesRankAsDocumented) {
  EXPECT_EQ(more_telling(O::decoded, O::need_key_frame), O::need_key_frame);
  EXPECT_EQ(more_telling(O::session, O::neutral_frame), O::session);
  EXPECT_EQ(more_telling(O::neutral_frame, O::decoded), O::neutral_frame);
  EXPECT_EQ(more_telling(O::concealed, O::decoded), O::decoded);
  EXPECT_EQ(more_telling(O::undecodable, O::concealed), O::concealed);
  EXPECT_EQ(more_telling(O::described, O::undecodable), O::undecodable);
  EXPECT_EQ(more_telling(O::rejected, O::described), O::described);
  EXPECT_EQ(more_telling(O::dropped, O::rejected), O::rejected);
  EXPECT_EQ(more_telling(O::held, O::dropped), O::dropped);
  EXPECT_EQ(more_telling(O::waiting, O::held), O::held);
}

}  // namespace
}  // namespace mbasic::decoder
