#pragma once
// A loopback port that was free a moment ago (bound to port 0, read back, released): good
// enough on 127.0.0.1 for tests and the harness, where nothing else races for it.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>

namespace mbasic::testing {

inline std::uint16_t free_loopback_port(int socket_type) {
  const int fd = ::socket(AF_INET, socket_type, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof a;
  std::uint16_t port = 0;
  if (fd >= 0 && ::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0)
    port = ntohs(a.sin_port);
  if (fd >= 0) ::close(fd);
  return port;
}
inline std::uint16_t free_udp_port() { return free_loopback_port(SOCK_DGRAM); }
inline std::uint16_t free_tcp_port() { return free_loopback_port(SOCK_STREAM); }

}  // namespace mbasic::testing
