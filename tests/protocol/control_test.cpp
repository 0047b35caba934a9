#include <algorithm>

#include <gtest/gtest.h>

#include "mbasic/protocol/control.hpp"
#include "mbasic/protocol/control_session.hpp"

namespace mbasic::protocol {
namespace {

Calibration sample_calibration() {
  Calibration c;
  c.fx = c.fy = 800;
  c.cx = 319.5;
  c.cy = 239.5;
  c.width = 640;
  c.height = 480;
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    c.neutral.set(static_cast<FeaturePointId>(i), Vec2(250.0 + 5 * i, 200.0 + 2.5 * i));
  c.jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3, 0xFF, 0xD9};
  return c;
}

TEST(ControlMessages, EveryTypeRoundTrips) {
  Hello h;
  h.capabilities = kCapAuthenticated | kCapTexture;
  h.nonce[3] = 9;
  h.software = "mbasic-encoder 0.1.0";
  SessionParams sp;
  sp.ssrc = 0xDEADBEEF;
  sp.multicast_group = "239.1.2.3";
  ReceiverReport rr{7, 25, -3, 70000, 120, 4, 2, 1};
  const std::vector<ControlMessage> all = {h,
                                           Auth{{1, 2, 3}},
                                           sp,
                                           sample_calibration(),
                                           KeyFrameRequest{},
                                           rr,
                                           Bye{ByeReason::shutting_down, "bye now"},
                                           StreamPosition{0xDEADBEEF, kMaxExtendedSequence}};
  for (const auto& m : all) {
    const auto bytes = serialize(m);
    auto back = parse_control_message(bytes);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->index(), m.index());
    EXPECT_EQ(serialize(*back), bytes);  // canonical
  }
  const auto cal = std::get<Calibration>(*parse_control_message(serialize(sample_calibration())));
  EXPECT_EQ(cal.neutral.valid_mask, sample_calibration().neutral.valid_mask);
  EXPECT_FLOAT_EQ(static_cast<float>(cal.neutral.position[3].x), 265.0f);
  EXPECT_EQ(cal.jpeg.size(), 9u);
}

struct BadControl {
  std::vector<std::uint8_t> frame;
  int rule;
};

TEST(ControlMessages, MalformedFramesNameTheirRule) {
  std::vector<BadControl> cases;
  cases.push_back({{9, 0, 0, 0, 0}, 30});                             // unknown type
  cases.push_back({{5, 0x10, 0, 0, 0}, 31});                          // length over the cap
  cases.push_back({{5, 0, 0, 0, 1, 0}, 32});                          // key frame request with a body
  cases.push_back({{2, 0, 0, 0, 3, 1, 2, 3}, 32});                    // auth too short
  cases.push_back({{5, 0, 0}, 32});                                   // header cut
  cases.push_back({{8, 0, 0, 0, 9, 0, 0, 0, 1, 0, 0, 0, 0, 1}, 32});  // stream position one byte short
  auto sp = serialize(SessionParams{});
  sp[kControlHeaderBytes + 4] = 12;  // payload type 12
  cases.push_back({sp, 33});
  SessionParams zero_port;
  zero_port.media_port = 0;
  cases.push_back({serialize(zero_port), 33});
  Calibration bad_cam = sample_calibration();
  bad_cam.fx = 0;
  cases.push_back({serialize(bad_cam), 33});
  Calibration nan_points = sample_calibration();
  nan_points.neutral.position[2].x = std::nan("");
  cases.push_back({serialize(nan_points), 33});
  Calibration not_jpeg = sample_calibration();
  not_jpeg.jpeg = {1, 2, 3, 4};
  cases.push_back({serialize(not_jpeg), 33});
  Hello bad_name;
  bad_name.software = "evil\x01";
  cases.push_back({serialize(bad_name), 34});
  auto bye = serialize(Bye{ByeReason::normal, ""});
  bye[kControlHeaderBytes] = 77;
  cases.push_back({bye, 33});
  for (const auto& c : cases) {
    auto r = parse_control_message(c.frame);
    ASSERT_FALSE(r.ok()) << "rule " << c.rule;
    EXPECT_EQ(r.error().detail, c.rule) << r.error().message;
  }
}

TEST(ControlFramer, TellsNeedMoreFromMalformed) {
  ControlFramer f;
  const auto a = serialize(KeyFrameRequest{});
  const auto b = serialize(sample_calibration());
  std::vector<std::uint8_t> stream(a.begin(), a.end());
  stream.insert(stream.end(), b.begin(), b.end());
  std::size_t got = 0;
  for (std::uint8_t byte : stream) {  // one byte at a time
    f.feed(std::span(&byte, 1));
    auto r = f.next();
    ASSERT_TRUE(r.ok()) << r.error().message;
    if (r->has_value()) ++got;
  }
  EXPECT_EQ(got, 2u);
  EXPECT_EQ(f.buffered(), 0u);
  const std::uint8_t junk[] = {0x47};  // 'G', as in an HTTP "GET"
  f.feed(junk);
  auto r = f.next();
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().detail, 30);
  f.feed(a);
  EXPECT_FALSE(f.next().ok());  // poisoned: the connection must close
  ControlFramer big({1000});
  const std::uint8_t oversized[] = {4, 0, 0, 0x10, 0};
  big.feed(oversized);
  EXPECT_EQ(big.next().error().detail, 31);
}

// Runs both sessions against each other over an in-memory "stream", with a simulated clock.
struct Pair {
  SessionClock::time_point now{};
  ControlSession enc, dec;
  Pair(std::optional<Key> enc_key, std::optional<Key> dec_key)
      : enc(ControlSession::encoder(enc_key, random_session_nonce(),
                                    SessionParams{0x1234, 96, 16, 1000, 5004, enc_key.has_value(), ""},
                                    sample_calibration(), now)),
        dec(ControlSession::decoder(dec_key, random_session_nonce(), now)) {}
  // Delivers queued messages both ways (serialized and parsed, as on the wire) until quiet.
  void pump() {
    for (int round = 0; round < 10; ++round) {
      auto to_dec = enc.take_outgoing();
      auto to_enc = dec.take_outgoing();
      if (to_dec.empty() && to_enc.empty()) return;
      for (auto& m : to_dec) (void)dec.on_message(parse_control_message(serialize(m)).value(), now);
      for (auto& m : to_enc) (void)enc.on_message(parse_control_message(serialize(m)).value(), now);
    }
  }
};

Key key_of(std::uint8_t v) {
  Key k{};
  k.fill(v);
  return k;
}

TEST(ControlSession, KeyedHandshakeEstablishesAndBothDeriveTheSameMediaKey) {
  Pair p(key_of(1), key_of(1));
  p.pump();
  ASSERT_EQ(p.enc.state(), SessionState::established);
  ASSERT_EQ(p.dec.state(), SessionState::established);
  ASSERT_TRUE(p.dec.params().has_value());
  EXPECT_EQ(p.dec.params()->ssrc, 0x1234u);
  EXPECT_EQ(p.dec.calibration()->width, 640);
  ASSERT_TRUE(p.dec.media_key().has_value());
  EXPECT_EQ(*p.dec.media_key(), derive_media_key(key_of(1), p.enc.own_nonce(), 0x1234));
  // Key frame requests and reports reach the encoder.
  p.dec.request_key_frame();
  p.dec.set_report(ReceiverReport{0x1234, 10, 5, 100, 3, 0, 0, 0});
  p.now += std::chrono::milliseconds(1100);
  p.dec.on_tick(p.now);
  p.pump();
  EXPECT_TRUE(p.enc.take_key_frame_request());
  EXPECT_FALSE(p.enc.take_key_frame_request());
  ASSERT_TRUE(p.enc.last_report().has_value());
  EXPECT_EQ(p.enc.last_report()->cumulative_lost, 5);
}

// The decoder's first report goes out when it can receive the stream, not a report period
// after the handshake: an encoder waiting for decoders waits for it. Before the session is
// established there is nothing to report; the period then counts from the report sent.
TEST(ControlSession, ReportNowGoesOutAtOnceAndRestartsThePeriod) {
  Pair p(key_of(2), key_of(2));
  p.dec.send_report_now(p.now);  // not established yet: nothing to send
  p.pump();
  ASSERT_EQ(p.dec.state(), SessionState::established);
  EXPECT_EQ(p.enc.reports_received(), 0u);
  p.now += std::chrono::milliseconds(300);
  p.dec.send_report_now(p.now);
  p.pump();
  EXPECT_EQ(p.enc.reports_received(), 1u);
  p.now += std::chrono::milliseconds(900);  // 1200 ms after the handshake, 900 after the report
  p.dec.on_tick(p.now);
  p.pump();
  EXPECT_EQ(p.enc.reports_received(), 1u);
  p.now += std::chrono::milliseconds(100);
  p.dec.on_tick(p.now);
  p.pump();
  EXPECT_EQ(p.enc.reports_received(), 2u);
  // The encoder has no report to send.
  p.enc.send_report_now(p.now);
  EXPECT_TRUE(p.enc.take_outgoing().empty());
}

// The encoder says where its stream is with the session's parameters (before the
// calibration, so a decoder is established knowing it) and in answer to every report: the
// decoder's only way to place datagrams after an outage of more than a sequence cycle.
TEST(ControlSession, TheEncoderTellsItsStreamPositionAtTheStartAndAfterEachReport) {
  Pair p(key_of(3), key_of(3));
  p.enc.set_stream_position(5 * 65536 + 17);
  std::vector<ControlMessage> to_dec;
  for (int round = 0; round < 10; ++round) {  // the pump, recording what the decoder got
    auto a = p.enc.take_outgoing();
    auto b = p.dec.take_outgoing();
    if (a.empty() && b.empty()) break;
    for (auto& m : a) to_dec.push_back(m), (void)p.dec.on_message(m, p.now);
    for (auto& m : b) (void)p.enc.on_message(m, p.now);
  }
  ASSERT_EQ(p.dec.state(), SessionState::established);
  std::vector<std::size_t> kinds;
  for (const auto& m : to_dec) kinds.push_back(m.index());
  const auto at = [&](std::size_t kind) { return std::find(kinds.begin(), kinds.end(), kind) - kinds.begin(); };
  EXPECT_LT(at(2), at(7));  // SessionParams, then StreamPosition, then Calibration
  EXPECT_LT(at(7), at(3));
  ASSERT_TRUE(p.dec.stream_position().has_value());
  EXPECT_EQ(*p.dec.stream_position(), 5u * 65536 + 17);
  EXPECT_EQ(p.dec.positions_received(), 1u);
  // Each report is answered with the position as it is then.
  p.enc.set_stream_position(9 * 65536);
  p.dec.send_report_now(p.now);
  p.pump();
  EXPECT_EQ(*p.dec.stream_position(), 9u * 65536);
  EXPECT_EQ(p.dec.positions_received(), 2u);
  // A position for another stream is a protocol error.
  ASSERT_FALSE(p.dec.on_message(StreamPosition{0x4321, 1}, p.now).ok());
  EXPECT_EQ(p.dec.state(), SessionState::closed);
}

TEST(ControlSession, WrongKeyIsRefusedOnBothSides) {
  Pair p(key_of(1), key_of(2));
  p.pump();
  EXPECT_EQ(p.enc.state(), SessionState::closed);
  EXPECT_EQ(p.dec.state(), SessionState::closed);
  ASSERT_TRUE(p.dec.close_error().has_value());
  EXPECT_EQ(p.dec.close_error()->code, ErrorCode::auth_failed);
  EXPECT_FALSE(p.dec.media_key().has_value());
  EXPECT_FALSE(p.dec.params().has_value());  // nothing leaked before authentication
}

TEST(ControlSession, KeyOnOneSideOnlyIsRefused) {
  Pair p(key_of(1), std::nullopt);
  p.pump();
  EXPECT_EQ(p.enc.state(), SessionState::closed);
  EXPECT_EQ(p.dec.state(), SessionState::closed);
  EXPECT_EQ(p.enc.close_error()->code, ErrorCode::auth_failed);
}

TEST(ControlSession, InsecureHandshakeWithoutKeys) {
  Pair p(std::nullopt, std::nullopt);
  p.pump();
  EXPECT_EQ(p.dec.state(), SessionState::established);
  EXPECT_FALSE(p.dec.media_key().has_value());
}

TEST(ControlSession, AnotherVersionIsRefusedWithAClearReason) {
  auto enc = ControlSession::encoder(std::nullopt, random_session_nonce(), SessionParams{}, sample_calibration(), {});
  Hello future;
  future.version = kControlVersion + 1;
  auto r = enc.on_message(future, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::unsupported);
  EXPECT_NE(r.error().message.find("version " + std::to_string(kControlVersion + 1)), std::string::npos);
  auto out = enc.take_outgoing();
  ASSERT_FALSE(out.empty());
  EXPECT_EQ(std::get<Bye>(out.back()).reason, ByeReason::unsupported_version);
}

// Point profiles (docs/protocol.md section 7): the session parameters name the stream's, the
// calibration carries the lip contour's neutral places, and a decoder that does not decode
// the encoder's profile, or an encoder whose decoder cannot, ends the session with a reason.
TEST(ControlMessages, ASecondProfilesSessionAndCalibrationRoundTrip) {
  SessionParams sp{0x1234, 96, 16, 1000, 5004, true, "", PointProfile::lip_contour};
  const auto back = std::get<SessionParams>(*parse_control_message(serialize(sp)));
  EXPECT_EQ(back.profile, PointProfile::lip_contour);
  Calibration c = sample_calibration();
  for (std::size_t k = 0; k < kLipContourCount; ++k) c.neutral.set(lip_contour_id(k), Vec2(300.0 + k, 350.0 - k));
  const auto cal = std::get<Calibration>(*parse_control_message(serialize(c)));
  EXPECT_EQ(cal.neutral.valid_mask, c.neutral.valid_mask);
  EXPECT_TRUE(cal.neutral.lip_contour_complete());
  EXPECT_FLOAT_EQ(static_cast<float>(cal.neutral.at(lip_contour_id(15)).x), 315.0f);
  // An 80-bit tag travels; another length is refused ([R33]).
  SessionParams short_tags = sp;
  short_tags.tag_bytes = kShortTagBytes;
  EXPECT_EQ(std::get<SessionParams>(*parse_control_message(serialize(short_tags))).tag_bytes, kShortTagBytes);
  auto tag_bytes = serialize(short_tags);
  tag_bytes.back() = 12;
  EXPECT_EQ(parse_control_message(tag_bytes).error().detail, 33);
  // A profile this build does not decode is refused at the session parameters ([R33]).
  auto bytes = serialize(sp);
  bytes[bytes.size() - 2] = 3;  // the lip contour and the eyes: known
  EXPECT_EQ(std::get<SessionParams>(*parse_control_message(bytes)).profile, PointProfile::lip_contour_eyes);
  bytes[bytes.size() - 2] = 4;
  auto bad = parse_control_message(bytes);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().detail, 33);
  EXPECT_NE(bad.error().message.find("profile 4"), std::string::npos) << bad.error().message;
  // The neutral irises travel in the calibration; a mask bit past them is refused.
  Calibration eyes = c;
  eyes.neutral.set(FeaturePointId::iris_r, Vec2(250.5, 200.25));
  eyes.neutral.set(FeaturePointId::iris_l, Vec2(390.5, 200.75));
  const auto eyes_back = std::get<Calibration>(*parse_control_message(serialize(eyes)));
  EXPECT_TRUE(eyes_back.neutral.irises_complete());
  EXPECT_FLOAT_EQ(static_cast<float>(eyes_back.neutral.at(FeaturePointId::iris_l).y), 200.75f);
  auto past = serialize(eyes);
  past[5 + 4 * 8 + 2 * 2 + 2] |= 0x02;  // the mask's high word: bit 41
  EXPECT_EQ(parse_control_message(past).error().detail, 33);
}

TEST(ControlSession, AProfileOneStreamEstablishesWithThisDecoder) {
  SessionClock::time_point now{};
  auto enc = ControlSession::encoder(std::nullopt, random_session_nonce(),
                                     SessionParams{0x1234, 96, 16, 1000, 5004, false, "", PointProfile::lip_contour},
                                     sample_calibration(), now);
  auto dec = ControlSession::decoder(std::nullopt, random_session_nonce(), now);
  for (int round = 0; round < 10; ++round) {
    for (auto& m : enc.take_outgoing())
      ASSERT_TRUE(dec.on_message(parse_control_message(serialize(m)).value(), now).ok());
    for (auto& m : dec.take_outgoing())
      ASSERT_TRUE(enc.on_message(parse_control_message(serialize(m)).value(), now).ok());
  }
  ASSERT_EQ(dec.state(), SessionState::established);
  EXPECT_EQ(dec.params()->profile, PointProfile::lip_contour);
}

TEST(ControlSession, AProfileThePeerCannotHandleIsRefusedWithAClearReason) {
  // A decoder that decodes profile 0 only (an older one) meets a profile 1 encoder.
  auto enc = ControlSession::encoder(std::nullopt, random_session_nonce(),
                                     SessionParams{0x1234, 96, 16, 1000, 5004, false, "", PointProfile::lip_contour},
                                     sample_calibration(), {});
  Hello old_decoder;
  old_decoder.profile = 0;
  auto r = enc.on_message(old_decoder, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::unsupported);
  EXPECT_NE(r.error().message.find("this stream is profile 1"), std::string::npos) << r.error().message;
  EXPECT_EQ(std::get<Bye>(enc.take_outgoing().back()).reason, ByeReason::unsupported_version);
  // The extensions do not nest: a decoder of the lip contour (an older one's "profile 1")
  // does not decode the eyes, nor one of the eyes alone the lip contour.
  for (const auto& [stream, decodes] : {std::pair{PointProfile::eyes, 1u}, std::pair{PointProfile::lip_contour, 2u},
                                        std::pair{PointProfile::lip_contour_eyes, 2u}}) {
    auto e =
        ControlSession::encoder(std::nullopt, random_session_nonce(),
                                SessionParams{0x1234, 96, 16, 1000, 5004, false, "", stream}, sample_calibration(), {});
    Hello h;
    h.profile = static_cast<std::uint8_t>(decodes);
    r = e.on_message(h, {});
    ASSERT_FALSE(r.ok()) << to_string(stream);
    EXPECT_NE(r.error().message.find("this stream is profile " + std::to_string(static_cast<unsigned>(stream))),
              std::string::npos)
        << r.error().message;
  }
  // An encoder of a profile this decoder does not know.
  auto dec = ControlSession::decoder(std::nullopt, random_session_nonce(), {});
  Hello future;
  future.profile = 4;
  r = dec.on_message(future, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::unsupported);
  EXPECT_NE(r.error().message.find("point profile 4"), std::string::npos) << r.error().message;
  EXPECT_EQ(dec.state(), SessionState::closed);
  // The decoder announces every extension it decodes.
  auto fresh = ControlSession::decoder(std::nullopt, random_session_nonce(), {});
  EXPECT_EQ(std::get<Hello>(fresh.take_outgoing().front()).profile, kMaxPointProfile);
}

TEST(ControlSession, MessagesOutOfOrderCloseTheSession) {
  auto dec = ControlSession::decoder(key_of(1), random_session_nonce(), {});
  auto r = dec.on_message(SessionParams{}, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(dec.state(), SessionState::closed);
  // Params before the peer authenticated are refused too.
  auto dec2 = ControlSession::decoder(key_of(1), random_session_nonce(), {});
  Hello h;
  h.capabilities = kCapAuthenticated;
  ASSERT_TRUE(dec2.on_message(h, {}).ok());
  EXPECT_FALSE(dec2.on_message(SessionParams{}, {}).ok());
  EXPECT_FALSE(dec2.params().has_value());
}

TEST(ControlSession, TimeoutsOnTheSimulatedClock) {
  SessionClock::time_point t{};
  auto dec = ControlSession::decoder(std::nullopt, random_session_nonce(), t);
  dec.on_tick(t + std::chrono::milliseconds(4900));
  EXPECT_EQ(dec.state(), SessionState::handshaking);
  dec.on_tick(t + std::chrono::milliseconds(5100));
  EXPECT_EQ(dec.state(), SessionState::closed);
  EXPECT_NE(dec.close_error()->message.find("handshake"), std::string::npos);

  Pair p(std::nullopt, std::nullopt);
  p.pump();
  ASSERT_EQ(p.enc.state(), SessionState::established);
  p.enc.on_tick(p.now + std::chrono::seconds(9));
  EXPECT_EQ(p.enc.state(), SessionState::established);
  p.enc.on_tick(p.now + std::chrono::seconds(11));
  EXPECT_EQ(p.enc.state(), SessionState::closed);
  // The decoder times out a silent encoder too (its reports go unanswered), and not one
  // that answers them.
  Pair q(std::nullopt, std::nullopt);
  q.pump();
  ASSERT_EQ(q.dec.state(), SessionState::established);
  for (int s = 1; s <= 30; ++s) {
    q.now += std::chrono::seconds(1);
    q.dec.on_tick(q.now);
    q.pump();  // the report out, the encoder's StreamPosition back
  }
  EXPECT_EQ(q.dec.state(), SessionState::established);
  q.dec.on_tick(q.now + std::chrono::seconds(9));
  EXPECT_EQ(q.dec.state(), SessionState::established);
  q.dec.on_tick(q.now + std::chrono::seconds(11));
  ASSERT_EQ(q.dec.state(), SessionState::closed);
  EXPECT_NE(q.dec.close_error()->message.find("encoder silent"), std::string::npos);
}

}  // namespace
}  // namespace mbasic::protocol
