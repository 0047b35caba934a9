#pragma once
// A viewer of a Janus streaming mountpoint (docs/running.md, "Many viewers through Janus"):
// Janus's HTTP API for the signalling (janus_api.cpp) and GStreamer's webrtcbin for the
// peer connection (janus_receiver.cpp); every data-channel message, one sealed datagram of
// the stream, handed to the caller on its io_context. The channel is opened unordered with no
// retransmits: a late datagram is worth nothing to the decoder.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include <boost/asio/io_context.hpp>
#include <nlohmann/json.hpp>

#include "mbasic/common/result.hpp"

namespace mbasic::transport {

struct JanusOptions {
  std::string url;  // Janus's HTTP API: http://HOST:PORT/janus (plain HTTP)
  std::uint64_t mountpoint = 1;
  std::string api_secret;    // relay/janus.sh's API_SECRET (empty: none)
  std::string pin;           // the mountpoint's PIN (empty: none)
  bool resubscribe = false;  // a lost subscription (Janus restarted, the path gone) is watched again, every 2 s
};

// The API_SECRET and PIN of relay/janus.sh's secrets.env (NAME=value lines).
Result<JanusOptions> read_janus_secrets(const std::string& path, JanusOptions base);

// Janus's HTTP API, blocking (one call at a time; the receiver's signalling thread owns it).
class JanusApi {
 public:
  static Result<JanusApi> parse(const JanusOptions& o);
  // POST to the session (and handle) path; the answer's JSON. A Janus "error" is an error.
  Result<nlohmann::json> post(const std::string& path, nlohmann::json body) const;
  // A long poll of the session's events: one event, or a keep-alive after 30 s.
  Result<nlohmann::json> poll(const std::string& session_path) const;

 private:
  std::string host_, port_, base_, secret_;
  Result<nlohmann::json> request(const std::string& method, const std::string& target, const std::string& body) const;
};

class JanusReceiver {
 public:
  using Handler = std::function<void(std::span<const std::uint8_t> datagram)>;
  using FailureHandler = std::function<void(const Error& why)>;
  using NoticeHandler = std::function<void(const std::string& what)>;  // with resubscribe: lost, watching again
  // Subscribes (create, attach, watch, answer, start; returns once the data channel is open)
  // and delivers messages until stop();
  // a failure later (Janus gone, the peer connection failed) comes to on_failure, or with
  // resubscribe to on_notice while it watches again. The handlers run on io.
  static Result<std::unique_ptr<JanusReceiver>> start(boost::asio::io_context& io, const JanusOptions& o,
                                                      Handler on_datagram, FailureHandler on_failure,
                                                      NoticeHandler on_notice = {});
  ~JanusReceiver();
  void stop();

  struct Impl;

 private:
  explicit JanusReceiver(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mbasic::transport
