// The stream's description of itself (docs/protocol.md section 5.1): the message, its
// fragments, and its datagrams through the sealer, the viewer's open_description and a
// session's PacketOpener; each rule [R35]-[R37] refused with the state unchanged.
#include "mbasic/protocol/description.hpp"

#include <algorithm>

#include <gtest/gtest.h>

#include "mbasic/protocol/secure.hpp"

namespace mbasic::protocol {
namespace {

StreamDescription example(PointProfile profile = PointProfile::paper) {
  StreamDescription d;
  d.params.ssrc = 0x1234abcd;
  d.params.payload_type = 100;
  d.params.quant_step_64 = 16;
  d.params.key_interval_ms = 1000;
  d.params.secure = true;
  d.params.profile = profile;
  d.params.tag_bytes = kShortTagBytes;
  d.calibration.fx = d.calibration.fy = 640;
  d.calibration.cx = 319.5;
  d.calibration.cy = 239.5;
  d.calibration.width = 640;
  d.calibration.height = 480;
  for (std::size_t k = 0; k < point_count(profile); ++k)
    d.calibration.neutral.set(static_cast<FeaturePointId>(k), Vec2(200.0f + 3.25f * k, 180.0f + 1.5f * k), 1.0f);
  return d;
}

Key test_key(std::uint8_t seed) {
  Key k{};
  for (std::size_t i = 0; i < k.size(); ++i) k[i] = static_cast<std::uint8_t>(seed + 13 * i);
  return k;
}

SessionNonce test_nonce() {
  SessionNonce n{};
  for (std::size_t i = 0; i < n.size(); ++i) n[i] = static_cast<std::uint8_t>(0xA0 + i);
  return n;
}

TEST(StreamDescription, RoundTripsAndLeavesTheJpegOut) {
  for (PointProfile profile : {PointProfile::paper, PointProfile::lip_contour}) {
    StreamDescription d = example(profile);
    d.calibration.jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3};
    const auto bytes = serialize_description(d);
    auto back = parse_description(bytes);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->params.ssrc, d.params.ssrc);
    EXPECT_EQ(back->params.payload_type, 100);
    EXPECT_EQ(back->params.profile, profile);
    EXPECT_EQ(back->params.tag_bytes, kShortTagBytes);
    EXPECT_TRUE(back->calibration.jpeg.empty());
    EXPECT_EQ(back->calibration.neutral.valid_mask, d.calibration.neutral.valid_mask);
    for (std::size_t k = 0; k < point_count(profile); ++k)
      EXPECT_EQ(back->calibration.neutral.position[k], d.calibration.neutral.position[k]);
    // One datagram's worth: a description of either profile is one fragment.
    EXPECT_LE(bytes.size(), kFragmentBytes);
  }
}

TEST(StreamDescription, AnythingButParamsThenCalibrationBreaksR37) {
  const StreamDescription d = example();
  const auto params = serialize(ControlMessage{d.params});
  const auto cal = serialize(ControlMessage{d.calibration});
  const auto good = serialize_description(d);
  const auto r37 = [](std::vector<std::uint8_t> bytes) {
    auto r = parse_description(bytes);
    return !r.ok() && r.error().detail == 37;
  };
  EXPECT_TRUE(r37(params));  // no calibration
  EXPECT_TRUE(r37({}));      // nothing
  std::vector<std::uint8_t> swapped = cal;
  swapped.insert(swapped.end(), params.begin(), params.end());
  EXPECT_TRUE(r37(swapped));  // calibration first
  std::vector<std::uint8_t> trailing = good;
  trailing.push_back(0);
  EXPECT_TRUE(r37(trailing));  // bytes after it
  std::vector<std::uint8_t> twice = params;
  twice.insert(twice.end(), params.begin(), params.end());
  EXPECT_TRUE(r37(twice));  // params twice
  StreamDescription with_jpeg = d;
  with_jpeg.calibration.jpeg = {0xFF, 0xD8, 0xFF, 0xE0};
  std::vector<std::uint8_t> jpeg = params;
  const auto cal_jpeg = serialize(ControlMessage{with_jpeg.calibration});
  jpeg.insert(jpeg.end(), cal_jpeg.begin(), cal_jpeg.end());
  EXPECT_TRUE(r37(jpeg));  // a neutral frame inside
  StreamDescription own_type = d;
  own_type.params.payload_type = kDescriptionPayloadType;
  EXPECT_TRUE(r37(serialize_description(own_type)));  // media in payload type 127
  // A field out of range inside keeps the control channel's rule.
  std::vector<std::uint8_t> bad_step = good;
  bad_step[5 + 4 + 1] = 0, bad_step[5 + 4 + 2] = 0;  // SessionParams' quantization step: 0
  auto r = parse_description(bad_step);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 33);
}

TEST(StreamDescription, FragmentsReassembleInAnyOrderAndBadOnesBreakR36) {
  std::vector<std::uint8_t> big(3 * kFragmentBytes + 17);
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = static_cast<std::uint8_t>(i * 31);
  auto parts = fragment_description(big, DescriptionKind::neutral_frame, 7);
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 4u);
  DescriptionAssembler a;
  // A session description between the neutral frame's fragments completes on its own.
  auto session = fragment_description(std::vector<std::uint8_t>(30, 1), DescriptionKind::session, 3);
  for (std::size_t i : {2u, 0u, 3u}) {
    auto r = a.add((*parts)[i]);
    ASSERT_TRUE(r.ok());
    EXPECT_FALSE(r->has_value());
    if (i == 0) {
      auto s = a.add((*session)[0]);
      ASSERT_TRUE(s.ok() && s->has_value());
      EXPECT_EQ((*s)->kind, DescriptionKind::session);
      EXPECT_EQ((*s)->bytes, std::vector<std::uint8_t>(30, 1));
    }
  }
  // Malformed fragments change nothing.
  const auto r36 = [&](std::vector<std::uint8_t> f) {
    auto r = a.add(f);
    return !r.ok() && r.error().detail == 36;
  };
  EXPECT_TRUE(r36({1, 0, 7, 0, 4}));        // header only
  EXPECT_TRUE(r36({1, 0, 7, 4, 4, 1}));     // index past the count
  EXPECT_TRUE(r36({1, 0, 7, 0, 0, 1}));     // count 0
  EXPECT_TRUE(r36({1, 0, 7, 1, 4, 1, 2}));  // a short fragment before the last
  EXPECT_TRUE(r36({2, 0, 7, 0, 1, 1}));     // an unknown kind
  std::vector<std::uint8_t> overlong((*parts)[0]);
  overlong.push_back(0);
  EXPECT_TRUE(r36(overlong));
  auto last = a.add((*parts)[1]);
  ASSERT_TRUE(last.ok());
  ASSERT_TRUE(last->has_value());
  EXPECT_EQ((*last)->kind, DescriptionKind::neutral_frame);
  EXPECT_EQ((*last)->bytes, big);
  // A fragment of a newer revision starts over.
  auto next = fragment_description(std::vector<std::uint8_t>(10, 5), DescriptionKind::neutral_frame, 8);
  ASSERT_TRUE(a.add((*parts)[0]).ok());
  auto whole = a.add((*next)[0]);
  ASSERT_TRUE(whole.ok() && whole->has_value());
  EXPECT_EQ((*whole)->bytes, std::vector<std::uint8_t>(10, 5));
  EXPECT_FALSE(
      fragment_description(std::vector<std::uint8_t>(kMaxFragments * kFragmentBytes + 1), DescriptionKind::session, 1)
          .ok());
}

TEST(StreamDescription, TheNeutralFrameIsOneCalibrationWithItsJpeg) {
  Calibration c = example().calibration;
  c.jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 9, 9, 9};
  auto back = parse_neutral_frame(serialize_neutral_frame(c));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->jpeg, c.jpeg);
  EXPECT_EQ(back->neutral.valid_mask, c.neutral.valid_mask);
  const auto r37 = [](std::vector<std::uint8_t> bytes) {
    auto r = parse_neutral_frame(bytes);
    return !r.ok() && r.error().detail == 37;
  };
  Calibration no_jpeg = c;
  no_jpeg.jpeg.clear();
  EXPECT_TRUE(r37(serialize_neutral_frame(no_jpeg)));
  EXPECT_TRUE(r37(serialize(ControlMessage{example().params})));
  auto trailing = serialize_neutral_frame(c);
  trailing.push_back(1);
  EXPECT_TRUE(r37(trailing));
}

TEST(DescriptionDatagrams, AViewerOpensThemWithThePreSharedKeyAlone) {
  const Key psk = test_key(3);
  const SessionNonce nonce = test_nonce();
  const std::uint32_t ssrc = 0x1234abcd;
  // Past the first sequence cycle: the prefix tells the place.
  PacketSealer sealer(derive_media_key(psk, nonce, ssrc), ssrc, (std::uint64_t{5} << 16) + 65530, 100, kShortTagBytes);
  const auto bytes = serialize_description(example());
  auto parts = fragment_description(bytes, DescriptionKind::session, 1);
  ASSERT_TRUE(parts.ok());
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(sealer.seal(std::vector<std::uint8_t>{0x80}, 0, false).ok());  // frames before it
  const std::uint64_t at = sealer.next_extended_sequence();
  auto datagram = sealer.seal_description((*parts)[0], 9000, nonce);
  ASSERT_TRUE(datagram.ok());
  auto opened = open_description(*datagram, psk);
  ASSERT_TRUE(opened.ok()) << opened.error().message;
  EXPECT_EQ(opened->ssrc, ssrc);
  EXPECT_EQ(opened->extended_sequence, at);
  EXPECT_EQ(opened->encoder_nonce, nonce);
  EXPECT_EQ(opened->media_key, derive_media_key(psk, nonce, ssrc));
  EXPECT_EQ(opened->fragment, (*parts)[0]);
  // The neutral points are not in clear: the fragment's bytes are not in the datagram.
  const auto& f = (*parts)[0];
  EXPECT_EQ(std::search(datagram->begin(), datagram->end(), f.begin() + 40, f.begin() + 60), datagram->end());

  // Another key, any flipped byte (header, prefix, body, tag): refused.
  auto wrong = open_description(*datagram, test_key(4));
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.error().detail, 27);
  for (std::size_t i = 0; i < datagram->size(); i += 7) {
    auto bad = *datagram;
    bad[i] ^= 0x10;
    EXPECT_FALSE(open_description(bad, psk).ok()) << "byte " << i;
  }
  // The prefix's version [R35]; too short for prefix and tag [R35]; a media datagram [R24].
  auto v2 = *datagram;
  v2[kRtpHeaderBytes] = 2;
  auto r = open_description(v2, psk);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 35);
  r = open_description(std::span(*datagram).first(kRtpHeaderBytes + kDescriptionPrefixBytes + kTagBytes - 1), psk);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 35);
  auto media = sealer.seal(std::vector<std::uint8_t>{0x80}, 0, false);
  r = open_description(*media, psk);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 24);
}

TEST(DescriptionDatagrams, ASessionsOpenerTakesThemInItsSequenceAndMarksThem) {
  const Key psk = test_key(9);
  const SessionNonce nonce = test_nonce();
  const std::uint32_t ssrc = 77;
  const Key media = derive_media_key(psk, nonce, ssrc);
  PacketSealer sealer(media, ssrc, 100, 96, kShortTagBytes);
  PacketOpener opener(media, ssrc, 96, kShortTagBytes);
  auto frame = sealer.seal(std::vector<std::uint8_t>{0x80, 1}, 0, true);
  auto desc = sealer.seal_description(std::vector<std::uint8_t>{0, 0, 1, 0, 1, 42}, 0, nonce);
  auto frame2 = sealer.seal(std::vector<std::uint8_t>{0x80, 2}, 3000, false);
  for (auto* d : {&frame, &desc, &frame2}) ASSERT_TRUE(d->ok());
  auto a = opener.open(*frame);
  ASSERT_TRUE(a.ok());
  EXPECT_FALSE(a->description);
  // A description with a broken version is refused and moves nothing.
  auto v9 = *desc;
  v9[kRtpHeaderBytes] = 9;
  const auto received = opener.sequence().received();
  auto refused = opener.open(v9);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().detail, 35);
  EXPECT_EQ(opener.sequence().received(), received);
  auto b = opener.open(*desc);
  ASSERT_TRUE(b.ok()) << b.error().message;
  EXPECT_TRUE(b->description);
  EXPECT_EQ(b->payload, (std::vector<std::uint8_t>{0, 0, 1, 0, 1, 42}));
  auto c = opener.open(*frame2);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(opener.sequence().lost(), 0);  // one sequence: no gap where the description was
  // A replayed description is a replay.
  auto again = opener.open(*desc);
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.error().code, ErrorCode::replayed);
}

TEST(DescriptionDatagrams, UnkeyedStreamsCarryTheFragmentInClear) {
  PacketSealer sealer(std::nullopt, 5, 0, 96);
  auto desc = sealer.seal_description(std::vector<std::uint8_t>{0, 1, 0, 1, 42}, 0, test_nonce());
  ASSERT_TRUE(desc.ok());
  EXPECT_EQ(desc->size(), kRtpHeaderBytes + kDescriptionPrefixBytes + 5);
  auto opened = open_description(*desc, std::nullopt);
  ASSERT_TRUE(opened.ok());
  EXPECT_FALSE(opened->media_key.has_value());
  EXPECT_EQ(opened->fragment, (std::vector<std::uint8_t>{0, 1, 0, 1, 42}));
}

}  // namespace
}  // namespace mbasic::protocol
