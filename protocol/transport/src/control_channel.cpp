#include "mbasic/transport/control_channel.hpp"

#include <array>
#include <deque>

#include <boost/asio/connect.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>

namespace mbasic::transport {

namespace asio = boost::asio;
using asio::ip::tcp;
using protocol::ControlMessage;
using protocol::ControlSession;
using protocol::SessionClock;

namespace {
constexpr auto kTick = std::chrono::milliseconds(100);
// accept() failing (EMFILE, ENFILE, ENOBUFS) fails again at once: wait this long first.
constexpr auto kAcceptPause = std::chrono::milliseconds(100);
// A peer that sends but does not read its answers: its connection closes past this much
// queued output (a session's messages are small; a calibration is at most 512 KiB).
constexpr std::size_t kMaxQueuedBytes = 1024 * 1024;
Endpoint from_asio(const tcp::endpoint& e) { return Endpoint{e.address(), e.port()}; }
}  // namespace

// One TCP connection running one ControlSession: reads into the framer, feeds the session,
// writes what it queues, ticks it every 100 ms, and closes after a Bye is flushed.
class ControlConnection : public std::enable_shared_from_this<ControlConnection> {
 public:
  using Events = std::function<void(ControlConnection&)>;
  ControlConnection(tcp::socket socket, ControlSession session, Events on_change)
      : socket_(std::move(socket)),
        timer_(socket_.get_executor()),
        session_(std::move(session)),
        on_change_(std::move(on_change)) {
    boost::system::error_code ec;
    peer_ = from_asio(socket_.remote_endpoint(ec));
    socket_.set_option(tcp::no_delay(true), ec);
  }

  void start() {
    flush();
    read_next();
    tick();
  }

  ControlSession& session() { return session_; }
  const Endpoint& peer() const { return peer_; }
  bool finished() const { return finished_; }
  const std::optional<Error>& transport_error() const { return transport_error_; }

  void kick() { flush(); }  // after the owner queued something on the session

  void shutdown_now() {
    finished_ = true;
    boost::system::error_code ec;
    timer_.cancel();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

 private:
  void read_next() {
    auto self = shared_from_this();
    socket_.async_read_some(asio::buffer(buffer_), [this, self](const boost::system::error_code& ec, std::size_t n) {
      if (finished_) return;
      if (ec) {
        if (session_.state() != protocol::SessionState::closed)
          transport_error_ = make_error(ErrorCode::unavailable,
                                        "control connection to " + peer_.to_string() + " lost: " + ec.message());
        finish();
        return;
      }
      framer_.feed(std::span(buffer_.data(), n));
      for (;;) {
        auto msg = framer_.next();
        if (!msg) {
          session_.close(protocol::ByeReason::protocol_error, msg.error().message);
          transport_error_ = msg.error();
          break;
        }
        if (!msg->has_value()) break;
        (void)session_.on_message(**msg, SessionClock::now());
        if (session_.state() == protocol::SessionState::closed) break;
      }
      notify();
      flush();
      if (session_.state() != protocol::SessionState::closed) read_next();
    });
  }

  void tick() {
    auto self = shared_from_this();
    timer_.expires_after(kTick);
    timer_.async_wait([this, self](const boost::system::error_code& ec) {
      if (ec || finished_) return;
      session_.on_tick(SessionClock::now());
      notify();
      flush();
      if (!finished_) tick();
    });
  }

  void flush() {
    for (auto& m : session_.take_outgoing()) {
      queue_.push_back(protocol::serialize(m));
      queued_bytes_ += queue_.back().size();
    }
    if (queued_bytes_ > kMaxQueuedBytes) {
      transport_error_ = make_error(ErrorCode::unavailable,
                                    "control connection to " + peer_.to_string() + " closed: it does not read");
      finish();
      return;
    }
    if (writing_) return;
    if (queue_.empty()) {
      if (session_.state() == protocol::SessionState::closed) finish();
      return;
    }
    writing_ = true;
    auto self = shared_from_this();
    asio::async_write(
        socket_, asio::buffer(queue_.front()), [this, self](const boost::system::error_code& ec, std::size_t) {
          writing_ = false;
          if (finished_) return;
          if (ec) {
            transport_error_ =
                make_error(ErrorCode::unavailable, "control write to " + peer_.to_string() + ": " + ec.message());
            finish();
            return;
          }
          queued_bytes_ -= queue_.front().size();
          queue_.pop_front();
          flush();
        });
  }

  void notify() {
    if (on_change_) on_change_(*this);
  }

  void finish() {
    if (finished_) return;
    shutdown_now();
    notify();
  }

  tcp::socket socket_;
  asio::steady_timer timer_;
  ControlSession session_;
  Events on_change_;
  protocol::ControlFramer framer_;
  std::array<std::uint8_t, 4096> buffer_{};
  std::deque<std::vector<std::uint8_t>> queue_;
  std::size_t queued_bytes_ = 0;
  bool writing_ = false;
  bool finished_ = false;
  Endpoint peer_;
  std::optional<Error> transport_error_;
};

// ---------------------------------------------------------------------------------------

ControlServer::ControlServer(asio::io_context& io, Config config, Callbacks callbacks)
    : io_(io), acceptor_(io), accept_pause_(io), config_(std::move(config)), callbacks_(std::move(callbacks)) {}

ControlServer::~ControlServer() { stop(); }

Result<std::unique_ptr<ControlServer>> ControlServer::start(asio::io_context& io, Config config, Callbacks callbacks) {
  std::unique_ptr<ControlServer> s(new ControlServer(io, std::move(config), std::move(callbacks)));
  boost::system::error_code ec;
  const tcp::endpoint at(s->config_.listen.address, s->config_.listen.port);
  s->acceptor_.open(at.protocol(), ec);
  if (!ec) s->acceptor_.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) s->acceptor_.bind(at, ec);
  if (!ec) s->acceptor_.listen(16, ec);
  if (ec)
    return make_error(ec == asio::error::address_in_use ? ErrorCode::unavailable : ErrorCode::io_error,
                      "cannot listen for decoders on " + s->config_.listen.to_string() + ": " + ec.message());
  s->accept_next();
  return s;
}

Endpoint ControlServer::local_endpoint() const {
  boost::system::error_code ec;
  return from_asio(acceptor_.local_endpoint(ec));
}

void ControlServer::accept_next() {
  acceptor_.async_accept([this](const boost::system::error_code& ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
    if (ec) {
      if (callbacks_.on_refused)
        callbacks_.on_refused(local_endpoint(),
                              make_error(ErrorCode::unavailable, "cannot accept a decoder: " + ec.message()));
      accept_pause_.expires_after(kAcceptPause);
      accept_pause_.async_wait([this](const boost::system::error_code& e) {
        if (!e) accept_next();
      });
      return;
    }
    admit(std::move(socket));
    accept_next();
  });
}

void ControlServer::admit(tcp::socket socket) {
  boost::system::error_code ec;
  const Endpoint peer = from_asio(socket.remote_endpoint(ec));
  std::size_t handshaking = 0, from_peer = 0;
  for (const auto& c : connections_)
    if (c->session().state() == protocol::SessionState::handshaking) {
      ++handshaking;
      from_peer += c->peer().address == peer.address ? 1 : 0;
    }
  if (handshaking >= config_.max_handshaking || from_peer >= config_.max_handshaking_per_address) {
    socket.close(ec);
    if (callbacks_.on_refused)
      callbacks_.on_refused(peer, make_error(ErrorCode::unavailable, from_peer >= config_.max_handshaking_per_address
                                                                         ? "too many handshakes from this address"
                                                                         : "too many handshakes at once"));
    return;
  }
  auto session = ControlSession::encoder(config_.psk, config_.nonce, config_.params, config_.calibration,
                                         SessionClock::now(), config_.timeouts);
  session.set_stream_position(stream_position_);
  // State of this decoder as the callbacks saw it, so each event fires once.
  auto established = std::make_shared<bool>(false);
  auto reports_seen = std::make_shared<std::uint64_t>(0);
  auto conn = std::make_shared<ControlConnection>(
      std::move(socket), std::move(session), [this, established, reports_seen](ControlConnection& c) {
        auto& s = c.session();
        std::optional<Endpoint> media_to;
        if (s.peer_media_port()) media_to = Endpoint{c.peer().address, s.peer_media_port()};
        if (!*established && s.state() == protocol::SessionState::established) {
          *established = true;
          if (callbacks_.on_established) callbacks_.on_established(c.peer(), media_to);
        }
        if (s.take_key_frame_request() && callbacks_.on_key_frame_request) callbacks_.on_key_frame_request(c.peer());
        if (s.reports_received() != *reports_seen) {
          if (*reports_seen == 0 && *established && callbacks_.on_ready) callbacks_.on_ready(c.peer());
          *reports_seen = s.reports_received();
          if (callbacks_.on_report) callbacks_.on_report(c.peer(), *s.last_report());
        }
        if (c.finished()) {
          const Error why = c.transport_error() ? *c.transport_error()
                            : s.close_error()   ? *s.close_error()
                                                : make_error(ErrorCode::unavailable, "closed");
          if (callbacks_.on_closed) callbacks_.on_closed(c.peer(), *established ? media_to : std::nullopt, why);
          asio::post(io_, [this, ptr = &c] { forget(ptr); });
        }
      });
  connections_.push_back(conn);
  conn->start();
}

void ControlServer::forget(ControlConnection* c) {
  connections_.erase(
      std::remove_if(connections_.begin(), connections_.end(), [c](const auto& p) { return p.get() == c; }),
      connections_.end());
}

void ControlServer::set_stream_position(std::uint64_t next_extended) {
  stream_position_ = next_extended;
  for (auto& c : connections_) c->session().set_stream_position(next_extended);
}

void ControlServer::stop() {
  boost::system::error_code ec;
  acceptor_.close(ec);
  accept_pause_.cancel();
  for (auto& c : connections_) {
    c->session().close(protocol::ByeReason::shutting_down, "encoder shutting down");
    c->kick();
  }
}

// ---------------------------------------------------------------------------------------

std::shared_ptr<ControlClient> ControlClient::connect(asio::io_context& io, const Endpoint& server,
                                                      std::optional<protocol::Key> psk, std::uint16_t media_port,
                                                      protocol::ControlTimeouts timeouts, Callbacks callbacks) {
  std::shared_ptr<ControlClient> client(new ControlClient());
  client->callbacks_ = std::move(callbacks);
  auto socket = std::make_shared<tcp::socket>(io);
  std::weak_ptr<ControlClient> weak = client;
  socket->async_connect(tcp::endpoint(server.address, server.port), [weak, socket, server, psk, media_port,
                                                                     timeouts](const boost::system::error_code& ec) {
    auto self = weak.lock();
    if (!self) return;
    if (ec) {
      if (self->callbacks_.on_closed)
        self->callbacks_.on_closed(make_error(
            ErrorCode::unavailable, "cannot connect to the encoder at " + server.to_string() + ": " + ec.message()));
      return;
    }
    auto session =
        ControlSession::decoder(psk, protocol::random_session_nonce(), SessionClock::now(), timeouts, media_port);
    auto established = std::make_shared<bool>(false);
    auto closed = std::make_shared<bool>(false);
    auto positions_seen = std::make_shared<std::uint64_t>(0);
    self->connection_ = std::make_shared<ControlConnection>(
        std::move(*socket), std::move(session), [weak, established, closed, positions_seen](ControlConnection& c) {
          auto me = weak.lock();
          if (!me) return;
          auto& s = c.session();
          if (!*established && s.state() == protocol::SessionState::established) {
            *established = true;
            *positions_seen = s.positions_received();
            if (me->callbacks_.on_established)
              me->callbacks_.on_established(*s.params(), *s.calibration(), s.media_key());
          }
          if (*established && s.positions_received() != *positions_seen) {
            *positions_seen = s.positions_received();
            if (me->callbacks_.on_stream_position) me->callbacks_.on_stream_position(*s.stream_position());
          }
          if (c.finished() && !*closed) {
            *closed = true;
            const Error why = s.close_error()       ? *s.close_error()
                              : c.transport_error() ? *c.transport_error()
                                                    : make_error(ErrorCode::unavailable, "closed");
            if (me->callbacks_.on_closed) me->callbacks_.on_closed(why);
          }
        });
    self->connection_->start();
  });
  return client;
}

ControlClient::~ControlClient() {
  if (connection_) connection_->shutdown_now();
}

void ControlClient::request_key_frame() {
  if (!connection_) return;
  connection_->session().request_key_frame();
  connection_->kick();
}

void ControlClient::set_report(const protocol::ReceiverReport& report) {
  if (connection_) connection_->session().set_report(report);
}

void ControlClient::report_now() {
  if (!connection_) return;
  connection_->session().send_report_now(SessionClock::now());
  connection_->kick();
}

void ControlClient::close() {
  if (!connection_) return;
  connection_->session().close(protocol::ByeReason::normal, "decoder leaving");
  connection_->kick();
}

std::optional<protocol::SessionNonce> ControlClient::encoder_nonce() const {
  if (!connection_ || connection_->session().state() != protocol::SessionState::established) return std::nullopt;
  return connection_->session().encoder_nonce();
}

std::optional<std::uint64_t> ControlClient::stream_position() const {
  if (!connection_) return std::nullopt;
  return connection_->session().stream_position();
}

protocol::SessionState ControlClient::state() const {
  return connection_ ? connection_->session().state() : protocol::SessionState::handshaking;
}

}  // namespace mbasic::transport
