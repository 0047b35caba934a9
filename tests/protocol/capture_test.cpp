// The pure parts of protocol/transport/capture.hpp: the session description a --record
// file carries in its section comment, and captured frames of each link type.
#include "mbasic/transport/capture.hpp"

#include <gtest/gtest.h>

namespace mbasic::transport {
namespace {

SessionDescription example() {
  SessionDescription s;
  s.ssrc = 0xdeadbeef;
  s.payload_type = 101;
  s.secure = true;
  for (std::size_t i = 0; i < s.encoder_nonce.size(); ++i) s.encoder_nonce[i] = static_cast<std::uint8_t>(i * 7);
  s.camera.fx = s.camera.fy = 640;
  s.camera.cx = 319.5;
  s.camera.cy = 239.5;
  s.camera.width = 640;
  s.camera.height = 480;
  return s;
}

TEST(SessionDescription, RoundTripsWithTheNeutralPointsExactly) {
  SessionDescription s = example();
  // Values as float32 carries them (the Calibration message's width), awkward ones included.
  s.camera.neutral.set(FeaturePointId::eye_r_outer, Vec2(static_cast<float>(271.123456789), static_cast<float>(233.3)),
                       1.0f);
  s.camera.neutral.set(FeaturePointId::nostril_l, Vec2(static_cast<float>(1.0 / 3.0), static_cast<float>(-0.0001)),
                       1.0f);
  s.camera.neutral.set(FeaturePointId::chin, Vec2(320.0f, 401.75f), 1.0f);
  const std::string text = describe_session(s);
  auto back = parse_session_description(text);
  ASSERT_TRUE(back.ok()) << back.error().message << "\n" << text;
  EXPECT_EQ(back->ssrc, s.ssrc);
  EXPECT_EQ(back->payload_type, 101);
  EXPECT_TRUE(back->secure);
  EXPECT_EQ(back->encoder_nonce, s.encoder_nonce);
  EXPECT_EQ(back->camera.width, 640);
  EXPECT_DOUBLE_EQ(back->camera.cx, 319.5);
  EXPECT_EQ(back->camera.neutral.valid_mask, s.camera.neutral.valid_mask);
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    if (!((s.camera.neutral.valid_mask >> k) & 1u)) continue;
    EXPECT_EQ(back->camera.neutral.position[k].x, s.camera.neutral.position[k].x) << k;
    EXPECT_EQ(back->camera.neutral.position[k].y, s.camera.neutral.position[k].y) << k;
  }
}

// The stream's place at the recording's start: kept to the last bit (48), absent when not said.
TEST(SessionDescription, CarriesTheStreamPosition) {
  SessionDescription s = example();
  EXPECT_FALSE(parse_session_description(describe_session(s))->stream_position.has_value());
  s.stream_position = (std::uint64_t{1} << 48) - 1;
  s.camera.neutral.set(FeaturePointId::chin, Vec2(320.0f, 401.75f), 1.0f);
  auto back = parse_session_description(describe_session(s));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->stream_position, s.stream_position);
  EXPECT_EQ(back->camera.neutral.valid_mask, s.camera.neutral.valid_mask);
  const std::string base = describe_session(example());
  // Intrinsics a Calibration would refuse, and a width past the camera's limit.
  const std::string cam = "camera=640,640,319.5,239.5,640,480";
  for (
      const std::string& bad :
      {std::string(
           "mbasic-session v1 ssrc=00000001 pt=96 secure=0 nonce=ffffffffffffffffffffffffffffffff camera=-1,640,319.5,239.5,640,480"),
       std::string(
           "mbasic-session v1 ssrc=00000001 pt=96 secure=0 nonce=ffffffffffffffffffffffffffffffff camera=640,640,319.5,inf,640,480"),
       std::string(
           "mbasic-session v1 ssrc=00000001 pt=96 secure=0 nonce=ffffffffffffffffffffffffffffffff camera=640,640,319.5,239.5,20000,480")})
    EXPECT_FALSE(parse_session_description(bad).ok()) << bad;
  EXPECT_TRUE(parse_session_description(
                  "mbasic-session v1 ssrc=00000001 pt=96 secure=0 nonce=ffffffffffffffffffffffffffffffff " + cam)
                  .ok());
  // Intrinsics of any size are written so that they read back exactly.
  s.camera.fx = 1e300;
  s.camera.cx = 1.0 / 3.0;
  back = parse_session_description(describe_session(s));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->camera.fx, 1e300);
  EXPECT_EQ(back->camera.cx, 1.0 / 3.0);
  for (const std::string& bad : {base + " position=", base + " position=-1", base + " position=281474976710656",
                                 base + " position=12x", base + " position=99999999999999999999999"}) {
    auto r = parse_session_description(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, ErrorCode::parse_error) << bad;
  }
}

TEST(SessionDescription, CarriesTheProfileAndTheLipContour) {
  SessionDescription s = example();
  s.profile = PointProfile::lip_contour;
  for (std::size_t k = 0; k < kLipContourCount; ++k) s.camera.neutral.set(lip_contour_id(k), Vec2(300.5 + k, 351.25));
  auto back = parse_session_description(describe_session(s));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->profile, PointProfile::lip_contour);
  EXPECT_EQ(back->camera.neutral.valid_mask, s.camera.neutral.valid_mask);
  EXPECT_EQ(back->camera.neutral.at(lip_contour_id(9)).x, 309.5);
  // Older descriptions say no profile: 0, and no tag: 16 bytes.
  EXPECT_EQ(parse_session_description(describe_session(example()))->profile, PointProfile::paper);
  EXPECT_EQ(parse_session_description(describe_session(example()))->tag_bytes, protocol::kTagBytes);
  s.tag_bytes = protocol::kShortTagBytes;
  EXPECT_EQ(parse_session_description(describe_session(s))->tag_bytes, protocol::kShortTagBytes);
}

TEST(SessionDescription, WithoutNeutralPointsAndBadTextsAreClear) {
  auto plain = parse_session_description(describe_session(example()));
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->camera.neutral.valid_mask, 0u);
  const std::string base = describe_session(example());
  for (const std::string& bad :
       {std::string("Wireshark capture"), base.substr(0, base.size() - 4), base + " neutral=zz",
        base + " neutral=20000000000:1,2", base + " neutral=3:1,2", base + " profile=4", base + " profile=x",
        base + " tag=12", base + " neutral=1:1,nan", base + " neutral=1:1,2:3,4"}) {
    auto r = parse_session_description(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, ErrorCode::parse_error) << bad;
  }
}

}  // namespace
}  // namespace mbasic::transport
