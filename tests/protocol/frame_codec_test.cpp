// The codec's tests, one file as frame_codec.cpp is one: each rule of docs/protocol.md section 4
// has its test here, the encoder and decoder run against each other.
#include "mbasic/protocol/frame_codec.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "face_tracks.hpp"

namespace mbasic::protocol {
namespace {

std::vector<testing::TrackFrame> short_track(std::uint32_t seed = 3, double seconds = 4.0) {
  testing::TrackSettings s;
  s.seconds = seconds;
  s.seed = seed;
  return testing::make_face_tracks(s);
}

Frame frame_of(const testing::TrackFrame& f) { return Frame{f.points, f.timestamp_90k}; }

TEST(FrameCodec, RoundTripKeepsBothSidesIdenticalAndWithinHalfAStep) {
  // Plain rounding (no rate-distortion choice), each bitstream version.
  for (unsigned version : {1u, 2u})
    for (double q : {0.125, 0.25, 0.5, 1.0}) {
      SCOPED_TRACE(::testing::Message() << "version " << version << ", q " << q);
      CodecSettings settings;
      settings.quant_step_px = q;
      settings.version = version;
      settings.rd_lambda = 0;
      auto enc = FrameEncoder::create(settings);
      ASSERT_TRUE(enc.ok());
      FrameDecoder dec;
      for (const auto& f : short_track()) {
        auto e = enc->encode(frame_of(f));
        ASSERT_TRUE(e.ok()) << e.error().message;
        auto d = dec.decode(e->bytes);
        ASSERT_TRUE(d.ok()) << d.error().message;
        ASSERT_EQ(dec.state_hash(), enc->state_hash());
        EXPECT_EQ(d->timestamp, f.timestamp_90k);
        EXPECT_EQ(d->points.valid_mask, f.points.valid_mask);
        for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
          if (!f.points.valid(static_cast<FeaturePointId>(i))) continue;
          EXPECT_LE(std::abs(d->points.position[i].x - f.points.position[i].x), q / 2 + 1e-9);
          EXPECT_LE(std::abs(d->points.position[i].y - f.points.position[i].y), q / 2 + 1e-9);
          EXPECT_EQ(d->points.position[i], enc->reconstruction().points.position[i]);
        }
      }
    }
}

TEST(FrameCodec, RateDistortionChoiceSavesBitsAndTheDecoderFollowsExactly) {
  // The choice against plain rounding at the same step, on 6 s of the stand-in track, at the
  // default (step 1/4, lambda 0.15) and the low-rate point (step 1, lambda 0.3): fewer bytes,
  // the decoder exact after every frame, and the error bounded by what a bit is worth (a
  // residual is kept whenever moving it costs more than it saves).
  struct Point {
    double q, lambda, max_bytes_ratio;
  };
  for (const Point point : {Point{0.25, CodecSettings{}.rd_lambda, 0.995}, Point{1.0, 0.3, 0.9}})
    for (unsigned version : {1u, 2u}) {
      SCOPED_TRACE(::testing::Message() << "version " << version << ", q " << point.q);
      std::size_t bytes[2] = {0, 0};
      double worst[2] = {0, 0}, sum_sq[2] = {0, 0}, input_sq = 0;
      std::size_t n = 0;
      for (int rd = 0; rd < 2; ++rd) {
        CodecSettings settings;
        settings.version = version;
        settings.quant_step_px = point.q;
        settings.rd_lambda = rd ? point.lambda : 0.0;
        auto enc = FrameEncoder::create(settings).value();
        FrameDecoder dec;
        n = 0;
        for (const auto& f : short_track(3, 6.0)) {
          auto e = enc.encode(frame_of(f)).value();
          bytes[rd] += e.bytes.size();
          auto d = dec.decode(e.bytes);
          ASSERT_TRUE(d.ok()) << d.error().message;
          ASSERT_EQ(dec.state_hash(), enc.state_hash());
          for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
            if (!f.points.valid(i) || !f.truth.valid(i)) continue;
            const Vec2 err = d->points.position[i] - f.truth.position[i],
                       own = f.points.position[i] - f.truth.position[i];
            worst[rd] = std::max({worst[rd], std::abs(err.x), std::abs(err.y)});
            sum_sq[rd] += (err.x * err.x + err.y * err.y) / 2;
            if (rd) input_sq += (own.x * own.x + own.y * own.y) / 2;
            ++n;
          }
        }
      }
      EXPECT_LT(bytes[1], point.max_bytes_ratio * bytes[0]);
      // To the truth (the track's jitter-free points): the held residuals cost some error, a
      // bounded amount (a residual is kept once moving it costs more than lambda per bit saved).
      const double q = point.q;  // rounding's own: q^2 / 12 more variance
      EXPECT_LT(std::sqrt(sum_sq[0] / n), std::sqrt(input_sq / n + q * q / 12) + 0.02);
      EXPECT_LT(std::sqrt(sum_sq[1] / n), std::sqrt(input_sq / n) + 0.6);
      EXPECT_LT(worst[1], 3.0);
    }
}

// The track's frame with the lip contour added.
Frame with_contour(const testing::TrackFrame& f) {
  Frame out = frame_of(f);
  testing::add_lip_contour(out.points);
  return out;
}

// The decoder takes the frame: the encoder's state, the same points, each within half a step
// of 0.25 px (plain rounding).
void decodes_within_half_a_step(const FrameEncoder& enc, FrameDecoder& dec, const EncodedFrame& e, const Frame& f) {
  auto d = dec.decode(e.bytes);
  ASSERT_TRUE(d.ok()) << d.error().message;
  ASSERT_EQ(dec.state_hash(), enc.state_hash());
  EXPECT_EQ(d->points.valid_mask, f.points.valid_mask);
  for (std::size_t k = 0; k < kMaxPointCount; ++k) {
    if (!f.points.valid(k)) continue;
    EXPECT_LE(std::abs(d->points.position[k].x - f.points.position[k].x), 0.125 + 1e-9) << k;
    EXPECT_LE(std::abs(d->points.position[k].y - f.points.position[k].y), 0.125 + 1e-9) << k;
  }
}

TEST(FrameCodecProfiles, ProfileOneCarriesTheLipContourExactly) {
  CodecSettings settings;
  settings.profile = Profile::lip_contour;
  settings.quant_step_px = 0.25;
  settings.rd_lambda = 0;  // plain rounding: every point within half a step
  auto enc = FrameEncoder::create(settings).value();
  FrameDecoder dec({}, Profile::lip_contour);
  const auto track = short_track(5, 3.0);
  for (std::size_t i = 0; i < track.size(); ++i) {
    Frame f = with_contour(track[i]);
    if (i % 17 == 5)  // the contour comes and goes (a tracker that loses the lips)
      for (std::size_t k = 0; k < kLipContourCount; ++k) f.points.clear(lip_contour_id(k));
    auto e = enc.encode(f);
    ASSERT_TRUE(e.ok()) << e.error().message;
    const auto header = parse_payload_header(e->bytes);
    ASSERT_TRUE(header.ok());
    EXPECT_EQ(header->profile, 1u);
    decodes_within_half_a_step(enc, dec, *e, f);
  }
}

TEST(FrameCodecProfiles, ProfileZeroDropsTheContourAndItsBitstreamIsUnchanged) {
  // Profile 0's encoder sends the 23 whatever the analyzer found: the same bytes as without
  // the contour, so decoders of profile 0 (older ones too) read it.
  auto with = FrameEncoder::create({}).value();
  auto without = FrameEncoder::create({}).value();
  FrameDecoder dec;
  for (const auto& t : short_track(6, 2.0)) {
    const auto a = with.encode(with_contour(t)).value();
    const auto b = without.encode(frame_of(t)).value();
    ASSERT_EQ(a.bytes, b.bytes);
    auto d = dec.decode(a.bytes);
    ASSERT_TRUE(d.ok());
    EXPECT_FALSE(d->points.valid(lip_contour_id(0)));
  }
  // A profile 0 session refuses profile 1 payloads, and the reverse, state unchanged.
  CodecSettings one;
  one.profile = Profile::lip_contour;
  auto enc1 = FrameEncoder::create(one).value();
  const auto p1 = enc1.encode(with_contour(short_track(6, 1.0)[0])).value();
  const auto hash = dec.state_hash();
  auto r = dec.decode(p1.bytes);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 3);
  EXPECT_NE(r.error().message.find("the session's is 0"), std::string::npos) << r.error().message;
  EXPECT_EQ(dec.state_hash(), hash);
  FrameDecoder dec1({}, Profile::lip_contour);
  r = dec1.decode(FrameEncoder::create({}).value().encode(frame_of(short_track(6, 1.0)[0])).value().bytes);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 3);
}

// The eyes' extension: the irises after the profile's other points, alone (profile 2) or with
// the lip contour (3); either comes and goes, and every point arrives within half a step.
class FrameCodecEyes : public ::testing::TestWithParam<Profile> {};
TEST_P(FrameCodecEyes, TheIrisesTravelExactlyBesideEitherProfile) {
  const Profile profile = GetParam();
  CodecSettings settings;
  settings.profile = profile;
  settings.rd_lambda = 0;
  auto enc = FrameEncoder::create(settings).value();
  FrameDecoder dec({}, profile);
  const auto track = short_track(8, 3.0);
  for (std::size_t i = 0; i < track.size(); ++i) {
    Frame f = frame_of(track[i]);
    testing::add_extensions(f.points, profile, track[i].timestamp_90k / 90000.0);
    if (i % 13 == 4) f.points.clear(FeaturePointId::iris_l);  // an eye the model lost
    auto e = enc.encode(f);
    ASSERT_TRUE(e.ok()) << e.error().message;
    const auto header = parse_payload_header(e->bytes);
    ASSERT_TRUE(header.ok());
    EXPECT_EQ(header->profile, static_cast<unsigned>(profile));
    if (header->mask_present) {
      EXPECT_EQ(header->mask, f.points.valid_mask);  // ids, not the wire's order
    }
    decodes_within_half_a_step(enc, dec, *e, f);
  }
}
INSTANTIATE_TEST_SUITE_P(Profiles, FrameCodecEyes, ::testing::Values(Profile::eyes, Profile::lip_contour_eyes));

TEST(FrameCodecEyes, ExtensionsDoNotNestAndProfilesWithoutThemAreUnchanged) {
  // A stream without the eyes drops the irises an analyzer gives: profiles 0 and 1 write the
  // same bytes (and hashes) as before the eyes.
  for (const Profile p : {Profile::paper, Profile::lip_contour}) {
    CodecSettings s;
    s.profile = p;
    auto with = FrameEncoder::create(s).value();
    auto without = FrameEncoder::create(s).value();
    for (const auto& t : short_track(9, 1.0)) {
      Frame a = frame_of(t), b = frame_of(t);
      testing::add_extensions(a.points, Profile::lip_contour_eyes, t.timestamp_90k / 90000.0);
      testing::add_extensions(b.points, p);
      ASSERT_EQ(with.encode(a).value().bytes, without.encode(b).value().bytes);
      ASSERT_EQ(with.state_hash(), without.state_hash());
    }
  }
  // Each session decodes its own profile only ([R3]), state unchanged: the eyes alone are not
  // the lip contour's, nor the reverse.
  for (const Profile stream : {Profile::eyes, Profile::lip_contour_eyes, Profile::lip_contour}) {
    CodecSettings s;
    s.profile = stream;
    Frame f = frame_of(short_track(9, 1.0)[0]);
    testing::add_extensions(f.points, stream);
    const auto bytes = FrameEncoder::create(s).value().encode(f).value().bytes;
    for (const Profile session : {Profile::paper, Profile::lip_contour, Profile::eyes, Profile::lip_contour_eyes}) {
      if (session == stream) continue;
      FrameDecoder dec({}, session);
      const auto hash = dec.state_hash();
      auto r = dec.decode(bytes);
      ASSERT_FALSE(r.ok());
      EXPECT_EQ(r.error().detail, 3);
      EXPECT_EQ(dec.state_hash(), hash);
    }
  }
  // The negotiation's rule: a decoder decodes a stream whose every extension it has.
  EXPECT_TRUE(profile_decodes(Profile::lip_contour_eyes, Profile::eyes));
  EXPECT_TRUE(profile_decodes(Profile::eyes, Profile::paper));
  EXPECT_FALSE(profile_decodes(Profile::lip_contour, Profile::eyes));
  EXPECT_FALSE(profile_decodes(Profile::eyes, Profile::lip_contour));
}

TEST(FrameCodec, KeyFramesAtTheIntervalAndOnRequest) {
  CodecSettings settings;
  settings.key_interval_s = 0.5;
  auto enc = FrameEncoder::create(settings).value();
  std::vector<FrameType> types;
  for (const auto& f : short_track(3, 2.0)) types.push_back(enc.encode(frame_of(f))->type);
  // 30 fps, 0.5 s: frames 0, 15, 30, 45 are keys.
  for (std::size_t i = 0; i < types.size(); ++i) EXPECT_EQ(types[i] == FrameType::key, i % 15 == 0) << "frame " << i;
  enc.request_key_frame();
  auto f = short_track(3, 2.0)[7];
  f.timestamp_90k += 90000 * 2 + 3000;
  EXPECT_EQ(enc.encode(frame_of(f))->type, FrameType::key);
}

TEST(FrameCodec, MissingReferenceIsRefusedWithStateUnchangedThenKeyResyncs) {
  auto enc = FrameEncoder::create({}).value();
  FrameDecoder dec;
  const auto track = short_track(5, 3.0);
  std::vector<EncodedFrame> packets;
  for (const auto& f : track) packets.push_back(enc.encode(frame_of(f)).value());
  ASSERT_TRUE(dec.decode(packets[0].bytes).ok());
  ASSERT_TRUE(dec.decode(packets[1].bytes).ok());
  const auto before = dec.state_hash();
  // Frame 2 is lost; frame 3 names frame 2 as its reference.
  auto r = dec.decode(packets[3].bytes);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::missing_reference);
  EXPECT_EQ(r.error().detail, 9);
  EXPECT_EQ(dec.state_hash(), before);
  // The next key frame (frame 30, 1 s later) brings the decoder back, exact.
  std::size_t i = 4;
  for (; packets[i].type != FrameType::key; ++i) EXPECT_FALSE(dec.decode(packets[i].bytes).ok());
  EXPECT_EQ(i, 30u);
  ASSERT_TRUE(dec.decode(packets[i].bytes).ok());
  for (++i; i < packets.size(); ++i) ASSERT_TRUE(dec.decode(packets[i].bytes).ok());
  EXPECT_EQ(dec.state_hash(), enc.state_hash());
}

TEST(FrameCodec, NoteLossRefusesPredictedFramesUntilAKey) {
  auto enc = FrameEncoder::create({}).value();
  FrameDecoder dec;
  const auto track = short_track();
  ASSERT_TRUE(dec.decode(enc.encode(frame_of(track[0]))->bytes).ok());
  dec.note_loss();
  EXPECT_TRUE(dec.needs_key_frame());
  auto r = dec.decode(enc.encode(frame_of(track[1]))->bytes);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::missing_reference);
  enc.request_key_frame();
  EXPECT_TRUE(dec.decode(enc.encode(frame_of(track[2]))->bytes).ok());
  EXPECT_FALSE(dec.needs_key_frame());
}

TEST(FrameCodec, PointsComeAndGoAndTimestampsWrap) {
  auto enc = FrameEncoder::create({}).value();
  FrameDecoder dec;
  std::mt19937 rng(11);
  auto track = short_track(7, 3.0);
  for (std::size_t i = 0; i < track.size(); ++i) {
    Frame f = frame_of(track[i]);
    f.timestamp = 0xFFFF0000u + static_cast<std::uint32_t>(i * 3000);  // wraps at frame 22
    // Drop a random subset of points now and then, and the chin often.
    if (i % 5 == 2)
      for (std::size_t k = 0; k < kFeaturePointCount; ++k)
        if (rng() % 4 == 0) f.points.clear(static_cast<FeaturePointId>(k));
    if (i % 3 == 0) f.points.clear(FeaturePointId::chin);
    if (i == 40) f.points = {};  // no face at all
    auto e = enc.encode(f);
    ASSERT_TRUE(e.ok()) << e.error().message;
    auto d = dec.decode(e->bytes);
    ASSERT_TRUE(d.ok()) << "frame " << i << ": " << d.error().message;
    ASSERT_EQ(d->points.valid_mask, f.points.valid_mask);
    ASSERT_EQ(d->timestamp, f.timestamp);
    ASSERT_EQ(dec.state_hash(), enc.state_hash());
  }
}

TEST(FrameCodec, EncoderRejectsBadPointsAndSettings) {
  auto enc = FrameEncoder::create({}).value();
  Frame f = frame_of(short_track()[0]);
  f.points.set(FeaturePointId::mouth_l, Vec2(std::nan(""), 1.0));
  auto r = enc.encode(f);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::invalid_argument);
  f = frame_of(short_track()[0]);
  f.points.set(FeaturePointId::chin, Vec2(1e6, 1.0));
  EXPECT_FALSE(enc.encode(f).ok());
  const auto hash = enc.state_hash();
  EXPECT_EQ(enc.state_hash(), hash);

  for (double q : {0.0, -0.25, 0.3, 5.0, std::nan("")}) {
    CodecSettings s;
    s.quant_step_px = q;
    EXPECT_FALSE(FrameEncoder::create(s).ok()) << q;
  }
  CodecSettings s;
  s.key_interval_s = 0.0;
  EXPECT_FALSE(FrameEncoder::create(s).ok());
  s = {};
  s.limits.max_payload_bytes = 3;
  EXPECT_FALSE(FrameEncoder::create(s).ok());
}

// Decodes `bytes` on a decoder that holds frame 0 of a stream; returns the error rule.
struct Prepared {
  FrameDecoder dec;
  std::vector<std::uint8_t> key, predicted;
};
Prepared prepare(unsigned version = kCodecVersion) {
  Prepared p;
  CodecSettings settings;
  settings.version = version;
  auto enc = FrameEncoder::create(settings).value();
  const auto track = short_track();
  p.key = enc.encode(frame_of(track[0]))->bytes;
  p.predicted = enc.encode(frame_of(track[1]))->bytes;
  EXPECT_TRUE(p.dec.decode(p.key).ok());
  return p;
}

TEST(FrameCodecRules, EveryTruncationIsRejectedWithStateUnchanged) {
  for (unsigned version : {1u, 2u}) {
    SCOPED_TRACE(version);
    Prepared p = prepare(version);
    const auto hash = p.dec.state_hash();
    for (const auto* packet : {&p.key, &p.predicted}) {
      for (std::size_t n = 0; n < packet->size(); ++n) {
        const std::span<const std::uint8_t> cut(packet->data(), n);
        auto r = p.dec.decode(cut);
        ASSERT_FALSE(r.ok()) << "prefix of " << n << " bytes accepted";
        EXPECT_EQ(r.error().code, ErrorCode::malformed_packet);
        EXPECT_TRUE(r.error().detail == 1 || r.error().detail == 11) << r.error().message;
        EXPECT_EQ(p.dec.state_hash(), hash);
      }
    }
    EXPECT_TRUE(p.dec.decode(p.predicted).ok());
  }
}

TEST(FrameCodecRules, OverlongPayloadsAndDirtyPaddingAreRejected) {
  for (unsigned version : {1u, 2u}) {
    SCOPED_TRACE(version);
    Prepared p = prepare(version);
    const auto hash = p.dec.state_hash();
    for (auto packet : {p.key, p.predicted}) {
      packet.push_back(0);
      auto r = p.dec.decode(packet);
      ASSERT_FALSE(r.ok());
      EXPECT_EQ(r.error().detail, 11) << r.error().message;
    }
    // Set the last bit of the payload: either padding (rule 11) or a coded bit whose change
    // breaks the length or the values; never accepted silently as the same frame.
    ASSERT_FALSE(p.predicted.empty());
    auto dirty = p.predicted;
    dirty[dirty.size() - 1] ^= 1;
    FrameDecoder copy = p.dec;
    auto r = copy.decode(dirty);
    if (!r.ok()) {
      EXPECT_EQ(copy.state_hash(), hash);
    } else {
      EXPECT_NE(copy.state_hash(), hash);
    }
    EXPECT_EQ(p.dec.state_hash(), hash);
    EXPECT_TRUE(p.dec.decode(p.predicted).ok());
  }
}

TEST(FrameCodecRules, HeaderFieldsAreRangeChecked) {
  struct Case {
    unsigned version;
    std::uint8_t byte0;
    ErrorCode code;
    int rule;
  };
  // Version 1, byte 0: version(2) profile(2) type(2) mask_present(1) reserved(1).
  // Version 2, byte 0: version(2) profile(2) type(1) mask_present(1) frame number(2).
  const Case cases[] = {
      {1, 0b00000010, ErrorCode::unsupported, 2},       // version 0
      {1, 0b11000010, ErrorCode::unsupported, 2},       // version 3
      {1, 0b01010010, ErrorCode::unsupported, 3},       // profile 1: not this session's (0)
      {1, 0b01100010, ErrorCode::unsupported, 3},       // profile 2 (the eyes): not this session's
      {1, 0b01110010, ErrorCode::unsupported, 3},       // profile 3 (both): not this session's
      {1, 0b01001000, ErrorCode::malformed_packet, 4},  // frame type 2
      {1, 0b01000011, ErrorCode::malformed_packet, 5},  // reserved bit
      {1, 0b01000000, ErrorCode::malformed_packet, 5},  // key frame without mask
      {2, 0b00000100, ErrorCode::unsupported, 2},       // version 0
      {2, 0b11000100, ErrorCode::unsupported, 2},       // version 3
      {2, 0b10010100, ErrorCode::unsupported, 3},       // profile 1: not this session's
      {2, 0b10100100, ErrorCode::unsupported, 3},       // profile 2: not this session's
      {2, 0b10110100, ErrorCode::unsupported, 3},       // profile 3: not this session's
      {2, 0b10000000, ErrorCode::malformed_packet, 5},  // key frame without mask
  };
  for (const auto& c : cases) {
    Prepared p = prepare(c.version);
    const auto hash = p.dec.state_hash();
    auto packet = p.key;
    packet[0] = c.byte0;
    auto r = p.dec.decode(packet);
    ASSERT_FALSE(r.ok()) << int(c.byte0);
    EXPECT_EQ(r.error().code, c.code) << r.error().message;
    EXPECT_EQ(r.error().detail, c.rule) << r.error().message;
    EXPECT_EQ(p.dec.state_hash(), hash);
  }
  // Quantization step 0 in a key frame: rule 6 (version 1: byte 6 holds it, 16 + 32 bits in).
  Prepared p = prepare(1);
  auto packet = p.key;
  packet[6] = 0;
  auto r = p.dec.decode(packet);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 6) << r.error().message;
}

TEST(FrameCodecRules, VersionTwoKeyShiftAndMixedVersionsAreRefused) {
  // [R8] a key frame's shift over 12: the 4 bits after the 23-bit mask (8 + 40 + 23 = 71 in).
  Prepared p = prepare(2);
  const auto hash = p.dec.state_hash();
  auto packet = p.key;
  BitReader peek(packet);
  peek.seek(71);
  ASSERT_LE(peek.get(4), 12u);
  for (unsigned bit = 71; bit < 75; ++bit)
    packet[bit / 8] |= static_cast<std::uint8_t>(0x80u >> (bit % 8));  // shift 15
  auto r = p.dec.decode(packet);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 8) << r.error().message;
  EXPECT_EQ(p.dec.state_hash(), hash);
  // [R2] a version 1 predicted frame after a version 2 key frame, whatever its body.
  Prepared old = prepare(1);
  r = p.dec.decode(old.predicted);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 2) << r.error().message;
  EXPECT_EQ(p.dec.state_hash(), hash);
  EXPECT_TRUE(p.dec.decode(p.predicted).ok());
}

TEST(FrameCodecRules, RandomBitFlipsNeverCrashAndAcceptedFramesStayInLimits) {
  const unsigned seed = 2024;
  std::mt19937 rng(seed);
  Prepared p = prepare();
  for (int i = 0; i < 20000; ++i) {
    auto packet = (i % 2) ? p.key : p.predicted;
    const int flips = 1 + rng() % 3;
    for (int k = 0; k < flips; ++k) packet[rng() % packet.size()] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
    FrameDecoder copy = p.dec;
    auto r = copy.decode(packet);
    if (!r.ok()) {
      EXPECT_EQ(copy.state_hash(), p.dec.state_hash()) << "seed " << seed << " i " << i;
      continue;
    }
    EXPECT_TRUE(validate(r->points).ok());
    for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
      if (!r->points.valid(static_cast<FeaturePointId>(k))) continue;
      EXPECT_LE(std::abs(r->points.position[k].x), 32768.0) << "seed " << seed << " i " << i;
    }
  }
}

TEST(PayloadHeader, ParsesWithoutState) {
  Prepared p = prepare();
  auto h = parse_payload_header(p.key);
  ASSERT_TRUE(h.ok());
  EXPECT_EQ(h->type, FrameType::key);
  EXPECT_EQ(h->frame_number, 0);
  EXPECT_TRUE(h->mask_present);
  EXPECT_EQ(h->mask, (1u << 23) - 1);
  h = parse_payload_header(p.predicted);
  ASSERT_TRUE(h.ok());
  EXPECT_EQ(h->type, FrameType::predicted);
  EXPECT_EQ(h->frame_number, 1);
  EXPECT_FALSE(h->mask_present);
}

}  // namespace
}  // namespace mbasic::protocol

namespace mbasic::protocol {
namespace {

// Over a whole 20 s stream, every truncation of every predicted frame is refused: the length
// rule [R11] and the arithmetic coder's termination check together. (Bit flips inside a
// frame cannot all be caught without redundancy; the transport's AEAD tag catches those.)
TEST(FrameCodecRules, TruncatedPredictedFramesOfAWholeStreamAreRefused) {
  testing::TrackSettings s;
  s.seconds = 20.0;
  s.seed = 8;
  std::size_t tried = 0;
  for (unsigned version : {1u, 2u}) {
    CodecSettings settings;
    settings.version = version;
    auto enc = FrameEncoder::create(settings).value();
    FrameDecoder dec;
    for (const auto& f : testing::make_face_tracks(s)) {
      const auto e = enc.encode(Frame{f.points, f.timestamp_90k}).value();
      for (std::size_t n = 0; n < e.bytes.size(); ++n) {
        FrameDecoder copy = dec;
        ++tried;
        ASSERT_FALSE(copy.decode(std::span<const std::uint8_t>(e.bytes.data(), n)).ok())
            << "frame " << int(e.frame_number) << " cut to " << n << " of " << e.bytes.size();
        ASSERT_EQ(copy.state_hash(), dec.state_hash());
      }
      ASSERT_TRUE(dec.decode(e.bytes).ok());
    }
  }
  EXPECT_GT(tried, 8000u);
}

}  // namespace
}  // namespace mbasic::protocol

namespace mbasic::protocol {
namespace {

// A key frame written field by field, to break one rule at a time.
std::vector<std::uint8_t> crafted_key(unsigned q64, std::uint32_t origin_x, unsigned wx) {
  BitWriter w;
  w.put(1, 2);  // version
  w.put(0, 2);  // profile
  w.put(0, 2);  // key
  w.put(1, 1);  // mask present
  w.put(0, 1);  // reserved
  w.put(0, 8);  // frame number
  w.put(0, 32);
  w.put(q64, 8);
  w.put(1, 23);  // one point: brow_r_outer
  w.put(origin_x & 0xFFFFFF, 24);
  w.put(0, 24);
  w.put(wx, 5);
  w.put(0, 5);
  w.put(0, wx > 24 ? 0 : wx);
  w.align();
  return w.take();
}

TEST(FrameCodecRules, CraftedKeyFramesBreakingR7AndR8) {
  FrameDecoder dec;
  EXPECT_TRUE(dec.decode(crafted_key(16, 1000, 3)).ok());  // the well-formed twin
  const auto hash = dec.state_hash();
  auto r = dec.decode(crafted_key(255, 0x7FFFFF, 3));  // 8388607 quanta of 3.98 px
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 7) << r.error().message;
  r = dec.decode(crafted_key(16, 1000, 31));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 8) << r.error().message;
  EXPECT_EQ(dec.state_hash(), hash);
}

TEST(FrameCodecRules, EndlessEscapePrefixBreaksR10) {
  // A synced decoder, then a predicted frame whose body is all ones: the timestamp's
  // escape prefix never ends.
  for (unsigned version : {1u, 2u}) {
    CodecSettings settings;
    settings.version = version;
    auto enc = FrameEncoder::create(settings).value();
    FrameDecoder dec;
    Frame f;
    f.points.set(FeaturePointId::eye_r_outer, Vec2(100, 100));
    ASSERT_TRUE(dec.decode(enc.encode(f).value().bytes).ok());
    const auto hash = dec.state_hash();
    // Version 1: predicted, frame 1, body from bit 16; version 2: from bit 8.
    std::vector<std::uint8_t> bad =
        version == 1 ? std::vector<std::uint8_t>{0x44, 0x01} : std::vector<std::uint8_t>{0x89};
    bad.resize(40, 0xFF);
    auto r = dec.decode(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().detail, 10) << r.error().message;
    EXPECT_EQ(dec.state_hash(), hash);
  }
}

}  // namespace
}  // namespace mbasic::protocol

namespace mbasic::protocol {
namespace {

// Several frames a payload: back to back, each decoding exactly as it would alone.
TEST(FrameCodecJoin, JoinedFramesDecodeAsTheyWouldAlone) {
  for (unsigned version : {1u, 2u})
    for (std::size_t n : {1u, 2u, 3u, 4u, 7u}) {  // 4 and 7: key frames inside a payload, at any bit
      SCOPED_TRACE(::testing::Message() << "version " << version << ", " << n << " a payload");
      CodecSettings settings;
      settings.version = version;
      auto enc = FrameEncoder::create(settings).value();
      FrameDecoder alone, joined;
      std::vector<EncodedFrame> group;
      std::vector<std::uint64_t> hashes;
      std::size_t frames = 0;
      for (const auto& f : short_track(4, 3.0)) {
        auto e = enc.encode(frame_of(f)).value();
        ASSERT_EQ((e.bits + 7) / 8, e.bytes.size());
        ASSERT_TRUE(alone.decode(e.bytes).ok());
        hashes.push_back(alone.state_hash());
        group.push_back(std::move(e));
        if (group.size() < n) continue;
        auto payload = join_frames(group);
        ASSERT_TRUE(payload.ok()) << payload.error().message;
        std::size_t bits = 0;
        for (const auto& g : group) bits += g.bits;
        EXPECT_EQ(payload->size(), (bits + 7) / 8);
        const auto d = joined.decode_frames(*payload);
        ASSERT_FALSE(d.error) << d.error->message;
        ASSERT_EQ(d.frames.size(), n);
        for (std::size_t i = 0; i < n; ++i) {
          EXPECT_EQ(d.state_hashes[i], hashes[hashes.size() - n + i]);
          EXPECT_EQ(d.types[i], group[i].type);
        }
        EXPECT_EQ(joined.state_hash(), alone.state_hash());
        frames += n;
        group.clear();
      }
      EXPECT_GT(frames, 60u);
    }
}

TEST(FrameCodecJoin, ABrokenFrameKeepsTheOnesBeforeItAndPaddingRulesHold) {
  auto enc = FrameEncoder::create({}).value();
  const auto track = short_track(4, 1.0);
  std::vector<EncodedFrame> group;
  for (std::size_t i = 0; i < 3; ++i) group.push_back(enc.encode(frame_of(track[i])).value());
  const auto payload = join_frames(group).value();
  FrameDecoder ref;
  ASSERT_TRUE(ref.decode(group[0].bytes).ok());
  const auto after_first = ref.state_hash();
  // Cut inside the second frame: the first stays decoded, the state is the first's.
  const std::size_t cut = (group[0].bits + group[1].bits / 2) / 8 + 1;
  FrameDecoder dec;
  const auto d = dec.decode_frames(std::span<const std::uint8_t>(payload.data(), cut));
  ASSERT_TRUE(d.error.has_value());
  EXPECT_EQ(d.frames.size(), 1u);
  EXPECT_EQ(dec.state_hash(), after_first);
  // A zero byte more: padding past the last frame, [R11], the frames before it kept.
  auto longer = payload;
  longer.push_back(0);
  FrameDecoder dec2;
  const auto d2 = dec2.decode_frames(longer);
  ASSERT_TRUE(d2.error.has_value());
  EXPECT_EQ(d2.error->detail, 11) << d2.error->message;
  EXPECT_EQ(d2.frames.size(), 2u);
  // decode() takes one frame only: a joined payload is [R11] there.
  FrameDecoder dec3;
  auto one = dec3.decode(payload);
  ASSERT_FALSE(one.ok());
  EXPECT_EQ(one.error().detail, 11);
  // At most kMaxFramesPerPayload frames: join refuses more, the decoder [R13].
  std::vector<EncodedFrame> many;
  auto enc2 = FrameEncoder::create({}).value();
  for (std::size_t i = 0; i <= kMaxFramesPerPayload; ++i) many.push_back(enc2.encode(frame_of(track[i])).value());
  EXPECT_FALSE(join_frames(many).ok());
  BitWriter w;
  for (const auto& f : many)
    for (std::size_t b = 0; b < f.bits; ++b) w.put_bit((f.bytes[b / 8] >> (7 - b % 8)) & 1u);
  FrameDecoder dec4;
  const auto d4 = dec4.decode_frames(w.take());
  ASSERT_TRUE(d4.error.has_value());
  EXPECT_EQ(d4.error->detail, 13) << d4.error->message;
  EXPECT_EQ(d4.frames.size(), kMaxFramesPerPayload - 1);
}

}  // namespace
}  // namespace mbasic::protocol
