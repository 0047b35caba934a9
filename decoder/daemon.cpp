// mbasic-decoder's display pipeline: control connection -> UDP -> open (AEAD, sequence) ->
// codec -> pose + parameters -> render ticks. Thin glue over protocol/, protocol/transport/
// and decoder/; one thread, one io_context.
#include "daemon.hpp"

#include <chrono>
#include <cstdio>

#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/common/log.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"
#include "mbasic/transport/capture.hpp"
#include "playout.hpp"

namespace mbasic::decoder {
namespace {

using Clock = std::chrono::steady_clock;
namespace asio = boost::asio;

int fail(const Error& e, int code) { return report_failure(e, code); }




}  // namespace

int report_failure(const Error& e, int code) {
  std::fprintf(stderr, "mbasic-decoder: %s\n", e.message.c_str());
  return code;
}

int run_display_pipeline(const DecoderOptions& o) {
  const Logger logger("mbasic-decoder", parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  const DaemonOptions& d = o.daemon;
  auto server = transport::parse_endpoint(d.connect);
  if (!server) return fail(server.error(), 2);
  auto listen = transport::parse_endpoint(o.listen, true);
  if (!listen) return fail(listen.error(), 2);
  std::optional<protocol::Key> psk;
  if (!d.key_file.empty()) {
    auto k = protocol::load_key_file(d.key_file);
    if (!k) return fail(k.error(), 10);
    psk = *k;
  }
  if (auto ok = transport::check_security_policy(*server, psk.has_value(), d.insecure); !ok) return fail(ok.error(), 10);
  int setup_code = 0;
  auto playout = Playout::create(o, setup_code);
  if (!playout) return fail(playout.error(), setup_code);
  Playout& play = **playout;

  auto group_interface = transport::find_multicast_interface(d.multicast_interface);
  if (!group_interface) return fail(group_interface.error(), 9);

  asio::io_context io;
  auto opened = transport::MediaReceiver::open(io, *listen, *group_interface);
  if (!opened) return fail(opened.error(), 9);
  // The unicast socket, replaced by one joined to the group when the encoder multicasts.
  std::unique_ptr<transport::MediaReceiver> receiver = std::move(*opened);
  std::vector<std::unique_ptr<transport::MediaReceiver>> retired;  // stopped; kept until their handlers are done
  transport::Endpoint local = receiver->local_endpoint();
  const std::uint16_t media_port = d.advertise_media_port ? static_cast<std::uint16_t>(d.advertise_media_port) : local.port;
  transport::MediaReceiver::Handler on_datagram;

  int exit_code = 0;
  bool stopping = false;
  Clock::time_point last_key_request{};
  const auto period = std::chrono::microseconds(static_cast<std::int64_t>(1e6 / d.fps));
  std::shared_ptr<transport::ControlClient> client;
  std::unique_ptr<transport::PcapngWriter> recorder;
  auto stop = [&](int code) {
    if (stopping) return;
    stopping = true;
    exit_code = code;
    receiver->stop();
    if (client) client->close();
    io.stop();
  };

  transport::ControlClient::Callbacks cb;
  asio::steady_timer reconnect_timer(io);
  std::function<void()> connect_now;
  cb.on_established = [&](const protocol::SessionParams& p, const protocol::Calibration& c, std::optional<protocol::Key> key) {
    int code = 0;
    // A multicast session: join the group the encoder names (once; a reconnect to the same
    // group keeps the socket).
    if (!p.multicast_group.empty()) {
      boost::system::error_code ec;
      const transport::Endpoint group{asio::ip::make_address(p.multicast_group, ec), p.media_port};
      if (ec || !group.address.is_multicast()) {
        logger.log(LogLevel::error, "the encoder's multicast group '%s' is not a multicast address", p.multicast_group.c_str());
        stop(11);
        return;
      }
      if (local.address != group.address || local.port != group.port) {
        auto joined = transport::MediaReceiver::open(io, group, *group_interface);
        if (!joined) {
          logger.log(LogLevel::error, "%s", joined.error().message.c_str());
          stop(9);
          return;
        }
        receiver->stop();
        retired.push_back(std::move(receiver));
        receiver = std::move(*joined);
        local = group;
        receiver->start(on_datagram);
        logger.log(LogLevel::info, "joined multicast group %s", group.to_string().c_str());
      }
    }
    if (auto ok = play.start_session(p.ssrc, p.payload_type, c, key, code); !ok) {
      logger.log(LogLevel::error, "%s", ok.error().message.c_str());
      stop(code);
      return;
    }
    if (const auto position = client->stream_position()) play.set_stream_position(*position);
    // Datagrams that came before the parameters (the first key frame can overtake them).
    if (play.release_early() == Playout::Outcome::need_key_frame) {
      last_key_request = Clock::now();
      client->request_key_frame();
    }
    if (!d.record.empty() && !recorder) {
      transport::SessionDescription sd;
      sd.ssrc = p.ssrc;
      sd.payload_type = p.payload_type;
      sd.secure = key.has_value();
      sd.encoder_nonce = client->encoder_nonce().value_or(protocol::SessionNonce{});
      sd.camera = c;
      auto w = transport::PcapngWriter::create(d.record, transport::describe_session(sd));
      if (!w) {
        logger.log(LogLevel::error, "%s", w.error().message.c_str());
        stop(6);
        return;
      }
      recorder = std::move(*w);
    }
    logger.log(LogLevel::info, "session with %s established (ssrc %08x, %s, %ux%u)", d.connect.c_str(), p.ssrc,
                 key ? "authenticated" : "unauthenticated", c.width, c.height);
    // The socket is open and the group joined: the first report tells the encoder so.
    client->report_now();
  };
  cb.on_closed = [&](const Error& why) {
    const bool normal = why.code == ErrorCode::end_of_stream || why.message.find("normal") != std::string::npos ||
                        why.message.find("shutting") != std::string::npos;
    logger.log(LogLevel::info, "control channel closed: %s", why.message.c_str());
    // --reconnect: an encoder that went away (or is not up yet) is tried again every half
    // second; its next session (a new SSRC) is followed at once. A wrong key or another
    // protocol version is final.
    if (d.reconnect && !stopping && why.code != ErrorCode::auth_failed && why.code != ErrorCode::unsupported) {
      reconnect_timer.expires_after(std::chrono::milliseconds(500));
      reconnect_timer.async_wait([&](const boost::system::error_code& ec) {
        if (!ec && !stopping) connect_now();
      });
      return;
    }
    const int code = normal ? 0 : (why.code == ErrorCode::auth_failed ? 10 : (why.code == ErrorCode::unsupported ? 11 : 9));
    // The Bye can overtake the last datagrams (TCP and UDP are separate queues): give those a
    // moment to arrive, let the jitter buffer go, then stop.
    reconnect_timer.expires_after(std::chrono::milliseconds(normal ? 300 : 0));
    reconnect_timer.async_wait([&, code](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      (void)play.flush();
      stop(code);
    });
  };
  cb.on_stream_position = [&](std::uint64_t next_extended) { play.set_stream_position(next_extended); };
  connect_now = [&] { client = transport::ControlClient::connect(io, *server, psk, media_port, {}, cb); };
  connect_now();

  on_datagram = [&](std::span<const std::uint8_t> datagram, const transport::Endpoint& from) {
    const std::int64_t recv_us = steady_now_us();
    if (recorder) {
      const auto wall = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch());
      (void)recorder->write_udp(wall.count(), from, local, datagram);
    }
    const auto outcome = play.on_datagram(datagram, recv_us);
    // A predicted frame whose reference we lack: ask for a key frame (again after two frame
    // periods if none came).
    if (outcome == Playout::Outcome::need_key_frame && Clock::now() - last_key_request > period * 2) {
      last_key_request = Clock::now();
      client->request_key_frame();
    }
    if (d.frames > 0 && static_cast<long>(play.counters().decoded) >= d.frames) stop(0);
  };
  receiver->start(on_datagram);

  // Ticks every 5 ms: the jitter buffer's waits, and concealment: when nothing rendered for
  // 1.5 frame periods, the held face again, so a loss holds the face still instead of
  // freezing the output.
  asio::steady_timer tick(io);
  std::function<void()> on_tick = [&] {
    tick.expires_after(std::chrono::milliseconds(5));
    tick.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      // The jitter buffer's timeouts, then concealment.
      if (play.on_tick(steady_now_us()) == Playout::Outcome::need_key_frame && Clock::now() - last_key_request > period * 2) {
        last_key_request = Clock::now();
        client->request_key_frame();
      }
      if (play.in_session() && Clock::now() - play.last_render() > period * 3 / 2) play.render_held();
      if (play.poll_window()) {
        stop(0);  // the user closed the window
        return;
      }
      on_tick();
    });
  };
  on_tick();

  // Receiver reports and the stats line.
  asio::steady_timer report_timer(io);
  auto last_stats = Clock::now();
  PlayoutCounters at_last_stats;
  std::uint64_t resyncs_logged = 0;
  std::int64_t lost_at_resync = 0;
  std::function<void()> on_report = [&] {
    report_timer.expires_after(std::chrono::milliseconds(500));
    report_timer.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      const auto& n = play.counters();
      if (const auto* seq = play.sequence()) {
        protocol::ReceiverReport r;
        r.ssrc = play.ssrc();
        r.highest_sequence = static_cast<std::uint32_t>(seq->highest_extended());
        r.cumulative_lost = static_cast<std::int32_t>(std::max<std::int64_t>(0, seq->lost()));
        r.late = static_cast<std::uint32_t>(seq->late());
        r.duplicates = static_cast<std::uint32_t>(seq->duplicates() + n.replayed);
        r.rejected = static_cast<std::uint32_t>(n.rejected);
        client->set_report(r);
        // A jump beyond the dropout that a datagram's tag (or the stream position) proved.
        if (seq->resyncs() < resyncs_logged) resyncs_logged = 0, lost_at_resync = 0;  // a new session
        if (seq->resyncs() > resyncs_logged) {
          logger.log(LogLevel::info, "stream resumed after a gap: %lld datagrams lost since the last resume",
                     static_cast<long long>(seq->lost() - lost_at_resync));
          resyncs_logged = seq->resyncs();
          lost_at_resync = seq->lost();
        }
      }
      const double dt = std::chrono::duration<double>(Clock::now() - last_stats).count();
      if (d.stats_interval_s > 0 && dt >= d.stats_interval_s) {
        logger.log(LogLevel::info, "%.1f decoded/s, %.1f rendered/s, %.2f kbit/s wire, %llu rejected, %lld lost",
                     (n.decoded - at_last_stats.decoded) / dt, (n.rendered - at_last_stats.rendered) / dt,
                     (n.wire_bytes - at_last_stats.wire_bytes) * 8 / dt / 1000, static_cast<unsigned long long>(n.rejected),
                     static_cast<long long>(play.sequence() ? std::max<std::int64_t>(0, play.sequence()->lost()) : 0));
        last_stats = Clock::now();
        at_last_stats = n;
      }
      on_report();
    });
  };
  on_report();

  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) stop(0);
  });
  io.run();
  play.write_summary();
  logger.log(LogLevel::info, "%s", play.summary().dump().c_str());
  return exit_code;
}

}  // namespace mbasic::decoder
