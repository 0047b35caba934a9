#pragma once
// Addresses from flags and config: "HOST:PORT", "[IPV6]:PORT", resolved to numeric
// endpoints (no DNS: the daemons run on a LAN and must not hang on a resolver).

#include <cstdint>
#include <optional>
#include <string>

#include <boost/asio/ip/address.hpp>

#include "mbasic/common/result.hpp"
#include "mbasic/protocol/secure.hpp"

namespace mbasic::transport {

struct Endpoint {
  boost::asio::ip::address address;
  std::uint16_t port = 0;
  std::string to_string() const;
  bool operator==(const Endpoint&) const = default;
};

// Numeric IPv4 or IPv6 address and a port in 1..65535 (0 too with allow_any_port: "any free
// port", for listening).
Result<Endpoint> parse_endpoint(const std::string& text, bool allow_any_port = false);

// Without a key, only loopback peers are allowed unless the user said --insecure: a stream
// in clear on a LAN is a choice to make explicitly.
Result<void> check_security_policy(const Endpoint& peer, bool have_key, bool insecure_allowed);

// A daemon's --key FILE (empty: none), then the policy above for `peer`: the key, or the error
// of either (the daemons exit 10 on both).
Result<std::optional<protocol::Key>> load_session_key(const std::string& key_file, const Endpoint& peer,
                                                      bool insecure_allowed);

}  // namespace mbasic::transport
