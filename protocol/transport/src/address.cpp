#include "mbasic/transport/address.hpp"

#include <charconv>

namespace mbasic::transport {

std::string Endpoint::to_string() const {
  return address.is_v6() ? "[" + address.to_string() + "]:" + std::to_string(port)
                         : address.to_string() + ":" + std::to_string(port);
}

Result<Endpoint> parse_endpoint(const std::string& text, bool allow_any_port) {
  std::string host, port;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':')
      return make_error(ErrorCode::parse_error, "address '" + text + "': expected [IPV6]:PORT");
    host = text.substr(1, close - 1);
    port = text.substr(close + 2);
  } else {
    const auto colon = text.rfind(':');
    if (colon == std::string::npos || text.find(':') != colon)
      return make_error(ErrorCode::parse_error, "address '" + text + "': expected HOST:PORT (IPv6 in brackets)");
    host = text.substr(0, colon);
    port = text.substr(colon + 1);
  }
  unsigned value = 0;
  const auto [ptr, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (ec != std::errc{} || ptr != port.data() + port.size() || (value == 0 && !allow_any_port) || value > 65535)
    return make_error(ErrorCode::parse_error, "address '" + text + "': port must be 1..65535");
  boost::system::error_code err;
  const auto addr = boost::asio::ip::make_address(host, err);
  if (err)
    return make_error(ErrorCode::parse_error, "address '" + text + "': '" + host + "' is not a numeric IP address");
  return Endpoint{addr, static_cast<std::uint16_t>(value)};
}

Result<void> check_security_policy(const Endpoint& peer, bool have_key, bool insecure_allowed) {
  if (have_key || insecure_allowed || peer.address.is_loopback()) return {};
  return make_error(ErrorCode::auth_failed,
                    "refusing to use " + peer.to_string() +
                        " without a key: give --key FILE, or --insecure to send in clear on purpose");
}

Result<std::optional<protocol::Key>> load_session_key(const std::string& key_file, const Endpoint& peer,
                                                      bool insecure_allowed) {
  std::optional<protocol::Key> key;
  if (!key_file.empty()) {
    auto k = protocol::load_key_file(key_file);
    if (!k) return k.error();
    key = *k;
  }
  if (auto ok = check_security_policy(peer, key.has_value(), insecure_allowed); !ok) return ok.error();
  return key;
}

}  // namespace mbasic::transport
