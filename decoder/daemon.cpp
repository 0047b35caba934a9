// mbasic-decoder's display pipeline, as its stages: the control (the connection to the
// encoder, its session, reconnecting); the receive (the UDP socket, a multicast group joined
// when the session names one, --record); the playout (open, decode, pose and parameters,
// render: Playout, playout.hpp) with its key-frame requests; the ticks (the jitter buffer's
// waits, concealment, the window); the reports (receiver reports, the stats line). Thin glue
// over protocol/, protocol/transport/ and decoder/; one thread, one io_context.
#include "daemon.hpp"

#include <chrono>
#include <cstdio>

#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/log.hpp"
#include "mbasic/decoder.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/capture.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/janus.hpp"
#include "mbasic/transport/media_socket.hpp"
#include "playout.hpp"

namespace mbasic::decoder {
namespace {

using Clock = std::chrono::steady_clock;
namespace asio = boost::asio;

constexpr auto kTickPeriod = std::chrono::milliseconds(5);        // the jitter buffer's and concealment's clock
constexpr auto kReportPeriod = std::chrono::milliseconds(500);    // receiver report numbers and the stats line
constexpr auto kReconnectDelay = std::chrono::milliseconds(500);  // --reconnect: the next try
constexpr auto kRefusedLogInterval = std::chrono::seconds(5);
constexpr auto kJanusRetry = std::chrono::seconds(
    2);  // --janus --reconnect: the next try to watch    // --in-band: refused descriptions, a line at most this often
// After a normal Bye, the stream quiet this long means its last datagrams are in.
constexpr auto kByeGrace = std::chrono::milliseconds(300);

// What the daemon needs before it starts: where the encoder is, where to listen, the key.
struct DecoderNetwork {
  transport::Endpoint server, listen;
  std::optional<protocol::Key> psk;
  transport::MulticastInterface group_interface;
};

Result<DecoderNetwork> network_setup(const DecoderOptions& o, int& code) {
  const DaemonOptions& d = o.daemon;
  DecoderNetwork n;
  auto listen = transport::parse_endpoint(o.listen, true);
  if (!listen) return code = 2, listen.error();
  n.listen = *listen;
  if (!d.in_band) {
    auto server = transport::parse_endpoint(d.connect);
    if (!server) return code = 2, server.error();
    n.server = *server;
  }
  // In band, whoever can send to the listening socket could start a session: without a key,
  // only on loopback (or --insecure), as towards an encoder.
  auto key = transport::load_session_key(d.key_file, d.in_band ? n.listen : n.server, d.insecure);
  if (!key) return code = 10, key.error();
  n.psk = *key;
  // Through a relay anyone may have sent the stream: a key, or --insecure.
  if (!d.janus.empty() && !n.psk && !d.insecure)
    return code = 10,
           make_error(ErrorCode::invalid_argument, "--janus: a stream through a relay needs --key (or --insecure)");
  auto group_interface = transport::find_multicast_interface(d.multicast_interface);
  if (!group_interface) return code = 9, group_interface.error();
  n.group_interface = *group_interface;
  return n;
}

class DisplayDaemon {
 public:
  DisplayDaemon(asio::io_context& io, const DecoderOptions& o, const DecoderNetwork& net, Playout& play,
                std::unique_ptr<transport::MediaReceiver> receiver)
      : io_(io),
        d_(o.daemon),
        net_(net),
        play_(play),
        logger_("mbasic-decoder", log_level(o)),
        receiver_(std::move(receiver)),
        local_(receiver_ ? receiver_->local_endpoint() : transport::Endpoint{}),
        media_port_(d_.advertise_media_port ? static_cast<std::uint16_t>(d_.advertise_media_port) : local_.port),
        period_(std::chrono::microseconds(static_cast<std::int64_t>(1e6 / d_.fps))) {}

  // Runs until the session ends, a signal comes or the window closes; the exit code.
  int run() {
    if (!d_.in_band) connect();
    if (receiver_)
      receiver_->start([this](std::span<const std::uint8_t> datagram, const transport::Endpoint& from) {
        on_datagram(datagram, from);
      });
    if (!d_.janus.empty() && !subscribe_to_janus()) return exit_code_;
    schedule_tick();
    schedule_report();
    asio::signal_set signals(io_, SIGINT, SIGTERM);
    signals.async_wait([this](const boost::system::error_code& ec, int) {
      if (!ec) stop(0);
    });
    io_.run();
    play_.write_summary();
    logger_.log(LogLevel::info, "%s", play_.summary().dump().c_str());
    return exit_code_;
  }

 private:
  static LogLevel log_level(const DecoderOptions& o) {
    const auto l = parse_log_level(o.log_level);
    return l.ok() ? *l : LogLevel::info;
  }

  void stop(int code) {
    if (stopping_) return;
    stopping_ = true;
    exit_code_ = code;
    if (receiver_) receiver_->stop();
    if (janus_) janus_->stop();
    if (client_) client_->close();
    io_.stop();
  }

  // --- The control: the connection, its session, reconnecting. ---
  void connect() {
    transport::ControlClient::Callbacks cb;
    cb.on_established = [this](const protocol::SessionParams& p, const protocol::Calibration& c,
                               std::optional<protocol::Key> key) { on_established(p, c, key); };
    cb.on_closed = [this](const Error& why) { on_closed(why); };
    cb.on_stream_position = [this](std::uint64_t next_extended) { play_.set_stream_position(next_extended); };
    client_ = transport::ControlClient::connect(io_, net_.server, net_.psk, media_port_, {}, cb);
  }

  void on_established(const protocol::SessionParams& p, const protocol::Calibration& c,
                      std::optional<protocol::Key> key) {
    if (!p.multicast_group.empty() && !join_group(p)) return;
    int code = 0;
    StreamSession session;
    session.ssrc = p.ssrc;
    session.payload_type = p.payload_type;
    session.profile = p.profile;
    session.tag_bytes = p.tag_bytes;
    session.calibration = c;
    session.media_key = key;
    if (auto ok = play_.start_session(session, code); !ok) {
      logger_.log(LogLevel::error, "%s", ok.error().message.c_str());
      stop(code);
      return;
    }
    if (const auto position = client_->stream_position()) play_.set_stream_position(*position);
    // Datagrams that came before the parameters (the first key frame can overtake them); a
    // key frame asked for at once if they need one.
    after_playout(play_.release_early(), true);
    if (!d_.record.empty() && !recorder_ &&
        !open_recording(p, c, key, client_->encoder_nonce().value_or(protocol::SessionNonce{}),
                        client_->stream_position()))
      return;
    logger_.log(LogLevel::info, "session with %s established (ssrc %08x, %s, %ux%u)", d_.connect.c_str(), p.ssrc,
                key ? "authenticated" : "unauthenticated", c.width, c.height);
    // The socket is open and the group joined: the first report tells the encoder so.
    client_->report_now();
  }

  void on_closed(const Error& why) {
    const bool normal = why.code == ErrorCode::end_of_stream || why.message.find("normal") != std::string::npos ||
                        why.message.find("shutting") != std::string::npos;
    logger_.log(LogLevel::info, "control channel closed: %s", why.message.c_str());
    // --reconnect: an encoder that went away (or is not up yet) is tried again every half
    // second; its next session (a new SSRC) is followed at once. A wrong key or another
    // protocol version is final.
    if (d_.reconnect && !stopping_ && why.code != ErrorCode::auth_failed && why.code != ErrorCode::unsupported) {
      reconnect_timer_.expires_after(kReconnectDelay);
      reconnect_timer_.async_wait([this](const boost::system::error_code& ec) {
        if (!ec && !stopping_) connect();
      });
      return;
    }
    const int code =
        normal ? 0 : (why.code == ErrorCode::auth_failed ? 10 : (why.code == ErrorCode::unsupported ? 11 : 9));
    finish_after_quiet(code, normal ? kByeGrace : std::chrono::milliseconds(0));
  }

  // The Bye can overtake the last datagrams (TCP and UDP are separate queues), and a decoder
  // that fell behind still has some in its socket: it stops once the stream has been quiet
  // for `quiet` (each datagram handled starts the wait again), then lets the jitter buffer go.
  void finish_after_quiet(int code, std::chrono::milliseconds quiet) {
    reconnect_timer_.expires_after(quiet);
    reconnect_timer_.async_wait([this, code, quiet](const boost::system::error_code& ec) {
      if (ec || stopping_) return;
      if (quiet.count() > 0 && Clock::now() - last_datagram_ < quiet) {
        finish_after_quiet(code, quiet);
        return;
      }
      (void)play_.flush();
      stop(code);
    });
  }

  // --- The receive through Janus (--janus): a WebRTC viewer of its mountpoint; the stream
  // describes itself (--in-band). A failure later ends the run with exit 9. ---
  bool subscribe_to_janus() {
    transport::JanusOptions jo;
    jo.url = d_.janus;
    jo.mountpoint = d_.mountpoint;
    if (!d_.janus_secrets.empty()) {
      auto read = transport::read_janus_secrets(d_.janus_secrets, jo);
      if (!read) {
        logger_.log(LogLevel::error, "%s", read.error().message.c_str());
        exit_code_ = 2;
        return false;
      }
      jo = *read;
    }
    jo.resubscribe = d_.reconnect;
    auto j = transport::JanusReceiver::start(
        io_, jo, [this](std::span<const std::uint8_t> datagram) { on_datagram(datagram, transport::Endpoint{}); },
        [this](const Error& why) {
          logger_.log(LogLevel::error, "%s", why.message.c_str());
          stop(9);
        },
        [this](const std::string& what) { logger_.log(LogLevel::info, "Janus: %s", what.c_str()); });
    if (!j) {
      if (d_.reconnect) {  // Janus not up yet (or gone): tried again, as --reconnect does an encoder
        logger_.log(LogLevel::info, "%s; trying again every 2 s", j.error().message.c_str());
        reconnect_timer_.expires_after(kJanusRetry);
        reconnect_timer_.async_wait([this](const boost::system::error_code& ec) {
          if (!ec && !stopping_) (void)subscribe_to_janus();
        });
        return true;
      }
      logger_.log(LogLevel::error, "%s", j.error().message.c_str());
      exit_code_ = 9;
      return false;
    }
    janus_ = std::move(*j);
    logger_.log(LogLevel::info, "watching mountpoint %llu of Janus at %s",
                static_cast<unsigned long long>(d_.mountpoint), d_.janus.c_str());
    return true;
  }

  // --- The receive: the socket, a group joined, the recording. ---
  // A multicast session: join the group the encoder names (once; a reconnect to the same
  // group keeps the socket).
  bool join_group(const protocol::SessionParams& p) {
    boost::system::error_code ec;
    const transport::Endpoint group{asio::ip::make_address(p.multicast_group, ec), p.media_port};
    if (ec || !group.address.is_multicast()) {
      logger_.log(LogLevel::error, "the encoder's multicast group '%s' is not a multicast address",
                  p.multicast_group.c_str());
      stop(11);
      return false;
    }
    if (local_.address == group.address && local_.port == group.port) return true;
    auto joined = transport::MediaReceiver::open(io_, group, net_.group_interface);
    if (!joined) {
      logger_.log(LogLevel::error, "%s", joined.error().message.c_str());
      stop(9);
      return false;
    }
    receiver_->stop();
    retired_.push_back(std::move(receiver_));  // stopped; kept until its handlers are done
    receiver_ = std::move(*joined);
    local_ = group;
    receiver_->start([this](std::span<const std::uint8_t> datagram, const transport::Endpoint& from) {
      on_datagram(datagram, from);
    });
    logger_.log(LogLevel::info, "joined multicast group %s", group.to_string().c_str());
    return true;
  }

  // position: the stream's place as the recording starts.
  bool open_recording(const protocol::SessionParams& p, const protocol::Calibration& c,
                      const std::optional<protocol::Key>& key, const protocol::SessionNonce& nonce,
                      std::optional<std::uint64_t> position) {
    transport::SessionDescription sd;
    sd.ssrc = p.ssrc;
    sd.payload_type = p.payload_type;
    sd.secure = key.has_value();
    sd.encoder_nonce = nonce;
    sd.camera = c;
    sd.stream_position = position;
    sd.profile = p.profile;
    sd.tag_bytes = p.tag_bytes;
    auto w = transport::PcapngWriter::create(d_.record, transport::describe_session(sd));
    if (!w) {
      logger_.log(LogLevel::error, "%s", w.error().message.c_str());
      stop(6);
      return false;
    }
    recorder_ = std::move(*w);
    return true;
  }

  void on_datagram(std::span<const std::uint8_t> datagram, const transport::Endpoint& from) {
    const std::int64_t recv_us = steady_now_us();
    last_datagram_ = Clock::now();
    if (recorder_) {
      const auto wall =
          std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch());
      (void)recorder_->write_udp(wall.count(), from, local_, datagram);
    }
    const auto outcome = play_.on_datagram(datagram, recv_us);
    if (d_.in_band && !in_band(outcome)) return;
    after_playout(outcome);
    if (d_.frames > 0 && static_cast<long>(play_.counters().stream.decoded) >= d_.frames) stop(0);
  }

  // --- In band (--in-band): the stream's description starts a session (the playout's
  // StreamPlayer reads it), and a description of another SSRC the next; until then nothing can
  // be checked. False when the run stops. ---
  bool in_band(Playout::Outcome outcome) {
    if (const auto& failed = play_.failure()) {  // a session the display cannot follow
      logger_.log(LogLevel::error, "%s", failed->second.message.c_str());
      stop(failed->first);
      return false;
    }
    if (outcome == Playout::Outcome::rejected && !play_.in_session()) {
      // A wrong key (or a forger) sends many: counted, a line every few seconds.
      if (Clock::now() - refused_logged_ > kRefusedLogInterval) {
        logger_.log(LogLevel::warn, "stream description refused: %s (%llu datagrams refused so far)",
                    play_.last_refusal().message.c_str(),
                    static_cast<unsigned long long>(play_.counters().stream.rejected));
        refused_logged_ = Clock::now();
      }
      return true;
    }
    if (outcome != Playout::Outcome::session) return true;
    const StreamSession& s = play_.session();
    const protocol::Calibration& c = s.calibration;
    if (!d_.record.empty() && !recorder_) {
      protocol::SessionParams p;
      p.ssrc = s.ssrc;
      p.payload_type = s.payload_type;
      p.profile = s.profile;
      p.tag_bytes = s.tag_bytes;
      if (!open_recording(p, c, s.media_key, s.encoder_nonce, s.described_at)) return false;
    }
    logger_.log(LogLevel::info, "session from the stream's description (ssrc %08x, %s, %ux%u)", s.ssrc,
                s.media_key ? "authenticated" : "unauthenticated", c.width, c.height);
    return true;
  }

  // --- The playout's key-frame requests: a predicted frame whose reference we lack asks
  // for a key frame (again after two frame periods if none came; in band there is no one to
  // ask: key frames come at the key interval). ---
  void after_playout(Playout::Outcome outcome, bool at_once = false) {
    if (!client_) return;
    if (outcome == Playout::Outcome::need_key_frame && (at_once || Clock::now() - last_key_request_ > period_ * 2)) {
      last_key_request_ = Clock::now();
      client_->request_key_frame();
    }
  }

  // --- The ticks: the jitter buffer's timeouts, then concealment (when nothing rendered for
  // 1.5 frame periods, the held face again, so a loss holds the face still instead of
  // freezing the output), and the window's events. ---
  void schedule_tick() {
    tick_timer_.expires_after(kTickPeriod);
    tick_timer_.async_wait([this](const boost::system::error_code& ec) {
      if (ec || stopping_) return;
      after_playout(play_.on_tick(steady_now_us()));
      // --stop-after counts the frames a tick plays too (a joined datagram's later ones).
      if (d_.frames > 0 && static_cast<long>(play_.counters().stream.decoded) >= d_.frames) {
        stop(0);
        return;
      }
      if (play_.in_session() && Clock::now() - play_.last_render() > period_ * 3 / 2) play_.render_held();
      if (play_.poll_window()) {
        stop(0);  // the user closed the window
        return;
      }
      schedule_tick();
    });
  }

  // --- The reports: the receiver report's numbers, a resume after a gap, the stats line. ---
  void schedule_report() {
    report_timer_.expires_after(kReportPeriod);
    report_timer_.async_wait([this](const boost::system::error_code& ec) {
      if (ec || stopping_) return;
      if (const auto* seq = play_.sequence()) report(*seq);
      log_stats();
      schedule_report();
    });
  }

  void report(const protocol::SequenceTracker& seq) {
    const auto& n = play_.counters();
    protocol::ReceiverReport r;
    r.ssrc = play_.ssrc();
    r.highest_sequence = static_cast<std::uint32_t>(seq.highest_extended());
    r.cumulative_lost = static_cast<std::int32_t>(std::max<std::int64_t>(0, seq.lost()));
    r.late = static_cast<std::uint32_t>(seq.late());
    r.duplicates = static_cast<std::uint32_t>(seq.duplicates() + n.stream.replayed);
    r.rejected = static_cast<std::uint32_t>(n.stream.rejected);
    if (client_) client_->set_report(r);
    // A jump beyond the dropout that a datagram's tag (or the stream position) proved.
    if (seq.resyncs() < resyncs_logged_) resyncs_logged_ = 0, lost_at_resync_ = 0;  // a new session
    if (seq.resyncs() > resyncs_logged_) {
      logger_.log(LogLevel::info, "stream resumed after a gap: %lld datagrams lost since the last resume",
                  static_cast<long long>(seq.lost() - lost_at_resync_));
      resyncs_logged_ = seq.resyncs();
      lost_at_resync_ = seq.lost();
    }
  }

  void log_stats() {
    const auto& n = play_.counters();
    const double dt = std::chrono::duration<double>(Clock::now() - last_stats_).count();
    if (d_.stats_interval_s <= 0 || dt < d_.stats_interval_s) return;
    logger_.log(LogLevel::info, "%.1f decoded/s, %.1f rendered/s, %.2f kbit/s wire, %llu rejected, %lld lost",
                (n.stream.decoded - at_last_stats_.stream.decoded) / dt, (n.rendered - at_last_stats_.rendered) / dt,
                (n.stream.wire_bytes - at_last_stats_.stream.wire_bytes) * 8 / dt / 1000,
                static_cast<unsigned long long>(n.stream.rejected),
                static_cast<long long>(play_.sequence() ? std::max<std::int64_t>(0, play_.sequence()->lost()) : 0));
    last_stats_ = Clock::now();
    at_last_stats_ = n;
  }

  asio::io_context& io_;
  const DaemonOptions& d_;
  const DecoderNetwork& net_;
  Playout& play_;
  const Logger logger_;
  std::unique_ptr<transport::MediaReceiver>
      receiver_;  // the unicast socket, or one joined to the group (none with --janus)
  std::unique_ptr<transport::JanusReceiver> janus_;  // --janus
  std::vector<std::unique_ptr<transport::MediaReceiver>> retired_;
  transport::Endpoint local_;
  const std::uint16_t media_port_;
  const std::chrono::microseconds period_;  // a frame period at --fps
  std::shared_ptr<transport::ControlClient> client_;
  std::unique_ptr<transport::PcapngWriter> recorder_;
  Clock::time_point refused_logged_{};
  int exit_code_ = 0;
  bool stopping_ = false;
  Clock::time_point last_key_request_{};
  Clock::time_point last_datagram_{};
  Clock::time_point last_stats_ = Clock::now();
  PlayoutCounters at_last_stats_;
  std::uint64_t resyncs_logged_ = 0;
  std::int64_t lost_at_resync_ = 0;
  asio::steady_timer reconnect_timer_{io_}, tick_timer_{io_}, report_timer_{io_};
};

}  // namespace

int run_display_pipeline(const DecoderOptions& o) {
  int code = 0;
  auto net = network_setup(o, code);
  if (!net) return fail(net.error(), code);
  auto playout = Playout::create(o, net->psk, code);
  if (!playout) return fail(playout.error(), code);
  asio::io_context io;
  std::unique_ptr<transport::MediaReceiver> receiver;
  if (o.daemon.janus.empty()) {
    auto opened = transport::MediaReceiver::open(io, net->listen, net->group_interface);
    if (!opened) return fail(opened.error(), 9);
    receiver = std::move(*opened);
  }
  DisplayDaemon daemon(io, o, *net, **playout, std::move(receiver));
  return daemon.run();
}

}  // namespace mbasic::decoder
