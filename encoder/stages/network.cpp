#include "network.hpp"

#include <cmath>

namespace mbasic::encoder {

Result<NetworkSetup> network_setup(const EncoderOptions& o, int& code) {
  NetworkSetup n;
  auto listen = transport::parse_endpoint(o.control, true);
  if (!listen) return code = 2, listen.error();
  n.listen = *listen;
  // Listening on a non-loopback address without a key exposes the stream: refused unless
  // --insecure (docs/protocol.md).
  auto key = transport::load_session_key(o.key_file, n.listen, o.insecure);
  if (!key) return code = 10, key.error();
  n.psk = *key;
  if (!o.multicast.empty()) {
    auto g = transport::parse_multicast_group(o.multicast);
    if (!g) return code = 2, g.error();
    // A group reaches everyone on the LAN who joins it: the same rule as a LAN address.
    if (auto ok = transport::check_security_policy(*g, n.psk.has_value(), o.insecure); !ok)
      return code = 10, ok.error();
    auto i = transport::find_multicast_interface(o.multicast_interface);
    if (!i) return code = 9, i.error();
    n.group = *g;
    n.group_interface = *i;
  } else if (!o.multicast_interface.empty()) {
    return code = 2, make_error(ErrorCode::invalid_argument, "--multicast-interface needs --multicast");
  }
  for (const auto& to : o.send_to) {
    auto e = transport::parse_endpoint(to);
    if (!e) return code = 2, make_error(e.error().code, "--send-to: " + e.error().message);
    if (e->port == 0) return code = 2, make_error(ErrorCode::invalid_argument, "--send-to " + to + ": needs a port");
    // One socket sends everything: of --multicast's family, or --control's.
    if (e->address.is_v4() != n.group.value_or(n.listen).address.is_v4())
      return code = 2,
             make_error(ErrorCode::invalid_argument,
                        "--send-to " + to +
                            ": another address family than the stream's socket (--control's, or --multicast's)");
    // A relay passes the stream on to anyone: the same rule as a LAN address.
    if (auto ok = transport::check_security_policy(*e, n.psk.has_value(), o.insecure); !ok)
      return code = 10, ok.error();
    n.send_to.push_back(*e);
  }
  return n;
}

transport::ControlServer::Config session_config(const EncoderOptions& o, const NetworkSetup& net,
                                                const protocol::Calibration& calibration) {
  transport::ControlServer::Config cfg;
  cfg.listen = net.listen;
  cfg.psk = net.psk;
  cfg.nonce = protocol::random_session_nonce();
  cfg.params.ssrc = protocol::random_u32();
  cfg.params.quant_step_64 = static_cast<std::uint16_t>(std::lround(o.quant_step * 64));
  cfg.params.key_interval_ms = static_cast<std::uint32_t>(std::lround(o.key_interval_s * 1000));
  cfg.params.secure = net.psk.has_value();
  cfg.params.profile = o.profile;
  cfg.params.tag_bytes = static_cast<std::uint8_t>(o.tag_bits / 8);
  cfg.calibration = calibration;
  if (net.group) {
    cfg.params.multicast_group = net.group->address.to_string();
    cfg.params.media_port = net.group->port;
  }
  return cfg;
}

}  // namespace mbasic::encoder
