// mbasic-bench reliability, the control channel under attack: while an encoder streams to
// one good decoder, peers on 127.0.0.1 send garbage, reset an authenticated session, hold
// connections open silent or a byte a second, and open a thousand connections a second.
// Each attack is a row (the encoder closed what it must, in time); a last row says the good
// decoder got every frame, and the encoder's descriptors and memory did not grow.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <csignal>
#include <random>
#include <string>
#include <vector>

#include "mbasic/protocol/control.hpp"
#include "mbasic/protocol/control_session.hpp"
#include "reliability_run.hpp"

namespace mbasic::bench::reliability {
namespace {

// The encoder's handshake deadline (protocol::ControlTimeouts), and the slack a close gets.
constexpr double kHandshakeMs = 5000, kCloseSlackMs = 1500;

// A TCP connection to 127.0.0.1:port; -1 when it could not be made.
int connect_to(std::uint16_t port, bool nonblocking = false) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | (nonblocking ? SOCK_NONBLOCK : 0), 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0 && !(nonblocking && errno == EINPROGRESS)) {
    ::close(fd);
    return -1;
  }
  return fd;
}

void send_all(int fd, const std::vector<std::uint8_t>& bytes) {
  for (std::size_t at = 0; at < bytes.size();) {
    const ssize_t n = ::send(fd, bytes.data() + at, bytes.size() - at, MSG_NOSIGNAL);
    if (n <= 0) return;
    at += static_cast<std::size_t>(n);
  }
}

// Reads what the peer sends until it closes: true when it did within `ms`. `got` collects it.
bool closed_within(int fd, double ms, std::vector<std::uint8_t>* got = nullptr) {
  const std::int64_t deadline = now_us() + static_cast<std::int64_t>(ms * 1000);
  std::uint8_t buf[4096];
  while (now_us() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) return true;
    if (got) got->insert(got->end(), buf, buf + n);
  }
  return false;
}

// Closes with a TCP reset (SO_LINGER 0) instead of a FIN.
void reset(int fd) {
  const linger l{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  ::close(fd);
}

// Garbage: twenty connections send 4 KiB of random bytes each; the encoder closes each at its
// first bad frame header.
Row garbage(std::uint16_t port) {
  Row row{"control_garbage", "20 connections of 4 KiB random bytes", nullptr, false};
  std::mt19937 rng(7);
  int closed = 0;
  for (int k = 0; k < 20; ++k) {
    const int fd = connect_to(port);
    if (fd < 0) continue;
    std::vector<std::uint8_t> junk(4096);
    for (auto& b : junk) b = static_cast<std::uint8_t>(rng());
    junk[0] = 0xee;  // no message type
    send_all(fd, junk);
    closed += closed_within(fd, 2000) ? 1 : 0;
    ::close(fd);
  }
  row.result = {{"closed_by_encoder", closed}, {"of", 20}};
  row.pass = closed == 20;
  return row;
}

// A reset mid-stream: a peer with the key finishes the handshake (a real decoder's session,
// its unicast copy added), then resets the connection. The encoder drops it and says so.
Row reset_mid_stream(const Run& run, const testing::Process& encoder) {
  Row row{"control_reset_mid_stream", "an authenticated session reset (RST) after its handshake", nullptr, false};
  const auto key = protocol::load_key_file(run.key_file());
  const int fd = connect_to(run.port());
  if (!key || fd < 0) {
    row.result = {{"error", "no key or no connection"}};
    return row;
  }
  auto session = protocol::ControlSession::decoder(*key, protocol::random_session_nonce(),
                                                   protocol::SessionClock::now(), {}, testing::free_udp_port());
  protocol::ControlFramer framer;
  const std::int64_t deadline = now_us() + 5000000;
  while (session.state() == protocol::SessionState::handshaking && now_us() < deadline) {
    for (const auto& m : session.take_outgoing()) send_all(fd, protocol::serialize(m));
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    std::uint8_t buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    framer.feed(std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n)));
    for (auto m = framer.next(); m && m->has_value(); m = framer.next())
      (void)session.on_message(**m, protocol::SessionClock::now());
  }
  const bool established = session.state() == protocol::SessionState::established;
  for (const auto& m : session.take_outgoing()) send_all(fd, protocol::serialize(m));  // its first report: ready
  sleep_ms(500);
  reset(fd);
  sleep_ms(500);
  const std::string log = encoder.err_so_far();
  const bool said = log.find("lost: Connection reset by peer") != std::string::npos ||
                    log.find("lost: End of file") != std::string::npos;
  row.result = {{"established", established}, {"encoder_logged_it", said}};
  row.pass = established && said;
  return row;
}

// Silent peers and slow ones (a Hello a byte a second) are closed at the handshake deadline.
std::vector<Row> slow_peers(std::uint16_t port) {
  constexpr int kEach = 4;
  std::vector<int> silent, loris;
  for (int k = 0; k < kEach; ++k) silent.push_back(connect_to(port)), loris.push_back(connect_to(port));
  const auto hello = protocol::serialize(protocol::ControlMessage{protocol::Hello{}});
  const std::int64_t start = now_us();
  std::vector<double> silent_closed(kEach, -1), loris_closed(kEach, -1);
  std::size_t sent_bytes = 0;
  std::int64_t next_byte = start;
  while (now_us() - start < static_cast<std::int64_t>((kHandshakeMs + kCloseSlackMs) * 1000)) {
    if (now_us() >= next_byte) {  // one byte a second to each slow peer still open
      for (int k = 0; k < kEach; ++k)
        if (loris_closed[k] < 0 && loris[k] >= 0) ::send(loris[k], &hello[sent_bytes % hello.size()], 1, MSG_NOSIGNAL);
      ++sent_bytes;
      next_byte += 1000000;
    }
    for (auto* set : {&silent, &loris}) {
      auto& closed = set == &silent ? silent_closed : loris_closed;
      for (int k = 0; k < kEach; ++k) {
        if (closed[k] >= 0 || (*set)[k] < 0) continue;
        pollfd p{(*set)[k], POLLIN, 0};
        std::uint8_t buf[4096];
        if (::poll(&p, 1, 0) > 0 && ::recv((*set)[k], buf, sizeof buf, MSG_DONTWAIT) == 0)
          closed[k] = (now_us() - start) / 1000.0;
      }
    }
    sleep_ms(20);
  }
  for (int fd : silent) ::close(fd);
  for (int fd : loris) ::close(fd);
  auto row_of = [&](const std::string& name, const std::string& injected, const std::vector<double>& closed) {
    Row row{name, injected, nullptr, false};
    const bool all = std::all_of(closed.begin(), closed.end(),
                                 [](double ms) { return ms >= 0 && ms <= kHandshakeMs + kCloseSlackMs; });
    row.result = {{"closed_after_ms", closed}, {"handshake_deadline_ms", kHandshakeMs}};
    row.pass = all;
    return row;
  };
  return {row_of("control_half_open", std::to_string(kEach) + " connections that send nothing", silent_closed),
          row_of("control_slow_loris", std::to_string(kEach) + " connections sending a Hello a byte a second",
                 loris_closed)};
}

// A flood: a thousand connection attempts a second for `seconds` from 127.0.0.1, each held
// open to the end. The encoder keeps at most its handshake caps open and closes the rest.
Row flood(std::uint16_t port, double seconds, const testing::Process& encoder) {
  Row row{"control_flood",
          "1000 connection attempts a second for " + std::to_string(static_cast<int>(seconds)) + " s, held open",
          nullptr, false};
  // Each attempt holds a descriptor here: the soft limit raised to the hard one (a shell's
  // default of 1024 would end the flood early), and the attempts capped below it.
  rlimit lim{};
  ::getrlimit(RLIMIT_NOFILE, &lim);
  lim.rlim_cur = lim.rlim_max;
  ::setrlimit(RLIMIT_NOFILE, &lim);
  const std::size_t most = lim.rlim_cur > 200 ? static_cast<std::size_t>(lim.rlim_cur - 100) : 100;
  std::vector<int> fds;
  const std::int64_t start = now_us();
  long peak_fds = 0;
  for (int k = 0; now_us() - start < static_cast<std::int64_t>(seconds * 1e6) && fds.size() < most; ++k) {
    if (const int fd = connect_to(port, true); fd >= 0) fds.push_back(fd);
    if (k % 100 == 0) peak_fds = std::max(peak_fds, footprint(encoder.pid()).fds);
    const std::int64_t due = start + (k + 1) * 1000;
    if (now_us() < due) sleep_ms((due - now_us()) / 1000.0);
  }
  const std::size_t attempted = fds.size();
  for (int fd : fds) ::close(fd);
  row.result = {{"attempted", attempted}, {"encoder_fds_peak", peak_fds}};
  // The handshake caps (64 at once, 8 from one address) bound the descriptors it holds.
  row.pass = attempted >= std::min(most, static_cast<std::size_t>(900 * seconds)) && peak_fds > 0 && peak_fds < 200;
  return row;
}

}  // namespace

std::vector<Row> control_channel_rows(bool long_run) {
  Run run("control_channel");
  const double flood_s = long_run ? 30 : 3;
  auto* enc = run.encoder("enc", static_cast<int>(30 * (22 + flood_s)), {"--wait-decoders", "1"});
  Row stream{"control_stream_unaffected", "all of the attacks above, while the encoder streams to a good decoder",
             nullptr, false};
  if (!enc->wait_for_err("control on ", std::chrono::seconds(60))) {
    stream.result = {{"error", "the encoder did not listen"}};
    return {stream};
  }
  auto* dec = run.decoder("good");
  dec->wait_for_err("established", std::chrono::seconds(60));
  sleep_ms(1000);
  const Footprint before = footprint(enc->pid());
  std::vector<Row> rows;
  rows.push_back(garbage(run.port()));
  rows.push_back(reset_mid_stream(run, *enc));
  for (auto& r : slow_peers(run.port())) rows.push_back(std::move(r));
  rows.push_back(flood(run.port(), flood_s, *enc));
  sleep_ms(kHandshakeMs + kCloseSlackMs);  // what the flood left in its handshake is closed by now
  const Footprint after = footprint(enc->pid());
  const auto re = enc->wait();
  const auto rd = dec->wait();
  const auto es = summary_in(re.err), ds = summary_in(rd.err);
  const std::size_t refusal_lines = count(re.err, "refused");
  stream.result = {{"encoder_fds", {{"before", before.fds}, {"after", after.fds}}},
                   {"encoder_rss_kb", {{"before", before.rss_kb}, {"after", after.rss_kb}}},
                   {"encoder_sent", es.is_object() ? es["sent"] : nlohmann::json(nullptr)},
                   {"good_decoder", ds},
                   {"refused_connections", es.is_object() ? es["control_refused"] : nlohmann::json(nullptr)},
                   {"refusal_log_lines", refusal_lines}};
  const double run_s = 22 + flood_s + 10;
  stream.pass = re.exit_code == 0 && rd.exit_code == 0 && es.is_object() && ds.is_object() &&
                ds["decoded"] == es["sent"] && ds["lost"] == 0 && after.fds <= before.fds &&
                after.rss_kb - before.rss_kb < 2048 && refusal_lines >= 1 &&
                static_cast<double>(refusal_lines) <= run_s;
  rows.push_back(std::move(stream));
  return rows;
}

}  // namespace mbasic::bench::reliability
