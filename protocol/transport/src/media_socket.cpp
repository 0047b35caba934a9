#include "mbasic/transport/media_socket.hpp"

#include <algorithm>

#include <boost/asio/ip/multicast.hpp>

namespace mbasic::transport {

namespace asio = boost::asio;
using asio::ip::udp;

namespace {
udp::endpoint to_asio(const Endpoint& e) { return udp::endpoint(e.address, e.port); }
Endpoint from_asio(const udp::endpoint& e) { return Endpoint{e.address(), e.port()}; }
}  // namespace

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
    s.set_option(asio::socket_base::reuse_address(true), ec);
    bind_to = udp::endpoint(v6 ? udp::v6() : udp::v4(), at.port);
  }
  s.bind(bind_to, ec);
  if (ec)
    return make_error(ec == asio::error::address_in_use ? ErrorCode::unavailable : ErrorCode::io_error,
                      "cannot receive on " + at.to_string() + ": " + ec.message());
  if (at.address.is_multicast()) {
    if (v6) s.set_option(asio::ip::multicast::join_group(at.address.to_v6(), interface.v6_index), ec);
    else s.set_option(asio::ip::multicast::join_group(at.address.to_v4(), interface.v4_address), ec);
    if (ec) return make_error(ErrorCode::unavailable, "cannot join multicast group " + at.to_string() + ": " + ec.message());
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
