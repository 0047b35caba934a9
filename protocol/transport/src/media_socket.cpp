#include "mbasic/transport/media_socket.hpp"

#include <algorithm>
#include <memory>

#include <ifaddrs.h>
#include <net/if.h>
#include <netinet/in.h>

#include <boost/asio/ip/multicast.hpp>

namespace mbasic::transport {

namespace asio = boost::asio;
using asio::ip::udp;

namespace {
udp::endpoint to_asio(const Endpoint& e) { return udp::endpoint(e.address, e.port); }
Endpoint from_asio(const udp::endpoint& e) { return Endpoint{e.address(), e.port()}; }
}  // namespace

Result<MulticastInterface> find_multicast_interface(const std::string& name_or_address) {
  MulticastInterface out;
  if (name_or_address.empty()) return out;
  boost::system::error_code ec;
  const auto as_v4 = asio::ip::make_address_v4(name_or_address, ec);
  const bool by_address = !ec;
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return make_error(ErrorCode::io_error, "cannot list the network interfaces");
  const std::unique_ptr<ifaddrs, decltype(&freeifaddrs)> owner(list, &freeifaddrs);
  std::string name;
  if (by_address) {
    for (const ifaddrs* a = list; a; a = a->ifa_next)
      if (a->ifa_addr && a->ifa_addr->sa_family == AF_INET &&
          ntohl(reinterpret_cast<const sockaddr_in*>(a->ifa_addr)->sin_addr.s_addr) == as_v4.to_uint()) {
        name = a->ifa_name;
        break;
      }
    if (name.empty())
      return make_error(ErrorCode::not_found, "multicast interface: no interface has the address " + name_or_address);
    out.v4_address = as_v4;
  } else {
    name = name_or_address;
    bool v4_found = false;
    for (const ifaddrs* a = list; a && !v4_found; a = a->ifa_next)
      if (a->ifa_addr && a->ifa_addr->sa_family == AF_INET && name == a->ifa_name) {
        out.v4_address =
            asio::ip::address_v4(ntohl(reinterpret_cast<const sockaddr_in*>(a->ifa_addr)->sin_addr.s_addr));
        v4_found = true;
      }
  }
  out.v6_index = if_nametoindex(name.c_str());
  if (out.v6_index == 0)
    return make_error(ErrorCode::not_found, "multicast interface: no interface named '" + name + "'");
  return out;
}

Result<Endpoint> parse_multicast_group(const std::string& text) {
  auto e = parse_endpoint(text);
  if (!e) return e.error();
  if (!e->address.is_multicast())
    return make_error(ErrorCode::parse_error,
                      "multicast group '" + text + "': not a multicast address (IPv4 224.0.0.0/4, IPv6 ff00::/8)");
  return e;
}

Result<MediaSender> MediaSender::open(asio::io_context& io, const Endpoint& family_of, int hops,
                                      MulticastInterface interface) {
  boost::system::error_code ec;
  udp::socket s(io);
  s.open(family_of.address.is_v6() ? udp::v6() : udp::v4(), ec);
  if (ec) return make_error(ErrorCode::unavailable, "UDP socket: " + ec.message());
  s.set_option(asio::ip::multicast::hops(hops), ec);
  s.set_option(asio::ip::multicast::enable_loopback(true), ec);
  if (family_of.address.is_v6()) {
    if (interface.v6_index) s.set_option(asio::ip::multicast::outbound_interface(interface.v6_index), ec);
  } else if (!interface.v4_address.is_unspecified()) {
    s.set_option(asio::ip::multicast::outbound_interface(interface.v4_address), ec);
  }
  if (ec) return make_error(ErrorCode::unavailable, "multicast interface: " + ec.message());
  return MediaSender(std::move(s));
}

void MediaSender::add_destination(const Endpoint& to) {
  const auto e = to_asio(to);
  if (std::find(destinations_.begin(), destinations_.end(), e) == destinations_.end()) destinations_.push_back(e);
}

void MediaSender::remove_destination(const Endpoint& to) {
  const auto e = to_asio(to);
  destinations_.erase(std::remove(destinations_.begin(), destinations_.end(), e), destinations_.end());
}

std::vector<Endpoint> MediaSender::destinations() const {
  std::vector<Endpoint> out;
  for (const auto& d : destinations_) out.push_back({d.address(), d.port()});
  return out;
}

Endpoint MediaSender::local_endpoint() const {
  boost::system::error_code ec;
  const auto e = socket_.local_endpoint(ec);
  if (ec) return {};
  return {e.address(), e.port()};
}

Result<void> MediaSender::send(std::span<const std::uint8_t> datagram) {
  bool any_error = false;
  std::string last;
  for (const auto& d : destinations_) {
    boost::system::error_code ec;
    socket_.send_to(asio::buffer(datagram.data(), datagram.size()), d, 0, ec);
    if (ec) {
      ++send_errors_;
      any_error = true;
      last = ec.message();
    }
  }
  if (any_error) return make_error(ErrorCode::io_error, "UDP send: " + last);
  return {};
}

Result<std::unique_ptr<MediaReceiver>> MediaReceiver::open(asio::io_context& io, const Endpoint& at,
                                                           MulticastInterface interface) {
  boost::system::error_code ec;
  udp::socket s(io);
  const bool v6 = at.address.is_v6();
  s.open(v6 ? udp::v6() : udp::v4(), ec);
  if (ec) return make_error(ErrorCode::unavailable, "UDP socket: " + ec.message());
  udp::endpoint bind_to = to_asio(at);
  if (at.address.is_multicast()) {
    // Several decoders on one machine share the group's port; bound to the group address
    // (Linux), the socket gets only that group's datagrams, not every group joined on the port.
    s.set_option(asio::socket_base::reuse_address(true), ec);
  }
  s.bind(bind_to, ec);
  if (ec)
    return make_error(ec == asio::error::address_in_use ? ErrorCode::unavailable : ErrorCode::io_error,
                      "cannot receive on " + at.to_string() + ": " + ec.message());
  if (at.address.is_multicast()) {
    if (v6) s.set_option(asio::ip::multicast::join_group(at.address.to_v6(), interface.v6_index), ec);
    else s.set_option(asio::ip::multicast::join_group(at.address.to_v4(), interface.v4_address), ec);
    if (ec)
      return make_error(ErrorCode::unavailable, "cannot join multicast group " + at.to_string() + ": " + ec.message());
  }
  return std::unique_ptr<MediaReceiver>(new MediaReceiver(std::move(s)));
}

void MediaReceiver::start(Handler handler) {
  handler_ = std::move(handler);
  receive_next();
}

void MediaReceiver::receive_next() {
  socket_.async_receive_from(asio::buffer(buffer_), from_, [this](const boost::system::error_code& ec, std::size_t n) {
    if (ec == asio::error::operation_aborted || !socket_.is_open()) return;
    if (!ec) handler_(std::span<const std::uint8_t>(buffer_.data(), std::min<std::size_t>(n, 1201)), from_asio(from_));
    receive_next();
  });
}

void MediaReceiver::stop() {
  boost::system::error_code ec;
  socket_.close(ec);
}

Endpoint MediaReceiver::local_endpoint() const {
  boost::system::error_code ec;
  return from_asio(socket_.local_endpoint(ec));
}

}  // namespace mbasic::transport
