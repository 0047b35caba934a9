#pragma once
// The TCP control channel on Boost.Asio: the encoder's server (many decoders at once) and
// the decoder's client. Each connection runs a protocol::ControlSession (the pure state
// machine) and only moves bytes and ticks its clock.

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "mbasic/protocol/control_session.hpp"
#include "mbasic/transport/address.hpp"

namespace mbasic::transport {

class ControlConnection;

class ControlServer {
 public:
  struct Config {
    Endpoint listen;
    std::optional<protocol::Key> psk;
    protocol::SessionNonce nonce{};  // the encoder's session nonce (media key input)
    protocol::SessionParams params;
    protocol::Calibration calibration;
    protocol::ControlTimeouts timeouts;
    // Connections still in their handshake (not yet authenticated): at most this many at once,
    // and this many from one address; more are closed as they are accepted. A flood, a
    // port scan or slow peers cannot take the daemon's descriptors or its decoders' place;
    // established decoders are not counted.
    std::size_t max_handshaking = 64, max_handshaking_per_address = 8;
  };
  struct Callbacks {
    // A decoder finished the handshake; media_to is its unicast destination, if it has one.
    std::function<void(const Endpoint& peer, std::optional<Endpoint> media_to)> on_established;
    std::function<void(const Endpoint& peer, std::optional<Endpoint> media_to, const Error& why)> on_closed;
    std::function<void(const Endpoint& peer)> on_key_frame_request;
    std::function<void(const Endpoint& peer, const protocol::ReceiverReport&)> on_report;
    // An established decoder's first report (before on_report): it can receive the stream
    // (its socket open, its multicast group joined).
    std::function<void(const Endpoint& peer)> on_ready;
    // A connection closed as it was accepted (over a handshake cap), or accept itself failed
    // (out of descriptors: accepting pauses a moment instead of spinning).
    std::function<void(const Endpoint& peer, const Error& why)> on_refused;
  };

  // Listens at once; a port in use is a clear error.
  static Result<std::unique_ptr<ControlServer>> start(boost::asio::io_context& io, Config config, Callbacks callbacks);
  ~ControlServer();
  Endpoint local_endpoint() const;
  // The extended sequence number of the stream's next datagram, told to every decoder at its
  // handshake and in answer to its reports (call it after each datagram sent).
  void set_stream_position(std::uint64_t next_extended);
  // Says bye to every decoder and stops accepting.
  void stop();

 private:
  ControlServer(boost::asio::io_context& io, Config config, Callbacks callbacks);
  void accept_next();
  void admit(boost::asio::ip::tcp::socket socket);
  friend class ControlConnection;
  void forget(ControlConnection* c);
  boost::asio::io_context& io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer accept_pause_;
  Config config_;
  Callbacks callbacks_;
  std::vector<std::shared_ptr<ControlConnection>> connections_;
  std::uint64_t stream_position_ = 0;
};

class ControlClient {
 public:
  struct Callbacks {
    std::function<void(const protocol::SessionParams&, const protocol::Calibration&,
                       std::optional<protocol::Key> media_key)>
        on_established;
    std::function<void(const Error& why)> on_closed;
    // A StreamPosition after the handshake (the one that came with it: stream_position()).
    std::function<void(std::uint64_t next_extended)> on_stream_position;
  };
  // Connects and handshakes in the background; the outcome arrives through callbacks.
  static std::shared_ptr<ControlClient> connect(boost::asio::io_context& io, const Endpoint& server,
                                                std::optional<protocol::Key> psk, std::uint16_t media_port,
                                                protocol::ControlTimeouts timeouts, Callbacks callbacks);
  ~ControlClient();
  void request_key_frame();
  void set_report(const protocol::ReceiverReport& report);
  // Sends the report at once; call it once the stream can be received (the encoder's
  // on_ready, which an encoder waiting for decoders waits for).
  void report_now();
  void close();
  protocol::SessionState state() const;
  // The encoder's session nonce, once established (public: it crossed the wire in Hello).
  std::optional<protocol::SessionNonce> encoder_nonce() const;
  // The encoder's last stream position (its next extended sequence number), once told.
  std::optional<std::uint64_t> stream_position() const;

 private:
  ControlClient() = default;
  std::shared_ptr<ControlConnection> connection_;
  Callbacks callbacks_;
};

}  // namespace mbasic::transport
