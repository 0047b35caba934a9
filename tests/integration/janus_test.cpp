// Many viewers through Janus: Debian's Janus started by relay/janus.sh, the encoder feeding its
// mountpoint (--send-to), viewers subscribing over WebRTC data channels: mbasic-decoder --janus
// (GStreamer's webrtcbin), and relay/janus_bridge.py (aiortc) handing the datagrams to
// mbasic-decoder --in-band. Janus offers
// no loopback candidates, so the outer test runs the inner one in a private network namespace
// with a veth pair (10.77.0.1/24). What must hold: every viewer with the key decodes exactly
// (state hashes against the encoder's), a late joiner starts at a key frame within a key
// interval, a viewer with the wrong key sees nothing, datagrams forged at the ingest port are
// refused by every viewer and change nothing; a native viewer with --reconnect watches again
// after Janus restarts; headless Chromium on the browser viewer's page (decoder/web) decodes
// exactly too, textured from the carousel, and a page with the wrong key sees nothing.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "browser_viewer.hpp"
#include "free_port.hpp"
#include "process.hpp"
#include "stream_lines.hpp"

namespace {

namespace fs = std::filesystem;
using mbasic::testing::agreement;
using mbasic::testing::Agreement;
using mbasic::testing::json_lines;
using mbasic::testing::Process;
using mbasic::testing::ProcessOutcome;
using mbasic::testing::summary_of;
const auto write_key = mbasic::testing::write_key_file;
using mbasic::testing::wait_for_file_text;
const auto slurp = [](const std::string& p) { return mbasic::testing::slurp_file(p); };

const std::string kBin = MBASIC_BIN_DIR;
const std::string kRelay = MBASIC_RELAY_DIR;
const std::string kWeb = MBASIC_WEB_DIR;  // the browser viewer's page, built
constexpr int kApiPort = 8188, kIngestPort = 5104;
constexpr int kFrames = 240;  // eight seconds at 30 fps, a key frame (and a description) each second

std::string scratch(const std::string& name) { return (mbasic::testing::scratch_dir() / name).string(); }

// One viewer: the bridge subscribed to the mountpoint, the decoder behind it.
struct Viewer {
  std::string name;
  std::unique_ptr<Process> decoder, bridge;
};

// A native viewer: mbasic-decoder --janus (webrtcbin), no bridge.
std::unique_ptr<Viewer> start_native_viewer(const std::string& name, const std::string& key,
                                            const std::string& janus_dir = "janus") {
  auto v = std::make_unique<Viewer>();
  v->name = name;
  v->decoder = std::make_unique<Process>(
      kBin + "/mbasic-decoder",
      std::vector<std::string>{"--janus", "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus", "--janus-secrets",
                               scratch(janus_dir + "/secrets.env"), "--key", key, "--render", "none",
                               "--stats-interval", "0", "--params-out", scratch(name + ".jsonl")});
  return v;
}

// Whether a UDP socket is bound to this port on 127.0.0.1 (/proc/net/udp: the decoder, which
// loads its head first, ready for what the bridge hands it).
bool udp_port_bound(std::uint16_t port) {
  std::ifstream in("/proc/net/udp");
  char want[16];
  std::snprintf(want, sizeof want, ":%04X ", port);
  for (std::string line; std::getline(in, line);)
    if (line.find(want) < 24) return true;  // the local address's port, not the remote's
  return false;
}

std::unique_ptr<Viewer> start_viewer(const std::string& name, const std::string& key) {
  auto v = std::make_unique<Viewer>();
  v->name = name;
  const auto port_number = mbasic::testing::free_udp_port();
  const auto port = std::to_string(port_number);
  v->decoder = std::make_unique<Process>(
      kBin + "/mbasic-decoder",
      std::vector<std::string>{"--in-band", "--listen", "127.0.0.1:" + port, "--key", key, "--render", "none",
                               "--stats-interval", "0", "--params-out", scratch(name + ".jsonl")});
  for (int i = 0; i < 600 && !udp_port_bound(port_number); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  v->bridge = std::make_unique<Process>(
      "/usr/bin/python3", std::vector<std::string>{kRelay + "/janus_bridge.py", "--janus",
                                                   "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus",
                                                   "--secrets", scratch("janus/secrets.env"), "--forward",
                                                   "127.0.0.1:" + port, "--stats", scratch(name + "_bridge.json")});
  return v;
}

// Datagrams no encoder sent, to the ingest port: a description of another stream under no
// key, and "frames" of the real stream's SSRC with garbage where the tag should verify.
void inject_forgeries(std::uint32_t ssrc, int count) {
  const int s = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(kIngestPort);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  for (int i = 0; i < count; ++i) {
    std::vector<std::uint8_t> d(120, static_cast<std::uint8_t>(0x5A + i));
    const bool description = i % 2 == 0;
    const std::uint32_t from = description ? 0x0BADF00D : ssrc;
    d[0] = 0x80;
    d[1] = description ? 127 : 96;
    d[2] = static_cast<std::uint8_t>(i >> 8), d[3] = static_cast<std::uint8_t>(i);
    for (int b = 0; b < 4; ++b) d[8 + b] = static_cast<std::uint8_t>(from >> (24 - 8 * b));
    if (description) d[12] = 1;  // the prefix's version: it must fail at the tag, not before
    ::sendto(s, d.data(), d.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
  ::close(s);
}

TEST(JanusNetns, DISABLED_ViewersThroughJanus) {
  const std::string key = write_key("janus_right", '2'), wrong = write_key("janus_wrong", '9');
  fs::create_directories(scratch("janus"));
  Process janus(kRelay + "/janus.sh", {scratch("janus"), "--api-port", std::to_string(kApiPort), "--ingest-port",
                                       std::to_string(kIngestPort), "--ice-iface", "mbj0"});
  ASSERT_TRUE(wait_for_file_text(scratch("janus/janus.log"), "HTTP webserver started", std::chrono::seconds(30)))
      << slurp(scratch("janus/janus.log")) << janus.err_so_far();
  std::vector<std::unique_ptr<Viewer>> viewers;
  viewers.push_back(start_viewer("janus_a", key));
  viewers.push_back(start_viewer("janus_b", key));
  viewers.push_back(start_native_viewer("janus_native", key));
  auto blind = start_viewer("janus_blind", wrong);
  for (auto* v : {viewers[0].get(), viewers[1].get(), blind.get()})  // the subscriptions negotiated
    ASSERT_TRUE(v->bridge->wait_for_err("receiving", std::chrono::seconds(30)))
        << v->name << ": " << v->bridge->err_so_far();
  ASSERT_TRUE(viewers[2]->decoder->wait_for_err("watching mountpoint", std::chrono::seconds(30)))
      << viewers[2]->decoder->err_so_far();
  Process enc(kBin + "/mbasic-encoder",
              {"--source", "synthetic:talk", "--frames", std::to_string(kFrames), "--control", "127.0.0.1:0", "--key",
               key, "--send-to", "127.0.0.1:" + std::to_string(kIngestPort), "--stats-interval", "0", "--truth-out",
               scratch("janus_enc.jsonl")});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  const std::string start_line = enc.err_so_far();
  const auto at = start_line.find("ssrc ");
  ASSERT_NE(at, std::string::npos);
  const auto ssrc = static_cast<std::uint32_t>(std::stoul(start_line.substr(at + 5, 8), nullptr, 16));
  // A late joiner, once the stream has run for a second and a half.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  viewers.push_back(start_viewer("janus_late", key));
  // Forgeries once it is in its session too (the sanitizer's slow start included: the stream has
  // some seconds left).
  ASSERT_TRUE(viewers.back()->decoder->wait_for_err("session from the stream's description", std::chrono::seconds(15)))
      << viewers.back()->bridge->err_so_far() << viewers.back()->decoder->err_so_far();
  constexpr int kForged = 6;
  inject_forgeries(ssrc, kForged);
  const ProcessOutcome e = enc.wait();
  ASSERT_EQ(e.exit_code, 0) << e.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last datagrams through
  viewers.push_back(std::move(blind));
  std::map<std::string, nlohmann::json> summaries, bridged;
  for (auto& v : viewers) {
    if (v->bridge) {
      v->bridge->signal(SIGTERM);
      const ProcessOutcome b = v->bridge->wait();
      EXPECT_EQ(b.exit_code, 0) << v->name << ": " << b.err;
      bridged[v->name] = nlohmann::json::parse(slurp(scratch(v->name + "_bridge.json")), nullptr, false);
    }
    v->decoder->signal(SIGTERM);
    const ProcessOutcome d = v->decoder->wait();
    EXPECT_EQ(d.exit_code, 0) << v->name << ": " << d.err;
    summaries[v->name] = summary_of(d.err);
  }
  const auto sent = summary_of(e.err);
  for (const char* name : {"janus_a", "janus_b", "janus_native"}) {
    const Agreement a = agreement(scratch("janus_enc.jsonl"), scratch(std::string(name) + ".jsonl"));
    EXPECT_EQ(a.decoded, kFrames) << name;
    EXPECT_EQ(a.exact, kFrames) << name;
    EXPECT_TRUE(a.first_is_key) << name;
    // Every datagram the encoder sent, and the forgeries, came through Janus.
    if (bridged.count(name))
      EXPECT_EQ(bridged[name]["messages"].get<int>(), sent["datagrams"].get<int>() + kForged) << name;
    else EXPECT_EQ(summaries[name]["datagrams"].get<int>(), sent["datagrams"].get<int>() + kForged) << name;
    EXPECT_EQ(summaries[name]["rejected"], kForged) << name << summaries[name].dump();
    EXPECT_EQ(summaries[name]["lost"], 0) << name;
  }
  // The late joiner: from a key frame, exact, having missed at most the frames of one key
  // interval after its first datagram came (and the two seconds before it joined).
  const Agreement late = agreement(scratch("janus_enc.jsonl"), scratch("janus_late.jsonl"));
  EXPECT_TRUE(late.first_is_key);
  EXPECT_EQ(late.exact, late.decoded);
  // Counted in frames, not time: of the frames captured after its first datagram came, it
  // missed at most a key interval's (30) before its first, and none after.
  const auto first_message_us = bridged["janus_late"]["first_message_monotonic_us"].get<std::int64_t>();
  const auto late_lines = json_lines(scratch("janus_late.jsonl"));
  std::uint32_t first_ts = 0;
  for (const auto& l : late_lines)
    if (l.value("kind", "") == "params") {
      first_ts = l["ts90k"].get<std::uint32_t>();
      break;
    }
  int missed = 0, after_first = 0;
  bool reached = false;
  for (const auto& l : json_lines(scratch("janus_enc.jsonl"))) {
    if (!l.contains("ts90k") || !l.value("sent", false)) continue;
    reached |= l["ts90k"].get<std::uint32_t>() == first_ts;
    if (reached) ++after_first;
    else if (l["capture_us"].get<std::int64_t>() > first_message_us) ++missed;
  }
  EXPECT_TRUE(reached);
  EXPECT_LE(missed, 30);
  EXPECT_EQ(late.decoded, after_first);
  EXPECT_GT(summaries["janus_late"]["rejected"].get<int>(), 0);
  // The wrong key: nothing decoded, the descriptions refused.
  EXPECT_EQ(summaries["janus_blind"]["decoded"], 0);
  EXPECT_GE(summaries["janus_blind"]["rejected"].get<int>(), 5);
  janus.signal(SIGTERM);
  (void)janus.wait();
}

// Janus restarted under a running stream: a native viewer with --reconnect watches again
// and decodes exactly from the next key frame on; the encoder never noticed.
TEST(JanusNetns, DISABLED_ANativeViewerWatchesAgainAfterJanusRestarts) {
  const std::string key = write_key("janus_restart", '3');
  fs::create_directories(scratch("janus2"));
  const std::vector<std::string> janus_args = {
      scratch("janus2"), "--api-port", std::to_string(kApiPort), "--ingest-port", std::to_string(kIngestPort),
      "--ice-iface",     "mbj0"};
  auto janus = std::make_unique<Process>(kRelay + "/janus.sh", janus_args);
  ASSERT_TRUE(wait_for_file_text(scratch("janus2/janus.log"), "HTTP webserver started", std::chrono::seconds(30)));
  Process viewer(kBin + "/mbasic-decoder",
                 {"--janus", "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus", "--janus-secrets",
                  scratch("janus2/secrets.env"), "--key", key, "--render", "none", "--stats-interval", "0",
                  "--reconnect", "--params-out", scratch("janus_restart.jsonl")});
  ASSERT_TRUE(viewer.wait_for_err("watching mountpoint", std::chrono::seconds(30))) << viewer.err_so_far();
  // The stream runs until stopped: a fixed time after the viewer watches again, however long
  // Janus took to come back on a loaded machine.
  Process enc(kBin + "/mbasic-encoder", {"--source", "synthetic:talk", "--frames", "3000", "--control", "127.0.0.1:0",
                                         "--key", key, "--send-to", "127.0.0.1:" + std::to_string(kIngestPort),
                                         "--stats-interval", "0", "--truth-out", scratch("janus_restart_enc.jsonl")});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  std::this_thread::sleep_for(std::chrono::seconds(2));
  janus->signal(SIGTERM);
  (void)janus->wait();
  fs::remove(scratch("janus2/janus.log"));
  janus = std::make_unique<Process>(kRelay + "/janus.sh", janus_args);  // the same secrets and mountpoint
  ASSERT_TRUE(wait_for_file_text(scratch("janus2/janus.log"), "HTTP webserver started", std::chrono::seconds(30)));
  ASSERT_TRUE(viewer.wait_for_err("watching mountpoint 1 again", std::chrono::seconds(30))) << viewer.err_so_far();
  const auto again_us =
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch())
          .count();
  std::this_thread::sleep_for(std::chrono::seconds(3));  // 1.9 s of frames after the key interval
  enc.signal(SIGINT);
  const ProcessOutcome e = enc.wait();
  ASSERT_EQ(e.exit_code, 0) << e.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  viewer.signal(SIGTERM);
  const ProcessOutcome v = viewer.wait();
  EXPECT_EQ(v.exit_code, 0) << v.err;
  janus->signal(SIGTERM);
  (void)janus->wait();
  // Every frame it decoded exact; of those captured a key interval (and 100 ms) after it was
  // watching again, none missed.
  const Agreement a = agreement(scratch("janus_restart_enc.jsonl"), scratch("janus_restart.jsonl"));
  EXPECT_EQ(a.exact, a.decoded);
  std::map<std::uint32_t, std::int64_t> decoded;
  for (const auto& l : json_lines(scratch("janus_restart.jsonl")))
    if (l.value("kind", "") == "params") decoded[l["ts90k"].get<std::uint32_t>()] = 1;
  int after = 0, missed = 0;
  for (const auto& l : json_lines(scratch("janus_restart_enc.jsonl"))) {
    if (!l.contains("ts90k") || !l.value("sent", false) || l["capture_us"].get<std::int64_t>() < again_us + 1'100'000)
      continue;
    ++after;
    missed += !decoded.count(l["ts90k"].get<std::uint32_t>());
  }
  EXPECT_GT(after, 30);
  EXPECT_EQ(missed, 0) << "of " << after;
  EXPECT_NE(v.err.find("watching mountpoint 1 again"), std::string::npos) << v.err;
}

// Two browsers with the key (one textured, one phong) and one with the wrong key, on the
// page Janus's viewers would load, at the same time as a native viewer.
TEST(JanusNetns, DISABLED_BrowsersThroughJanus) {
  const std::string key = write_key("janus_browser", '5');
  fs::create_directories(scratch("janus3"));
  Process janus(kRelay + "/janus.sh", {scratch("janus3"), "--api-port", std::to_string(kApiPort), "--ingest-port",
                                       std::to_string(kIngestPort), "--ice-iface", "mbj0"});
  ASSERT_TRUE(wait_for_file_text(scratch("janus3/janus.log"), "HTTP webserver started", std::chrono::seconds(30)))
      << slurp(scratch("janus3/janus.log"));
  auto secrets = mbasic::testing::read_env_file(scratch("janus3/secrets.env"));
  ASSERT_FALSE(secrets["PIN"].empty());
  fs::remove_all(scratch("web_reports"));
  auto web = mbasic::testing::start_web_server(kWeb, mbasic::testing::free_tcp_port(), scratch("web_reports"));
  mbasic::testing::PageOptions page;
  page.key_hex = std::string(64, '5');
  page.janus_url = "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus";
  page.pin = secrets["PIN"];
  page.api_secret = secrets["API_SECRET"];
  page.frames = kFrames;
  std::map<std::string, std::unique_ptr<Process>> browsers;
  page.mode = "textured", page.snapshot = 200;
  browsers["browser_a"] = mbasic::testing::start_browser(web, "browser_a", page);
  page.mode = "phong", page.snapshot = 0;
  browsers["browser_b"] = mbasic::testing::start_browser(web, "browser_b", page);
  page.key_hex = std::string(64, '8');
  browsers["browser_blind"] = mbasic::testing::start_browser(web, "browser_blind", page);
  page.key_hex = std::string(64, '5'), page.delay = "-5";  // a bad delay: the page says so and stops
  auto bad_delay = mbasic::testing::start_browser(web, "browser_bad_delay", page);
  auto native = start_native_viewer("janus_native_b", key, "janus3");
  const auto opened_by = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  for (const auto& [name, b] : browsers)
    while (!mbasic::testing::page_opened(web, name) && std::chrono::steady_clock::now() < opened_by)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
  for (const auto& [name, b] : browsers)
    ASSERT_TRUE(mbasic::testing::page_opened(web, name)) << name << ": " << b->err_so_far();
  ASSERT_TRUE(native->decoder->wait_for_err("watching mountpoint", std::chrono::seconds(30)))
      << native->decoder->err_so_far();
  Process enc(kBin + "/mbasic-encoder",
              {"--source", "synthetic:talk", "--frames", std::to_string(kFrames), "--control", "127.0.0.1:0", "--key",
               key, "--send-to", "127.0.0.1:" + std::to_string(kIngestPort), "--stats-interval", "0", "--carousel-kbps",
               "200", "--truth-out", scratch("janus_browser_enc.jsonl")});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  const std::string start_line = enc.err_so_far();
  const auto ssrc =
      static_cast<std::uint32_t>(std::stoul(start_line.substr(start_line.find("ssrc ") + 5, 8), nullptr, 16));
  std::this_thread::sleep_for(std::chrono::seconds(3));  // the pages in their sessions
  constexpr int kForged = 6;
  inject_forgeries(ssrc, kForged);
  const ProcessOutcome e = enc.wait();
  ASSERT_EQ(e.exit_code, 0) << e.err;
  for (const char* name : {"browser_a", "browser_b"})
    EXPECT_TRUE(mbasic::testing::wait_for_page(web, name, std::chrono::seconds(20)))
        << name << ": " << browsers[name]->err_so_far();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the blind page's last summary
  native->decoder->signal(SIGTERM);
  const ProcessOutcome d = native->decoder->wait();
  for (auto& [name, b] : browsers) b->signal(SIGTERM), (void)b->wait();
  bad_delay->signal(SIGTERM), (void)bad_delay->wait();
  web.process->signal(SIGTERM);
  (void)web.process->wait();
  janus.signal(SIGTERM);
  (void)janus.wait();
  for (const char* name : {"browser_a", "browser_b"}) {
    const Agreement a = agreement(scratch("janus_browser_enc.jsonl"), mbasic::testing::page_report(web, name));
    EXPECT_EQ(a.decoded, kFrames) << name;
    EXPECT_EQ(a.exact, kFrames) << name;
    EXPECT_TRUE(a.first_is_key) << name;
    const auto summary = mbasic::testing::page_summary(web, name);
    EXPECT_EQ(summary["rejected"], kForged) << name << summary.dump();
    EXPECT_EQ(summary["lost"], 0) << name;
    EXPECT_GT(summary["mean_render_ms"].get<double>(), 0.0) << name;
  }
  EXPECT_TRUE(mbasic::testing::page_summary(web, "browser_a")["textured"].get<bool>());
  // The snapshot: the canvas's pixels, all of them.
  bool snapshot = false;
  for (const auto& l : json_lines(mbasic::testing::page_report(web, "browser_a")))
    snapshot |= l.value("kind", "") == "snapshot" && l["rgba"].get<std::string>().size() == (640 * 480 * 4 + 2) / 3 * 4;
  EXPECT_TRUE(snapshot);
  const auto blind = mbasic::testing::page_summary(web, "browser_blind");
  EXPECT_EQ(blind["decoded"], 0) << blind.dump();
  EXPECT_EQ(blind["sessions"], 0) << blind.dump();
  EXPECT_GE(blind["rejected"].get<int>(), 5) << blind.dump();
  // The bad delay: an error naming it, nothing decoded.
  const std::string bad = mbasic::testing::slurp_file(mbasic::testing::page_report(web, "browser_bad_delay"));
  EXPECT_NE(bad.find("\"kind\":\"error\""), std::string::npos) << bad;
  EXPECT_NE(bad.find("the delay must be milliseconds >= 0: -5"), std::string::npos) << bad;
  EXPECT_EQ(bad.find("\"kind\":\"params\""), std::string::npos) << bad;
  // The native viewer beside the browsers, unaffected.
  const Agreement n = agreement(scratch("janus_browser_enc.jsonl"), scratch("janus_native_b.jsonl"));
  EXPECT_EQ(n.exact, kFrames) << d.err;
}

TEST(Janus, ViewersThroughJanusInAPrivateNetworkNamespace) {
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  const std::string setup =
      "set -e; ip link set lo up; ip link add mbj0 type veth peer name mbj1; ip link set mbj1 up; "
      "ip addr add 10.77.0.1/24 dev mbj0; ip link set mbj0 up; "
      "exec \"$0\" --gtest_also_run_disabled_tests --gtest_filter=JanusNetns.*";
  const ProcessOutcome r = mbasic::testing::run_process("unshare", {"--net", "/bin/sh", "-c", setup, self});
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("[  PASSED  ] 3 tests"), std::string::npos) << r.out << r.err;
}

}  // namespace
