#pragma once
// The capture pipeline's control: decoders through the handshake, those ready, their key-frame
// requests and reports; unicast decoders added to the media sender and removed again.
#include <algorithm>
#include <chrono>
#include <optional>
#include <vector>

#include "mbasic/common/log.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::encoder {

class DecoderRoster {
 public:
  DecoderRoster(const Logger& logger, const std::optional<transport::Endpoint>& group, transport::MediaSender& sender,
                protocol::FrameEncoder& encoder)
      : logger_(logger), group_(group), sender_(sender), encoder_(encoder) {}

  // The control server's callbacks: the roster's bookkeeping, the encoder's key frames.
  transport::ControlServer::Callbacks callbacks();
  std::size_t connected() const { return established_.size(); }
  // Decoders whose first report said they can receive the stream (--wait-decoders counts these).
  std::size_t ready() const { return ready_.size(); }
  std::uint64_t key_requests() const { return key_requests_; }
  std::uint64_t reports() const { return reports_; }
  const protocol::ReceiverReport& last_report() const { return last_report_; }
  // Control connections that never became a decoder (a failed handshake, a cap, garbage).
  std::uint64_t refused_connections() const { return refused_; }

 private:
  // A connection that never became a session gets a warning, at most one line a second with
  // the count of the others: a flood or a port scan must not flood the log.
  void refused(const transport::Endpoint& peer, const Error& why);
  static constexpr auto kRefusedLogInterval = std::chrono::seconds(1);

  static void forget(std::vector<transport::Endpoint>& peers, const transport::Endpoint& peer) {
    peers.erase(std::remove(peers.begin(), peers.end(), peer), peers.end());
  }
  const Logger& logger_;
  const std::optional<transport::Endpoint>& group_;
  transport::MediaSender& sender_;
  protocol::FrameEncoder& encoder_;
  std::vector<transport::Endpoint> established_, ready_;
  std::uint64_t key_requests_ = 0, reports_ = 0, refused_ = 0, refused_unlogged_ = 0;
  std::chrono::steady_clock::time_point refused_logged_at_{};
  protocol::ReceiverReport last_report_{};
};

}  // namespace mbasic::encoder
