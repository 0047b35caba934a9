#pragma once
// UDP for the parameter stream, on Boost.Asio: a sender to one or more unicast destinations
// or a multicast group (IPv4 or IPv6), and a receiver bound to a port or joined to a group.
// It moves datagrams only; sealing and decoding are protocol/'s.

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "mbasic/common/result.hpp"
#include "mbasic/transport/address.hpp"

namespace mbasic::transport {

// Which interface multicast goes out of and is joined on: for IPv4 an interface address
// (0.0.0.0: the kernel's choice), for IPv6 an interface index (0: the kernel's choice).
struct MulticastInterface {
  boost::asio::ip::address_v4 v4_address = boost::asio::ip::address_v4::any();
  unsigned v6_index = 0;
};

// The interface of --multicast-interface: an interface name ("eth0", "lo") or one of its
// IPv4 addresses; both families' fields are filled from the machine's interface list.
// Empty text: the kernel's choice. An unknown name or an address no interface has is an
// ErrorCode::not_found error.
Result<MulticastInterface> find_multicast_interface(const std::string& name_or_address);

// A multicast group and port for --multicast: "239.255.0.1:5004", "[ff15::1]:5004".
Result<Endpoint> parse_multicast_group(const std::string& text);

class MediaSender {
 public:
  // Opens a socket for the address family of `family_of`; multicast_hops applies to groups.
  static Result<MediaSender> open(boost::asio::io_context& io, const Endpoint& family_of, int multicast_hops = 1,
                                  MulticastInterface interface = {});
  void add_destination(const Endpoint& to);
  void remove_destination(const Endpoint& to);
  std::size_t destination_count() const noexcept { return destinations_.size(); }
  std::vector<Endpoint> destinations() const;
  // The address the datagrams leave from (its port is the kernel's choice after a send).
  Endpoint local_endpoint() const;
  // Sends one datagram to every destination; counts what the kernel refused.
  Result<void> send(std::span<const std::uint8_t> datagram);
  std::uint64_t send_errors() const noexcept { return send_errors_; }

 private:
  explicit MediaSender(boost::asio::ip::udp::socket s) : socket_(std::move(s)) {}
  boost::asio::ip::udp::socket socket_;
  std::vector<boost::asio::ip::udp::endpoint> destinations_;
  std::uint64_t send_errors_ = 0;
};

class MediaReceiver {
 public:
  using Handler = std::function<void(std::span<const std::uint8_t> datagram, const Endpoint& from)>;
  // Binds to `at`: a unicast address (or 0.0.0.0 / ::) and port, or a multicast group and
  // port (bound to the group address, so only that group's datagrams arrive, and joined on
  // `interface`). A port in use is a clear error.
  static Result<std::unique_ptr<MediaReceiver>> open(boost::asio::io_context& io, const Endpoint& at,
                                                     MulticastInterface interface = {});
  // Delivers datagrams to handler until stop(). A datagram over the 1200-byte limit is
  // handed on as its first 1201 bytes, enough for the RTP parser to refuse it by size.
  void start(Handler handler);
  void stop();
  Endpoint local_endpoint() const;

 private:
  explicit MediaReceiver(boost::asio::ip::udp::socket s) : socket_(std::move(s)) {}
  void receive_next();
  boost::asio::ip::udp::socket socket_;
  boost::asio::ip::udp::endpoint from_;
  std::array<std::uint8_t, 2048> buffer_{};
  Handler handler_;
};

}  // namespace mbasic::transport
