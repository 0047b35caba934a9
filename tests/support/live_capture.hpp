#pragma once
// Test support: a tshark capture known to be taking packets before the test sends any.
// dumpcap says "Capturing on" a moment before its filter takes packets (a fixed wait after
// that line was a guess, and a guess a loaded machine can beat), so the capture also takes a
// probe port, and the test sends probe datagrams there until tshark prints one. A probe is
// one zero byte: not RTP, which a dissector or a replay skips as another protocol on the wire.
// tshark prints each packet's UDP destination port only (-T fields): a summary line's text
// depends on the dissector a port is registered to (34962 reads as PROFINET, with no "Len=1").
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <sstream>
#include <string>
#include <thread>

#include "free_port.hpp"
#include "process.hpp"

namespace mbasic::testing {

class LiveCapture {
 public:
  // tshark on `interface` writing `file`, taking what `filter` (a capture filter) takes and
  // the probe port; -P -l prints a line per packet (its UDP destination port, or an empty
  // line), the sign that it takes them. link_type:
  // tshark's -y (LINUX_SLL2 on "any", whose default is v1 here); empty: the interface's.
  LiveCapture(const std::string& interface, const std::string& filter, const std::string& file,
              const std::string& link_type = {})
      : probe_port_(free_udp_port()),
        tshark_(std::make_unique<Process>("tshark", arguments(interface, filter, file, link_type))) {}

  // Sends probes until tshark shows it took one (true), or `timeout` passed (false).
  // A loaded machine (the sanitizer pass beside it) can take tens of seconds to start tshark.
  bool wait_until_live(std::chrono::milliseconds timeout = std::chrono::seconds(60)) { return probe_taken(timeout); }
  // The same after the test's packets: a probe taken after them means dumpcap has them
  // all (the kernel hands a capture its packets in order), so stop() loses none.
  bool sync(std::chrono::milliseconds timeout = std::chrono::seconds(60)) { return probe_taken(timeout); }
  // Ends the capture (SIGINT: dumpcap writes what it holds and closes the file).
  ProcessOutcome stop() {
    tshark_->signal(SIGINT);
    return tshark_->wait();
  }
  std::string log() const { return tshark_->err_so_far() + "\nprinted:\n" + tshark_->out_so_far(); }
  std::uint16_t probe_port() const noexcept { return probe_port_; }

 private:
  std::vector<std::string> arguments(const std::string& interface, const std::string& filter, const std::string& file,
                                     const std::string& link_type) const {
    std::vector<std::string> a = {"-i", interface, "-f", "(" + filter + ") or udp port " + std::to_string(probe_port_),
                                  "-w", file,      "-P", "-l",
                                  "-T", "fields",  "-e", "udp.dstport"};
    if (!link_type.empty()) a.insert(a.end(), {"-y", link_type});
    return a;
  }
  // A probe taken since the call: one more line holding just the probe port than before it.
  bool probe_taken(std::chrono::milliseconds timeout) {
    const std::size_t before = probes_printed();
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) return false;
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(probe_port_);
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    const std::uint8_t probe = 0;
    bool taken = false;
    for (const auto end = std::chrono::steady_clock::now() + timeout;
         !taken && std::chrono::steady_clock::now() < end;) {
      (void)::sendto(fd, &probe, 1, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      taken = probes_printed() > before;
    }
    ::close(fd);
    return taken;
  }
  std::size_t probes_printed() const {
    std::istringstream out(tshark_->out_so_far());
    const std::string port = std::to_string(probe_port_);
    std::size_t n = 0;
    for (std::string line; std::getline(out, line);) n += line == port;
    return n;
  }
  std::uint16_t probe_port_;
  std::unique_ptr<Process> tshark_;
};

}  // namespace mbasic::testing
