// mbasic-bench relay [--viewers N] [--browsers N] [--snapshot FILE.png] [--quick]: many viewers
// through Janus on this machine. Debian's Janus (relay/janus.sh), the encoder feeding its
// mountpoint (--send-to, the description in band), N native viewers (mbasic-decoder --janus:
// webrtcbin, no rendering), N headless Chromium viewers on the browser page (decoder/web:
// WebAssembly, WebGL 2 on SwiftShader, rendering every frame), one late joiner, and the peer in
// the same run: a LAN viewer the encoder sends to directly. Janus offers no loopback
// candidates, so the bench runs itself again inside a private network namespace (a veth pair,
// 10.77.0.1/24).
// Reports: viewers exact, the latency from the encoder's send to a viewer's parameters ready
// (through Janus, the browsers', and the LAN peer's), the page's decode and render per frame, the late joiner's first exact frame after it started
// and after it said it was watching, and the wire leaving Janus per viewer (DTLS/SCTP over UDP, captured with dumpcap on
// the namespace's loopback) beside the LAN's (RTP/UDP/IPv4).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench.hpp"
#include "browser_viewer.hpp"
#include "free_port.hpp"
#include "process.hpp"
#include "reliability_run.hpp"
#include "stream_lines.hpp"

namespace mbasic::bench {
namespace {

namespace fs = std::filesystem;
using reliability::now_us;
using reliability::percentile;
using testing::slurp_file;
using testing::wait_for_file_text;
constexpr const char* kBase64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

constexpr int kApiPort = 8288, kIngestPort = 5204;
constexpr const char* kInsideEnv = "MBASIC_RELAY_NETNS";  // set inside the namespace
constexpr double kKeyIntervalS = 1.0;                     // the encoder's default
constexpr const char* kJanusMediaPorts = "20000-40000";   // relay/janus.jcfg.in's rtp_port_range

struct Viewer {
  std::string name;
  std::uint16_t port = 0;  // the LAN viewer's
  std::unique_ptr<testing::Process> decoder;
  std::int64_t joined_us = 0;  // when it started
};

class RelayRun {
 public:
  explicit RelayRun(const fs::path& dir) : dir_(dir) { fs::create_directories(dir_); }
  const fs::path& dir() const { return dir_; }
  fs::path file(const std::string& name) const { return dir_ / name; }

  // A viewer through Janus (mbasic-decoder --janus, webrtcbin), or the LAN's (--in-band on a
  // UDP port the encoder sends to).
  std::unique_ptr<Viewer> viewer(const std::string& name, const std::string& key, bool through_janus) {
    auto v = std::make_unique<Viewer>();
    v->name = name;
    std::vector<std::string> args = {
        "--key", key, "--render", "none", "--stats-interval", "0", "--params-out", file(name + ".jsonl").string()};
    if (through_janus) {
      args.insert(args.end(), {"--janus", "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus", "--janus-secrets",
                               file("janus/secrets.env").string()});
    } else {
      v->port = testing::free_udp_port();
      args.insert(args.end(), {"--in-band", "--listen", "127.0.0.1:" + std::to_string(v->port)});
    }
    v->joined_us = now_us();
    v->decoder = std::make_unique<testing::Process>((reliability::bin_dir() / "mbasic-decoder").string(), args,
                                                    std::vector<std::string>{}, file(name + ".log").string());
    return v;
  }

 private:
  fs::path dir_;
};

// Per viewer: frames decoded, exact, and the latencies from the encoder's send.
struct Seen {
  int decoded = 0, exact = 0;
  std::vector<double> send_to_ready_ms;
  std::optional<std::int64_t> first_exact_us;
};
Seen seen(const fs::path& params, const std::map<std::uint32_t, std::pair<std::int64_t, std::uint64_t>>& sent) {
  Seen s;
  for (const auto& d : testing::json_lines(params.string())) {
    if (d.value("kind", "") != "params") continue;
    ++s.decoded;
    const auto it = sent.find(d["ts90k"].get<std::uint32_t>());
    if (it == sent.end() || it->second.second != d["state_hash"].get<std::uint64_t>()) continue;
    ++s.exact;
    const auto ready = d["ready_us"].get<std::int64_t>();
    if (!s.first_exact_us) s.first_exact_us = ready;
    s.send_to_ready_ms.push_back((ready - it->second.first) / 1000.0);
  }
  return s;
}

// Bytes of the IP packets in a capture of the namespace's loopback (Linux's lo captures carry
// a 14-byte Ethernet header), by tshark.
Result<long long> ip_bytes(const fs::path& capture) {
  const fs::path out = capture.string() + ".txt";
  const std::string cmd =
      "tshark -r '" + capture.string() + "' -T fields -e ip.len > '" + out.string() + "' 2>/dev/null";
  if (std::system(cmd.c_str()) != 0)
    return make_error(ErrorCode::io_error, "relay: tshark cannot read " + capture.string());
  long long sum = 0;
  std::ifstream in(out);
  for (long long n; in >> n;) sum += n;
  return sum;
}

// A snapshot's pixels from the page's base64.
std::vector<std::uint8_t> from_base64(const std::string& text) {
  std::vector<std::uint8_t> out;
  unsigned bits = 0;
  int have = 0;
  for (char c : text) {
    const char* at = std::strchr(kBase64, c);
    if (c == '=' || c == 0 || at == nullptr) continue;
    bits = bits << 6 | static_cast<unsigned>(at - kBase64);
    if ((have += 6) >= 8) out.push_back(static_cast<std::uint8_t>(bits >> (have -= 8)));
  }
  return out;
}

// The browser's frames: decoded, exact, the latency from the encoder's send to the page's
// parameters (the page's wall clock mapped onto the monotonic one), and its decode + render.
struct PageSeen {
  int decoded = 0, exact = 0;
  std::vector<double> send_to_ready_ms, decode_render_ms;
  nlohmann::json summary;
};
PageSeen page_seen(const std::string& report,
                   const std::map<std::uint32_t, std::pair<std::int64_t, std::uint64_t>>& sent,
                   std::int64_t realtime_minus_monotonic_us) {
  PageSeen s;
  for (const auto& d : testing::json_lines(report)) {
    if (d.value("kind", "") == "summary") s.summary = d;
    if (d.value("kind", "") != "params") continue;
    ++s.decoded;
    s.decode_render_ms.push_back(d["decode_ms"].get<double>() + d["render_ms"].get<double>());
    const auto it = sent.find(d["ts90k"].get<std::uint32_t>());
    if (it == sent.end() || it->second.second != d["state_hash"].get<std::uint64_t>()) continue;
    ++s.exact;
    const double ready_us =
        d["ready_epoch_ms"].get<double>() * 1000.0 - static_cast<double>(realtime_minus_monotonic_us);
    s.send_to_ready_ms.push_back((ready_us - static_cast<double>(it->second.first)) / 1000.0);
  }
  return s;
}

std::int64_t realtime_minus_monotonic_us() {
  const auto real =
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count();
  return real - now_us();
}

Result<nlohmann::json> inside(const Options& opt) {
  const int viewers_n = opt.viewers;
  const int frames = opt.quick ? 210 : 300;  // --quick: 7 s, the late joiner at 2.95 s
  RelayRun run(testing::scratch_dir() / "relay");
  const std::string key = testing::write_key_file("relay", '4');
  fs::create_directories(run.file("janus"));
  testing::Process janus(std::string(MBASIC_RELAY_DIR) + "/janus.sh",
                         {run.file("janus").string(), "--api-port", std::to_string(kApiPort), "--ingest-port",
                          std::to_string(kIngestPort), "--ice-iface", "mbr0"},
                         {}, run.file("janus.out").string());
  if (!wait_for_file_text(run.file("janus/janus.log"), "HTTP webserver started", std::chrono::seconds(30)))
    return make_error(ErrorCode::unavailable, "relay: Janus did not start: " + slurp_file(run.file("janus.out")));
  // The wire leaving Janus towards the viewers: its media ports, outgoing.
  testing::Process capture("dumpcap",
                           {"-q", "-i", "lo", "-f", std::string("udp src portrange ") + kJanusMediaPorts, "-w",
                            run.file("janus_out.pcapng").string()},
                           {}, run.file("dumpcap.log").string());
  std::vector<std::unique_ptr<Viewer>> viewers;
  for (int i = 0; i < viewers_n; ++i) viewers.push_back(run.viewer("viewer" + std::to_string(i), key, true));
  auto lan = run.viewer("lan", key, false);
  for (auto& v : viewers)
    if (!v->decoder->wait_for_err("watching mountpoint", std::chrono::seconds(60)))
      return make_error(ErrorCode::unavailable,
                        "relay: " + v->name + " did not subscribe: " + slurp_file(run.file(v->name + ".log")));
  // The browsers, on the page a viewer would load (textured and phong in turn), rendering.
  const auto secrets = testing::read_env_file(run.file("janus/secrets.env").string());
  testing::WebServer web;
  std::vector<std::string> browser_names;
  std::vector<std::unique_ptr<testing::Process>> browsers;
  if (opt.browsers > 0) {
    web = testing::start_web_server(MBASIC_WEB_DIR, testing::free_tcp_port(), run.file("web_reports").string());
    testing::PageOptions page;
    page.key_hex = std::string(64, '4');
    page.janus_url = "http://10.77.0.1:" + std::to_string(kApiPort) + "/janus";
    page.pin = secrets.count("PIN") ? secrets.at("PIN") : "";
    page.api_secret = secrets.count("API_SECRET") ? secrets.at("API_SECRET") : "";
    for (int i = 0; i < opt.browsers; ++i) {
      page.mode = i % 2 == 0 ? "textured" : "phong";
      page.snapshot = i == 0 && !opt.snapshot_path.empty() ? frames / 2 : 0;
      browser_names.push_back("browser" + std::to_string(i));
      browsers.push_back(testing::start_browser(web, browser_names.back(), page));
    }
    const auto by = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    for (const auto& name : browser_names)
      while (!testing::page_opened(web, name) && std::chrono::steady_clock::now() < by)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    for (std::size_t i = 0; i < browsers.size(); ++i)
      if (!testing::page_opened(web, browser_names[i]))
        return make_error(ErrorCode::unavailable, "relay: " + browser_names[i] +
                                                      " did not open its data channel: " + browsers[i]->err_so_far());
  }
  if (!wait_for_file_text(run.file("dumpcap.log"), "Capturing on", std::chrono::seconds(10)))
    return make_error(ErrorCode::unavailable, "relay: dumpcap did not start: " + slurp_file(run.file("dumpcap.log")));
  std::vector<std::string> enc_args = {"--source",
                                       "synthetic:talk",
                                       "--extractor",
                                       "truth",
                                       "--frames",
                                       std::to_string(frames),
                                       "--control",
                                       "127.0.0.1:0",
                                       "--key",
                                       key,
                                       "--send-to",
                                       "127.0.0.1:" + std::to_string(kIngestPort),
                                       "--send-to",
                                       "127.0.0.1:" + std::to_string(lan->port),
                                       "--stats-interval",
                                       "0",
                                       "--truth-out",
                                       run.file("encoder.jsonl").string()};
  // --snapshot: the neutral frame on its carousel, so the first browser draws the face
  // textured (its bytes then count in the wire figures).
  if (!opt.snapshot_path.empty()) enc_args.insert(enc_args.end(), {"--carousel-kbps", "100"});
  testing::Process enc((reliability::bin_dir() / "mbasic-encoder").string(), enc_args, {},
                       run.file("encoder.log").string());
  if (!enc.wait_for_err("control on ", std::chrono::seconds(60)))
    return make_error(ErrorCode::unavailable, "relay: the encoder did not start");
  const std::int64_t stream_start_us = now_us();
  // The late joiner, in the stream's middle, a little before a key frame (its subscription
  // takes some of that): at 4.45 s of 10 (--quick: 2.95 s of 7).
  std::this_thread::sleep_for(
      std::chrono::milliseconds(static_cast<int>(std::max(500.0, frames / 30.0 * 1000 / 2 - 550))));
  auto late = run.viewer("late", key, true);
  std::optional<std::int64_t> late_watching_us;
  if (late->decoder->wait_for_err("watching mountpoint", std::chrono::seconds(10))) late_watching_us = now_us();
  const auto e = enc.wait();
  const std::int64_t stream_end_us = now_us();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  capture.signal(SIGTERM);
  (void)capture.wait();
  std::this_thread::sleep_for(std::chrono::milliseconds(opt.browsers > 0 ? 1200 : 0));  // the pages' last reports
  for (auto& b : browsers) {
    b->signal(SIGTERM);
    (void)b->wait();
  }
  if (web.process) {
    web.process->signal(SIGTERM);
    (void)web.process->wait();
  }
  viewers.push_back(std::move(late));
  viewers.push_back(std::move(lan));
  for (auto& v : viewers) {
    v->decoder->signal(SIGTERM);
    (void)v->decoder->wait();
  }
  janus.signal(SIGTERM);
  (void)janus.wait();
  if (e.exit_code != 0) return make_error(ErrorCode::unavailable, "relay: the encoder failed: " + e.err);

  std::map<std::uint32_t, std::pair<std::int64_t, std::uint64_t>> sent;  // ts90k -> sent_us, state hash
  for (const auto& l : testing::json_lines(run.file("encoder.jsonl").string()))
    if (l.contains("ts90k") && l.value("sent", false) && l.contains("sent_us"))
      sent[l["ts90k"].get<std::uint32_t>()] = {l["sent_us"].get<std::int64_t>(), l["state_hash"].get<std::uint64_t>()};
  const auto enc_summary = testing::summary_of(e.err);
  int exact_viewers = 0;
  std::vector<double> through, direct;
  nlohmann::json per_viewer = nlohmann::json::array();
  std::optional<double> late_first_ms, late_first_after_watching_ms;
  int late_decoded = 0, late_exact = 0;
  for (const auto& v : viewers) {
    const Seen s = seen(run.file(v->name + ".jsonl"), sent);
    if (v->name == "lan") {
      direct = s.send_to_ready_ms;
      continue;
    }
    if (v->name == "late") {
      late_decoded = s.decoded, late_exact = s.exact;
      if (s.first_exact_us) {
        late_first_ms = (*s.first_exact_us - v->joined_us) / 1000.0;
        if (late_watching_us) late_first_after_watching_ms = (*s.first_exact_us - *late_watching_us) / 1000.0;
      }
      continue;
    }
    const bool all = s.decoded == static_cast<int>(sent.size()) && s.exact == s.decoded;
    exact_viewers += all;
    through.insert(through.end(), s.send_to_ready_ms.begin(), s.send_to_ready_ms.end());
    per_viewer.push_back({{"name", v->name}, {"decoded", s.decoded}, {"exact", s.exact}});
  }
  const std::int64_t clock_offset_us = realtime_minus_monotonic_us();
  int exact_browsers = 0;
  std::vector<double> through_browsers, page_ms;
  nlohmann::json per_browser = nlohmann::json::array();
  for (const auto& name : browser_names) {
    const PageSeen p = page_seen(testing::page_report(web, name), sent, clock_offset_us);
    exact_browsers += p.decoded == static_cast<int>(sent.size()) && p.exact == p.decoded;
    through_browsers.insert(through_browsers.end(), p.send_to_ready_ms.begin(), p.send_to_ready_ms.end());
    page_ms.insert(page_ms.end(), p.decode_render_ms.begin(), p.decode_render_ms.end());
    per_browser.push_back({{"name", name},
                           {"decoded", p.decoded},
                           {"exact", p.exact},
                           {"textured", p.summary.value("textured", false)},
                           {"send_to_ready_p50_ms", percentile(p.send_to_ready_ms, 0.5)},
                           {"send_to_ready_p99_ms", percentile(p.send_to_ready_ms, 0.99)},
                           {"mean_decode_ms", p.summary.value("mean_decode_ms", -1.0)},
                           {"mean_render_ms", p.summary.value("mean_render_ms", -1.0)}});
  }
  if (!opt.snapshot_path.empty() && !browser_names.empty())
    for (const auto& l : testing::json_lines(testing::page_report(web, browser_names[0])))
      if (l.value("kind", "") == "snapshot") {
        auto rgba = from_base64(l["rgba"].get<std::string>());
        const int w = l["width"].get<int>(), h = l["height"].get<int>();
        if (rgba.size() != static_cast<std::size_t>(w) * h * 4)
          return make_error(ErrorCode::unavailable, "relay: the snapshot's size is wrong");
        cv::Mat bgr;
        cv::cvtColor(cv::Mat(h, w, CV_8UC4, rgba.data()), bgr, cv::COLOR_RGBA2BGR);
        if (!cv::imwrite(opt.snapshot_path, bgr))
          return make_error(ErrorCode::io_error, "relay: cannot write " + opt.snapshot_path);
      }
  auto janus_bytes = ip_bytes(run.file("janus_out.pcapng"));
  if (!janus_bytes) return janus_bytes.error();
  const double seconds =
      enc_summary.value("seconds", (stream_end_us - stream_start_us) / 1e6);  // the encoder's streaming time
  const double datagrams = enc_summary.value("datagrams", 0.0), wire = enc_summary.value("wire_bytes", 0.0);
  // The encoder's wire is per destination; the late joiner's share of the capture is counted
  // in, so per viewer divides by the viewers weighted by the time they watched.
  const double viewer_seconds =
      viewers_n * seconds + std::clamp((stream_end_us - viewers[viewers_n]->joined_us) / 1e6, 0.0, seconds);
  nlohmann::json out;
  out["viewers"] = viewers_n;
  out["frames_sent"] = sent.size();
  out["viewers_all_exact"] = exact_viewers;
  out["per_viewer"] = per_viewer;
  out["send_to_ready_ms"] = {
      {"through_janus_p50", percentile(through, 0.5)},
      {"through_janus_p99", percentile(through, 0.99)},
      {"lan_p50", percentile(direct, 0.5)},
      {"lan_p99", percentile(direct, 0.99)},
      {"p99_ratio_janus_to_lan",
       percentile(direct, 0.99) > 0 ? percentile(through, 0.99) / percentile(direct, 0.99) : -1}};
  out["browsers"] = opt.browsers;
  out["browsers_all_exact"] = exact_browsers;
  out["per_browser"] = per_browser;
  out["send_to_ready_ms"]["through_janus_browser_p50"] = percentile(through_browsers, 0.5);
  out["send_to_ready_ms"]["through_janus_browser_p99"] = percentile(through_browsers, 0.99);
  // The page's decode + render per frame (WebAssembly, then WebGL 2 on SwiftShader up to gl.finish).
  out["page_decode_render_ms"] = {{"p50", percentile(page_ms, 0.5)}, {"p99", percentile(page_ms, 0.99)}};
  out["late_joiner"] = {
      {"decoded", late_decoded},
      {"exact", late_exact},
      {"first_exact_after_join_ms", late_first_ms ? *late_first_ms : -1},
      {"first_exact_after_watching_ms", late_first_after_watching_ms ? *late_first_after_watching_ms : -1},
      {"target_ms", kKeyIntervalS * 1000 + 100}};
  out["wire_kbps"] = {{"per_viewer_leaving_janus", *janus_bytes * 8 / viewer_seconds / 1000},
                      {"lan_with_udp_ipv4", (wire + 28 * datagrams) * 8 / seconds / 1000},
                      {"descriptions", enc_summary.value("description_bytes", 0.0) * 8 / seconds / 1000}};
  out["encoder"] = {{"seconds", seconds},
                    {"datagrams", datagrams},
                    {"description_datagrams", enc_summary.value("description_datagrams", 0)}};
  out["checks"]["every_viewer_exact"] = exact_viewers == viewers_n;
  out["checks"]["late_joiner_exact"] = late_decoded > 0 && late_exact == late_decoded;
  out["checks"]["every_browser_exact"] = exact_browsers == opt.browsers;
  return out;
}

}  // namespace

Result<nlohmann::json> run_relay_bench(const Options& opt) {
  if (std::getenv(kInsideEnv)) return inside(opt);
  // Outside: the same command again, inside a private network namespace.
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  const std::string setup =
      "set -e; ip link set lo up; ip link add mbr0 type veth peer name mbr1; ip link set mbr1 up; "
      "ip addr add 10.77.0.1/24 dev mbr0; ip link set mbr0 up; "
      "export " +
      std::string(kInsideEnv) + "=1; exec \"$0\" relay --viewers " + std::to_string(opt.viewers) + " --browsers " +
      std::to_string(opt.browsers) + (opt.quick ? " --quick" : "") +
      (opt.snapshot_path.empty() ? "" : " --snapshot \"$1\"");
  const std::string snapshot = opt.snapshot_path.empty() ? "" : fs::absolute(opt.snapshot_path).string();
  const auto r = testing::run_process("unshare", {"--net", "/bin/sh", "-c", setup, self, snapshot});
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    return make_error(ErrorCode::unavailable, "relay: the run in the network namespace failed (exit " +
                                                  std::to_string(r.exit_code) + "): " + r.err);
  return j;
}

}  // namespace mbasic::bench
