#pragma once
// The capture pipeline's network set-up: where decoders connect, the key, the multicast group,
// the relays the stream also goes to (--send-to); and the session every decoder is told of.
#include <optional>
#include <vector>

#include "mbasic/encoder/command_line.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::encoder {

struct NetworkSetup {
  transport::Endpoint listen;
  std::optional<protocol::Key> psk;
  std::optional<transport::Endpoint> group;
  transport::MulticastInterface group_interface;
  std::vector<transport::Endpoint> send_to;  // --send-to
};

// Errors carry the exit code (daemon.hpp's table) in `code`.
Result<NetworkSetup> network_setup(const EncoderOptions& o, int& code);

// The session every decoder is told of: a fresh SSRC and nonce, the codec's settings, the
// multicast group if any, the calibration.
transport::ControlServer::Config session_config(const EncoderOptions& o, const NetworkSetup& net,
                                                const protocol::Calibration& calibration);

}  // namespace mbasic::encoder
