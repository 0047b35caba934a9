// Real sockets on loopback: the TCP control handshake, the sealed UDP stream, and the
// failures a user meets (wrong key, replayed datagrams, a port in use, no encoder).
#include <chrono>
#include <map>

#include <gtest/gtest.h>
#include <boost/asio/io_context.hpp>

#include "face_tracks.hpp"
#include "mbasic/protocol/frame_codec.hpp"
#include "mbasic/protocol/secure.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::transport {
namespace {

using namespace std::chrono_literals;
namespace asio = boost::asio;

protocol::Key key_of(std::uint8_t v) {
  protocol::Key k{};
  k.fill(v);
  return k;
}

// Runs the io_context until done() or a deadline; returns whether done() became true.
template <typename F>
bool run_until(asio::io_context& io, F done, std::chrono::milliseconds limit = 5000ms) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!done() && std::chrono::steady_clock::now() < end) {
    io.run_for(10ms);
    if (io.stopped()) io.restart();
  }
  return done();
}

protocol::Calibration calibration() {
  protocol::Calibration c;
  c.fx = c.fy = 800;
  c.cx = 319.5;
  c.cy = 239.5;
  c.width = 640;
  c.height = 480;
  return c;
}

struct Fixture {
  asio::io_context io;
  std::unique_ptr<ControlServer> server;
  std::vector<Endpoint> media_destinations;
  int key_requests = 0, reports = 0, closed = 0, ready = 0;
  int reports_when_ready = -1;  // reports seen when on_ready came
  std::optional<Error> server_close_reason;
  protocol::SessionNonce nonce = protocol::random_session_nonce();
  std::uint32_t ssrc = protocol::random_u32();

  int refused = 0;

  explicit Fixture(std::optional<protocol::Key> key, const std::string& listen = "127.0.0.1:0",
                   std::size_t per_address_cap = 8) {
    ControlServer::Config cfg;
    cfg.max_handshaking_per_address = per_address_cap;
    cfg.listen = parse_endpoint(listen, true).value();
    cfg.psk = key;
    cfg.nonce = nonce;
    cfg.params.ssrc = ssrc;
    cfg.params.secure = key.has_value();
    cfg.calibration = calibration();
    ControlServer::Callbacks cb;
    cb.on_established = [this](const Endpoint&, std::optional<Endpoint> to) {
      if (to) media_destinations.push_back(*to);
    };
    cb.on_closed = [this](const Endpoint&, std::optional<Endpoint>, const Error& why) {
      ++closed;
      server_close_reason = why;
    };
    cb.on_key_frame_request = [this](const Endpoint&) { ++key_requests; };
    cb.on_refused = [this](const Endpoint&, const Error&) { ++refused; };
    cb.on_report = [this](const Endpoint&, const protocol::ReceiverReport&) { ++reports; };
    cb.on_ready = [this](const Endpoint&) {
      ++ready;
      reports_when_ready = reports;
    };
    auto s = ControlServer::start(io, cfg, cb);
    EXPECT_TRUE(s.ok()) << s.error().message;
    server = std::move(*s);
  }
};

TEST(TransportIntegration, KeyedSessionCarriesTheStreamExactly) {
  Fixture f(key_of(0x11));
  auto receiver = MediaReceiver::open(f.io, parse_endpoint("127.0.0.1:0", true).value());
  ASSERT_TRUE(receiver.ok()) << receiver.error().message;
  const Endpoint media_at = (*receiver)->local_endpoint();

  std::optional<protocol::SessionParams> params;
  std::optional<protocol::Key> media_key;
  ControlClient::Callbacks cb;
  cb.on_established = [&](const protocol::SessionParams& p, const protocol::Calibration& c,
                          std::optional<protocol::Key> k) {
    params = p;
    media_key = k;
    EXPECT_EQ(c.width, 640);
  };
  auto client = ControlClient::connect(f.io, f.server->local_endpoint(), key_of(0x11), media_at.port, {}, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return params.has_value() && !f.media_destinations.empty(); }));
  ASSERT_TRUE(media_key.has_value());
  EXPECT_EQ(params->ssrc, f.ssrc);
  EXPECT_EQ(f.media_destinations[0].port, media_at.port);

  // The encoder side: codec -> sealer -> UDP.
  const auto enc_key = protocol::derive_media_key(key_of(0x11), f.nonce, f.ssrc);
  EXPECT_EQ(enc_key, *media_key);
  auto sender = MediaSender::open(f.io, f.media_destinations[0]).value();
  sender.add_destination(f.media_destinations[0]);
  auto encoder = protocol::FrameEncoder::create({}).value();
  protocol::PacketSealer sealer(enc_key, f.ssrc, static_cast<std::uint16_t>(protocol::random_u32()));

  // The decoder side: UDP -> opener -> codec.
  protocol::PacketOpener opener(*media_key, params->ssrc);
  protocol::FrameDecoder decoder;
  std::map<std::uint32_t, std::uint64_t> encoder_hashes;  // by capture timestamp: frame numbers wrap every 4
  std::size_t decoded = 0, mismatches = 0, rejected = 0;
  std::vector<std::vector<std::uint8_t>> captured;
  (*receiver)->start([&](std::span<const std::uint8_t> d, const Endpoint&) {
    captured.emplace_back(d.begin(), d.end());
    auto p = opener.open(d);
    if (!p) {
      ++rejected;
      return;
    }
    auto frame = decoder.decode(p->payload);
    if (!frame) {
      ++rejected;
      return;
    }
    ++decoded;
    mismatches += encoder_hashes.at(frame->timestamp) != decoder.state_hash();
  });

  testing::TrackSettings ts;
  ts.seconds = 2.0;
  const auto track = testing::make_face_tracks(ts);
  for (const auto& tf : track) {
    auto e = encoder.encode(protocol::Frame{tf.points, tf.timestamp_90k}).value();
    encoder_hashes[tf.timestamp_90k] = encoder.state_hash();
    auto datagram = sealer.seal(e.bytes, tf.timestamp_90k, e.type == protocol::FrameType::key).value();
    ASSERT_TRUE(sender.send(datagram).ok());
    run_until(
        f.io, [&] { return decoded + rejected == captured.size() && captured.size() > 0; }, 200ms);
  }
  ASSERT_TRUE(run_until(f.io, [&] { return decoded == track.size(); }));
  EXPECT_EQ(mismatches, 0u);
  EXPECT_EQ(rejected, 0u);

  // Replays of everything captured: none accepted.
  const std::size_t before = decoded;
  const auto replay = captured;
  for (const auto& d : replay) ASSERT_TRUE(sender.send(d).ok());
  run_until(f.io, [&] { return rejected == replay.size(); });
  EXPECT_EQ(rejected, replay.size());
  EXPECT_EQ(decoded, before);
  EXPECT_EQ(opener.replays(), replay.size());

  // Control traffic: a key frame request and receiver reports reach the encoder.
  client->set_report(protocol::ReceiverReport{f.ssrc, 0, 0, 60, 0, 0, 0, 0});
  client->request_key_frame();
  ASSERT_TRUE(run_until(
      f.io, [&] { return f.key_requests == 1 && f.reports >= 1; }, 3000ms));
  client->close();
  ASSERT_TRUE(run_until(f.io, [&] { return f.closed == 1; }));
}

// A decoder is ready when its first report comes, which report_now sends at once (the
// period here is a minute, so no other report comes): on_ready fires once, before that
// report's on_report, and not again for the next.
TEST(TransportIntegration, TheFirstReportSaysTheDecoderIsReady) {
  Fixture f(key_of(0x12));
  bool established = false;
  ControlClient::Callbacks cb;
  cb.on_established = [&](const protocol::SessionParams&, const protocol::Calibration&, std::optional<protocol::Key>) {
    established = true;
  };
  protocol::ControlTimeouts timeouts;
  timeouts.report_interval = 60s;
  auto client = ControlClient::connect(f.io, f.server->local_endpoint(), key_of(0x12), 5004, timeouts, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return established; }));
  run_until(
      f.io, [] { return false; }, 200ms);
  EXPECT_EQ(f.ready, 0);  // through the handshake, not yet ready
  client->report_now();
  ASSERT_TRUE(run_until(f.io, [&] { return f.ready == 1 && f.reports == 1; }));
  EXPECT_EQ(f.reports_when_ready, 0);
  client->report_now();
  ASSERT_TRUE(run_until(f.io, [&] { return f.reports == 2; }));
  EXPECT_EQ(f.ready, 1);
  client->close();
  ASSERT_TRUE(run_until(f.io, [&] { return f.closed == 1; }));
}

TEST(TransportIntegration, WrongKeyIsRefusedAndNothingIsEstablished) {
  Fixture f(key_of(0x11));
  std::optional<Error> why;
  bool established = false;
  ControlClient::Callbacks cb;
  cb.on_established = [&](auto&&...) { established = true; };
  cb.on_closed = [&](const Error& e) { why = e; };
  auto client = ControlClient::connect(f.io, f.server->local_endpoint(), key_of(0x22), 5004, {}, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return why.has_value() && f.closed == 1; }));
  EXPECT_FALSE(established);
  EXPECT_EQ(why->code, ErrorCode::auth_failed) << why->message;
  EXPECT_TRUE(f.media_destinations.empty());
}

// Connections still in their handshake are capped per address: past the cap the server
// closes a connection as it accepts it (and says so), while a decoder that finishes its
// handshake is no longer counted and the next one gets in.
TEST(TransportIntegration, HandshakesFromOneAddressAreCapped) {
  Fixture f(key_of(0x11), "127.0.0.1:0", 2);
  std::vector<asio::ip::tcp::socket> silent;
  const asio::ip::tcp::endpoint at(f.server->local_endpoint().address, f.server->local_endpoint().port);
  for (int k = 0; k < 3; ++k) {
    silent.emplace_back(f.io);
    silent.back().connect(at);
  }
  ASSERT_TRUE(run_until(f.io, [&] { return f.refused == 1; }));
  // The third one is closed: a read ends at once.
  boost::system::error_code ec;
  std::array<char, 64> sink{};
  silent[2].non_blocking(false);
  while (!ec) silent[2].read_some(asio::buffer(sink), ec);
  EXPECT_EQ(ec, asio::error::eof);
  // Once the pending two are closed, a decoder with the key gets in.
  silent[0].close();
  silent[1].close();
  bool established = false;
  ControlClient::Callbacks cb;
  cb.on_established = [&](auto&&...) { established = true; };
  ASSERT_TRUE(run_until(f.io, [&] { return f.closed >= 2; }));
  auto client = ControlClient::connect(f.io, f.server->local_endpoint(), key_of(0x11), 5004, {}, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return established; }));
  EXPECT_EQ(f.refused, 1);
}

TEST(TransportIntegration, InsecureSessionOverIPv6Loopback) {
  Fixture f(std::nullopt, "[::1]:0");
  bool established = false;
  ControlClient::Callbacks cb;
  cb.on_established = [&](const protocol::SessionParams& p, auto&&, std::optional<protocol::Key> k) {
    established = true;
    EXPECT_FALSE(p.secure);
    EXPECT_FALSE(k.has_value());
  };
  auto client = ControlClient::connect(f.io, f.server->local_endpoint(), std::nullopt, 6000, {}, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return established && !f.media_destinations.empty(); }));
  EXPECT_TRUE(f.media_destinations[0].address.is_v6());
}

TEST(TransportIntegration, ClearErrorsForPortsInUseAndAMissingEncoder) {
  asio::io_context io;
  auto first = MediaReceiver::open(io, parse_endpoint("127.0.0.1:0", true).value());
  ASSERT_TRUE(first.ok());
  auto second = MediaReceiver::open(io, (*first)->local_endpoint());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().code, ErrorCode::unavailable);
  EXPECT_NE(second.error().message.find("in use"), std::string::npos) << second.error().message;

  Fixture f(std::nullopt);
  ControlServer::Config cfg;
  cfg.listen = f.server->local_endpoint();
  auto dup = ControlServer::start(f.io, cfg, {});
  ASSERT_FALSE(dup.ok());
  EXPECT_NE(dup.error().message.find("cannot listen"), std::string::npos);

  // Nobody listens on the port the first receiver holds over TCP: connection refused.
  std::optional<Error> why;
  ControlClient::Callbacks cb;
  cb.on_closed = [&](const Error& e) { why = e; };
  const Endpoint nobody{parse_endpoint("127.0.0.1:1").value()};
  auto client = ControlClient::connect(f.io, nobody, std::nullopt, 0, {}, cb);
  ASSERT_TRUE(run_until(f.io, [&] { return why.has_value(); }));
  EXPECT_NE(why->message.find("cannot connect"), std::string::npos) << why->message;
}

TEST(TransportIntegration, OneMulticastStreamReachesSeveralDecoders) {
  asio::io_context io;
  MulticastInterface lo;
  lo.v4_address = asio::ip::make_address_v4("127.0.0.1");
  // A port from the kernel: bind a throwaway socket to learn a free one.
  auto probe = MediaReceiver::open(io, parse_endpoint("127.0.0.1:0", true).value());
  ASSERT_TRUE(probe.ok());
  const std::uint16_t port = (*probe)->local_endpoint().port;
  (*probe)->stop();
  const Endpoint group = parse_endpoint("239.255.77.1:" + std::to_string(port)).value();
  std::array<int, 3> got{};
  std::vector<std::unique_ptr<MediaReceiver>> receivers;
  for (int i = 0; i < 3; ++i) {
    auto r = MediaReceiver::open(io, group, lo);
    ASSERT_TRUE(r.ok()) << r.error().message;
    (*r)->start([&got, i](std::span<const std::uint8_t> d, const Endpoint&) { got[i] += d.size() == 5; });
    receivers.push_back(std::move(*r));
  }
  auto sender = MediaSender::open(io, group, 1, lo);
  ASSERT_TRUE(sender.ok()) << sender.error().message;
  sender->add_destination(group);
  const std::uint8_t datagram[5] = {1, 2, 3, 4, 5};
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(sender->send(datagram).ok());
  ASSERT_TRUE(run_until(io, [&] { return got[0] == 10 && got[1] == 10 && got[2] == 10; }));
}

TEST(TransportAddresses, MulticastGroupsAndInterfaces) {
  EXPECT_TRUE(parse_multicast_group("239.255.0.1:5004").ok());
  EXPECT_TRUE(parse_multicast_group("[ff15::1]:5004").ok());
  for (const char* bad : {"10.0.0.1:5004", "[fd00::1]:5004", "239.255.0.1", "239.255.0.1:0"})
    EXPECT_EQ(parse_multicast_group(bad).error().code, ErrorCode::parse_error) << bad;
  // lo by name and by address: the same interface, both families filled in.
  const auto by_name = find_multicast_interface("lo"), by_address = find_multicast_interface("127.0.0.1");
  ASSERT_TRUE(by_name.ok()) << by_name.error().message;
  ASSERT_TRUE(by_address.ok()) << by_address.error().message;
  EXPECT_EQ(by_name->v4_address.to_string(), "127.0.0.1");
  EXPECT_GT(by_name->v6_index, 0u);
  EXPECT_EQ(by_address->v6_index, by_name->v6_index);
  EXPECT_TRUE(find_multicast_interface("")->v4_address.is_unspecified());
  EXPECT_EQ(find_multicast_interface("nosuchif0").error().code, ErrorCode::not_found);
  EXPECT_EQ(find_multicast_interface("192.0.2.99").error().code, ErrorCode::not_found);
}

TEST(TransportAddresses, ParseAndPolicy) {
  EXPECT_TRUE(parse_endpoint("127.0.0.1:5004").ok());
  EXPECT_TRUE(parse_endpoint("[::1]:5004").ok());
  EXPECT_TRUE(parse_endpoint("239.1.2.3:5004")->address.is_multicast());
  EXPECT_TRUE(parse_endpoint("0.0.0.0:0", true).ok());
  for (const char* bad : {"", "127.0.0.1", "127.0.0.1:0", "127.0.0.1:70000", "::1:5004", "[::1]5004", "localhost:5004",
                          "1.2.3.4:12x", "[zz]:1"}) {
    auto r = parse_endpoint(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, ErrorCode::parse_error);
  }
  EXPECT_TRUE(check_security_policy(parse_endpoint("127.0.0.1:1").value(), false, false).ok());
  EXPECT_TRUE(check_security_policy(parse_endpoint("[::1]:1").value(), false, false).ok());
  auto lan = check_security_policy(parse_endpoint("192.0.2.7:5004").value(), false, false);
  ASSERT_FALSE(lan.ok());
  EXPECT_NE(lan.error().message.find("--insecure"), std::string::npos);
  EXPECT_TRUE(check_security_policy(parse_endpoint("192.0.2.7:5004").value(), true, false).ok());
  EXPECT_TRUE(check_security_policy(parse_endpoint("192.0.2.7:5004").value(), false, true).ok());
}

}  // namespace
}  // namespace mbasic::transport
