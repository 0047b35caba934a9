// mbasic-loopback: runs mbasic-encoder and mbasic-decoder as separate processes on
// 127.0.0.1, with an authenticated session (a fresh key file) and, when an impairment is
// asked for (or --via-proxy), a seeded impairment proxy between them, then prints one JSON
// object measured against the synthetic camera's truth.
//   encoder --media--> [proxy (loss, bursts, reordering, duplicates, jitter, outage)] --> decoder
//
// One file for the harness: its options, the impairment proxy and the measures share the run's
// directory and truth lines; the demo and the file fidelity are in files of their own.
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "demo.hpp"
#include "fidelity.hpp"
#include "file_fidelity.hpp"
#include "free_port.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/version.hpp"
#include "mbasic/common/vertex_error.hpp"
#include "mbasic/protocol/secure.hpp"
#include "process.hpp"

namespace {

namespace fs = std::filesystem;
namespace asio = boost::asio;
using asio::ip::udp;
using Clock = std::chrono::steady_clock;

std::int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now().time_since_epoch()).count();
}

constexpr double kUdpIpv4Bytes = 20 + 8;  // IPv4 and UDP headers, without options

struct Options {
  long frames = 150;
  double fps = 30;                              // the encoder's frame rate (its synthetic camera)
  std::optional<std::uint64_t> first_sequence;  // the stream's first extended sequence number
  std::string source = "synthetic:talk";
  double loss = 0, reorder = 0, duplicate = 0;
  double burst_ms = 0, jitter_ms = 0;
  double outage_at_s = -1, outage_ms = 0;
  long outage_datagrams = 0;  // an outage of this many datagrams instead of --outage-ms
  int forge = 0;              // forged datagrams sent after each genuine one (an attacker on the path)
  std::uint32_t seed = 1;
  std::string render = "offscreen";
  std::string render_mode, view;           // --render-mode, --view: the decoder's (its defaults when empty)
  std::string profile = "0";               // --profile: the encoder's point profile
  std::string eyes;                        // --eyes: the encoder's (the irises; empty: its default)
  double rate_kbps = 0;                    // --rate-kbps: the encoder's rate control (0: off)
  int tag_bits = 128;                      // --tag-bits: the datagrams' tag
  std::optional<double> quant, rd_lambda;  // --quant, --rd-lambda: the encoder's (its defaults)
  unsigned codec_version = 0;              // --codec-version: the encoder's (0: its default)
  int frames_per_packet = 1;               // --frames-per-packet: the encoder's
  bool file_source() const { return source.rfind("file:", 0) == 0; }
  // A file source whose display is drawn: measured by what it shows (--render none: not).
  bool measure_display() const { return file_source() && render != "none"; }
  bool json = false;
  bool cluttered = false;
  double noise = 0;
  std::string head_model, camera_head;  // --head-model (the decoder's), --camera-head (the synthetic camera's)
  std::string keep_dir;                 // keep the run's files here
  std::string video;                    // the decoder's rendered frames as a video
  std::string extractor = "pfpe";
  bool smooth = false;     // the encoder's One Euro filter on the points
  std::string demo_dir;    // --demo DIR: the side-by-side video and stills of the run
  std::string judge;       // --judge dlib: a file source's display judged by dlib too
  bool via_proxy = false;  // the proxy even when no impairment is asked for
  // The media go through the proxy when it has something to do (or when asked to): on a
  // clean link it would only add a third process's hop (0.2 ms at the median, milliseconds
  // at the tail on two busy cores).
  bool proxied() const {
    return via_proxy || loss > 0 || reorder > 0 || duplicate > 0 || jitter_ms > 0 || outage() || forge > 0;
  }
  bool outage() const { return outage_at_s >= 0 && (outage_ms > 0 || outage_datagrams > 0); }
};

// The impairment proxy: one datagram in, zero, one or two out, possibly later or swapped.
class Proxy {
 public:
  // psk: the session's key, for --forge's datagrams of an earlier session.
  Proxy(asio::io_context& io, std::uint16_t listen_port, std::uint16_t to_port, const Options& o,
        std::optional<mbasic::protocol::Key> psk)
      : io_(io),
        socket_(io, udp::endpoint(asio::ip::make_address("127.0.0.1"), listen_port)),
        spoofer_(io, udp::endpoint(asio::ip::make_address("127.0.0.1"), 0)),
        to_(asio::ip::make_address("127.0.0.1"), to_port),
        o_(o),
        rng_(o.seed),
        psk_(psk) {
    for (auto& b : earlier_nonce_) b = static_cast<std::uint8_t>(rng_());
    // Gilbert-Elliott: a bad state that drops everything, entered and left so that the
    // stationary loss is --loss and the mean burst lasts --burst-ms (at --fps packets/s).
    if (o.burst_ms > 0 && o.loss > 0) {
      const double burst_packets = std::max(1.0, o.burst_ms / (1000.0 / o.fps));
      p_bad_to_good_ = 1.0 / burst_packets;
      p_good_to_bad_ = o.loss * p_bad_to_good_ / std::max(1e-9, 1.0 - o.loss);
    }
    receive();
  }
  std::uint64_t in = 0, dropped = 0, duplicated = 0, reordered = 0, outage_dropped = 0, forged = 0;
  // The outage counts from the stream's first datagram, not from the daemons' start: their
  // start-up (calibration, connection) takes seconds on a loaded machine or under ASan, and an
  // outage timed from the spawn fell partly before the stream.
  // An outage of --outage-datagrams ends at the first datagram it lets through (the rate a
  // loaded machine reaches does not change how many datagrams it drops).
  bool outage_started() const { return outage_start_us_ > 0; }
  std::int64_t outage_end_us() const {
    if (o_.outage_datagrams > 0) return outage_end_us_ > 0 ? outage_end_us_ : std::numeric_limits<std::int64_t>::max();
    return outage_start_us_ + static_cast<std::int64_t>(o_.outage_ms * 1000);
  }

 private:
  void receive() {
    socket_.async_receive_from(asio::buffer(buf_), from_, [this](const boost::system::error_code& ec, std::size_t n) {
      if (ec) return;
      ++in;
      handle(std::vector<std::uint8_t>(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(n)));
      receive();
    });
  }
  bool lose() {
    std::uniform_real_distribution<double> u(0, 1);
    if (p_bad_to_good_ > 0) {
      bad_ = bad_ ? u(rng_) >= p_bad_to_good_ : u(rng_) < p_good_to_bad_;
      return bad_;
    }
    return u(rng_) < o_.loss;
  }
  // An attacker on the path, after each genuine datagram (--forge N, cycling through the
  // kinds): the next datagram's number with a flipped tag bit; the next number with another
  // key's bytes (random where the payload and tag were); a large jump forward (30,000 on);
  // a replay of the datagram 10 before; a datagram of an earlier session (sealed with the
  // pre-shared key and this SSRC under another session nonce, the next number: what a
  // capture of yesterday's session holds); the next number with a flipped tag bit from
  // another source port (spoofed). None may be accepted, and none may move the decoder: the
  // genuine next datagram, which comes after them, must still open.
  void forge_after(const std::vector<std::uint8_t>& d) {
    if (d.size() < 12 + 16) return;
    history_.push_back(d);
    if (history_.size() > 10) history_.pop_front();
    std::uniform_int_distribution<int> byte(0, 255);
    const auto seq_of = [](const std::vector<std::uint8_t>& f) {
      return static_cast<std::uint16_t>((f[2] << 8) | f[3]);
    };
    const auto renumber = [&](std::vector<std::uint8_t>& f, int by) {
      const auto seq = static_cast<std::uint16_t>(seq_of(f) + by);
      f[2] = static_cast<std::uint8_t>(seq >> 8), f[3] = static_cast<std::uint8_t>(seq);
    };
    for (int k = 0; k < o_.forge; ++k) {
      std::vector<std::uint8_t> f = d;
      udp::socket* from = &socket_;
      switch (forge_kind_++ % 6) {
        case 0:
          renumber(f, 1), f.back() ^= 0x01;
          break;
        case 1:
          renumber(f, 1);
          for (std::size_t i = 12; i < f.size(); ++i) f[i] = static_cast<std::uint8_t>(byte(rng_));
          break;
        case 2:
          renumber(f, 30000);
          break;
        case 3:
          f = history_.front();
          break;
        case 4:
          if (!earlier_session(d, f)) continue;
          break;
        default:
          renumber(f, 1), f.back() ^= 0x01, from = &spoofer_;
      }
      from->send_to(asio::buffer(f), to_);
      ++forged;
    }
  }
  // A datagram of another session of the same key and SSRC, numbered after `genuine`.
  bool earlier_session(const std::vector<std::uint8_t>& genuine, std::vector<std::uint8_t>& out) {
    if (!psk_) return false;
    const std::uint32_t ssrc =
        (std::uint32_t{genuine[8]} << 24) | (genuine[9] << 16) | (genuine[10] << 8) | genuine[11];
    const std::uint32_t ts = (std::uint32_t{genuine[4]} << 24) | (genuine[5] << 16) | (genuine[6] << 8) | genuine[7];
    const std::uint16_t seq = static_cast<std::uint16_t>(((genuine[2] << 8) | genuine[3]) + 1);
    mbasic::protocol::PacketSealer old(mbasic::protocol::derive_media_key(*psk_, earlier_nonce_, ssrc), ssrc, seq);
    const std::vector<std::uint8_t> payload(genuine.begin() + 12, genuine.end() - 16);
    auto sealed = old.seal(payload, ts, (genuine[1] & 0x80) != 0);
    if (!sealed) return false;
    out = std::move(*sealed);
    return true;
  }
  void handle(std::vector<std::uint8_t> d) {
    std::uniform_real_distribution<double> u(0, 1);
    const std::int64_t t = now_us();
    if (o_.forge > 0) {
      send_later(d);
      forge_after(d);
      return;
    }
    if (in == 1 && o_.outage()) outage_start_us_ = t + static_cast<std::int64_t>(o_.outage_at_s * 1e6);
    if (outage_start_us_ > 0 && t >= outage_start_us_ && t < outage_end_us()) {
      if (o_.outage_datagrams <= 0 || static_cast<long>(outage_dropped) < o_.outage_datagrams) {
        ++outage_dropped;
        return;
      }
      outage_end_us_ = t;
    }
    if (lose()) {
      ++dropped;
      return;
    }
    const int copies = u(rng_) < o_.duplicate ? 2 : 1;
    duplicated += copies - 1;
    if (u(rng_) < o_.reorder && !held_) {
      held_ = std::move(d);  // sent after the next one
      ++reordered;
      return;
    }
    for (int c = 0; c < copies; ++c) send_later(d);
    if (held_) {
      send_later(*held_);
      held_.reset();
    }
  }
  void send_later(const std::vector<std::uint8_t>& d) {
    std::uniform_real_distribution<double> u(0, o_.jitter_ms);
    const double delay_ms = o_.jitter_ms > 0 ? u(rng_) : 0;
    if (delay_ms <= 0) {
      socket_.send_to(asio::buffer(d), to_);
      return;
    }
    auto timer = std::make_shared<asio::steady_timer>(
        io_, std::chrono::microseconds(static_cast<std::int64_t>(delay_ms * 1000)));
    auto data = std::make_shared<std::vector<std::uint8_t>>(d);
    timer->async_wait([this, timer, data](const boost::system::error_code& ec) {
      if (!ec) socket_.send_to(asio::buffer(*data), to_);
    });
  }
  asio::io_context& io_;
  udp::socket socket_, spoofer_;  // spoofer_: another source port, for --forge
  udp::endpoint to_, from_;
  std::array<std::uint8_t, 2048> buf_{};
  Options o_;
  std::mt19937 rng_;
  std::int64_t outage_start_us_ = 0, outage_end_us_ = 0;
  double p_good_to_bad_ = 0, p_bad_to_good_ = 0;
  bool bad_ = false;
  std::optional<std::vector<std::uint8_t>> held_;
  std::deque<std::vector<std::uint8_t>> history_;  // --forge: the last genuine datagrams
  unsigned forge_kind_ = 0;
  std::optional<mbasic::protocol::Key> psk_;
  mbasic::protocol::SessionNonce earlier_nonce_{};  // --forge: the earlier session's
};

std::vector<nlohmann::json> read_lines(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded()) out.push_back(std::move(j));
  }
  return out;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))];
}

mbasic::HeadPose pose_of(const nlohmann::json& j) {
  return mbasic::HeadPose::from_euler_deg(
      j.at("yaw").get<double>(), j.at("pitch").get<double>(), j.at("roll").get<double>(),
      mbasic::Vec3(j.at("x").get<double>(), j.at("y").get<double>(), j.at("z").get<double>()));
}

double rotation_error_deg(const mbasic::HeadPose& a, const mbasic::HeadPose& b) {
  const glm::dmat3 r = glm::transpose(a.head_to_camera.rotation) * b.head_to_camera.rotation;
  const double c = std::clamp((r[0][0] + r[1][1] + r[2][2] - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

// The command line; an exit code when the run ends here (--help, --version, a bad flag).
std::optional<int> parse_options(int argc, char** argv, Options& o) {
  CLI::App app{
      "mbasic-loopback: the encoder and decoder on 127.0.0.1 (through an impairment proxy when asked), measured",
      "mbasic-loopback"};
  app.set_version_flag("--version", std::string("mbasic-loopback ") + mbasic::kVersion);
  app.add_option("--frames", o.frames, "frames to capture")->check(CLI::Range(10L, 1000000L));
  app.add_option("--fps", o.fps, "the encoder's frame rate (a higher one compresses a long outage in datagrams)")
      ->check(CLI::Range(1.0, 240.0));
  app.add_option("--first-sequence", o.first_sequence,
                 "the stream's first extended sequence number (to cross the 16-bit rollover)");
  app.add_option("--source", o.source,
                 "the encoder's source (default synthetic:talk; the truth needs a synthetic one)");
  app.add_flag("--cluttered", o.cluttered, "synthetic camera: a cluttered background");
  app.add_option("--noise", o.noise, "synthetic camera: sensor noise sigma")->check(CLI::Range(0.0, 64.0));
  app.add_option("--head-model", o.head_model,
                 "the decoder's head (makehuman, cgal; default: the decoder's, makehuman)")
      ->check(CLI::IsMember({"cgal", "makehuman"}));
  app.add_option("--camera-head", o.camera_head,
                 "the head the synthetic camera films (makehuman, cgal; default: the encoder's, makehuman)")
      ->check(CLI::IsMember({"cgal", "makehuman"}));
  app.add_option("--loss", o.loss, "packet loss probability")->check(CLI::Range(0.0, 0.95));
  app.add_option("--burst-ms", o.burst_ms, "mean loss burst (Gilbert-Elliott), ms")->check(CLI::Range(0.0, 10000.0));
  app.add_option("--reorder", o.reorder, "probability a packet is held back behind the next")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--duplicate", o.duplicate, "probability a packet is sent twice")->check(CLI::Range(0.0, 1.0));
  app.add_option("--jitter-ms", o.jitter_ms, "random extra delay, uniform 0..MS")->check(CLI::Range(0.0, 2000.0));
  app.add_option("--outage-at", o.outage_at_s, "an outage this many seconds after the stream's first datagram")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--outage-ms", o.outage_ms, "the outage's length (up to an hour)")->check(CLI::Range(0.0, 3600000.0));
  app.add_option("--outage-datagrams", o.outage_datagrams, "the outage's length in datagrams (instead of --outage-ms)")
      ->check(CLI::Range(1L, 100000000L));
  app.add_option(
         "--forge", o.forge,
         "forged datagrams after each genuine one (bad tag, another key, large jump, replay, an earlier session, a spoofed source)")
      ->check(CLI::Range(0, 100));
  app.add_flag("--smooth", o.smooth, "the encoder smooths the points (One Euro filter)");
  app.add_option(
         "--extractor", o.extractor,
         "the encoder's analyzer: pfpe, pfpe-paper, mesh, mesh-plain, dlib, pfpe+dlib, or truth (the camera's true points)")
      ->check(CLI::IsMember({"pfpe", "pfpe-paper", "mesh", "mesh-plain", "dlib", "pfpe+dlib", "truth"}));
  app.add_option("--seed", o.seed, "seed of the proxy and the synthetic camera");
  app.add_option("--render", o.render, "none | offscreen | window")
      ->check(CLI::IsMember({"none", "offscreen", "window"}));
  app.add_option("--render-mode", o.render_mode, "the decoder's --render-mode (default its own, phong)")
      ->check(CLI::IsMember({"wireframe", "flat", "gouraud", "phong", "textured"}));
  app.add_option("--view", o.view, "the decoder's --view: framed (its default) | camera (the encoder's view)")
      ->check(CLI::IsMember({"framed", "camera"}));
  app.add_option("--profile", o.profile,
                 "the encoder's point profile: 0 (the 22 and the chin) or 1 (and the lip contour)")
      ->check(CLI::IsMember({"0", "1"}));
  app.add_option("--eyes", o.eyes, "the encoder's --eyes: off (its default), on or auto")
      ->check(CLI::IsMember({"auto", "on", "off"}));
  app.add_option("--rate-kbps", o.rate_kbps, "the encoder's --rate-kbps (0: off)")->check(CLI::Range(0.0, 1000.0));
  app.add_option("--tag-bits", o.tag_bits, "the encoder's --tag-bits: 128 or 80")->check(CLI::IsMember({128, 80}));
  app.add_option("--quant", o.quant, "the encoder's --quant (px)")->check(CLI::Range(1.0 / 64, 255.0 / 64));
  app.add_option("--rd-lambda", o.rd_lambda, "the encoder's --rd-lambda")->check(CLI::Range(0.0, 100.0));
  app.add_option("--codec-version", o.codec_version, "the encoder's --codec-version: 1 or 2")
      ->check(CLI::IsMember({1u, 2u}));
  app.add_option("--frames-per-packet", o.frames_per_packet, "the encoder's --frames-per-packet (1..8)")
      ->check(CLI::Range(1, 8));
  app.add_flag("--via-proxy", o.via_proxy,
               "the media through the proxy even on a clean link (by default only with an impairment)");
  app.add_flag("--json", o.json, "JSON only (the default prints JSON too, plus progress on stderr)");
  app.add_option("--keep", o.keep_dir, "keep the run's files (logs, truth, parameters) in DIR");
  app.add_option("--demo", o.demo_dir,
                 "write DIR/demo.avi and stills: the synthetic camera's run as camera + points | wireframe + muscles | "
                 "Gouraud | textured; a file's as camera + points | textured | phong (with --judge, DIR/signals.png)");
  app.add_option("--video", o.video, "the decoder's rendered frames as a video file");
  app.add_option("--judge", o.judge,
                 "a file source's display judged by a second tracker too: dlib (its 68 points; refused beside a "
                 "dlib-based --extractor)")
      ->check(CLI::IsMember({"dlib"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  // A real source: the learned tracker, the speaker's own face in the camera's view, unless told.
  if (o.file_source()) {
    if (app.count("--extractor") == 0) o.extractor = "mesh";
    if (o.render_mode.empty()) o.render_mode = "textured";
    if (o.view.empty()) o.view = "camera";
    if (o.extractor == "truth") {
      std::fprintf(stderr, "mbasic-loopback: --extractor truth needs a synthetic source\n");
      return 2;
    }
  }
  if (!o.judge.empty() && !o.measure_display()) {
    std::fprintf(stderr, "mbasic-loopback: --judge needs a file source and a display (--render offscreen)\n");
    return 2;
  }
  if (!o.judge.empty() && o.extractor.find("dlib") != std::string::npos) {
    std::fprintf(stderr, "mbasic-loopback: --judge dlib judges a system that runs no dlib (--extractor %s)\n",
                 o.extractor.c_str());
    return 2;
  }
  return std::nullopt;
}

// A fresh pre-shared key: the session is authenticated and sealed as on a LAN.
void write_key(const fs::path& path) {
  std::mt19937_64 rng(std::random_device{}());
  std::ofstream key(path);
  for (int i = 0; i < 4; ++i) {
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(rng()));
    key << hex;
  }
  key << "\n";
  key.close();
  fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
}

// The two daemons' command lines: the encoder's truth and the decoder's parameters go to
// the run's folder, the media through the proxy when it has something to do.
struct PairPorts {
  std::uint16_t control = 0, proxy = 0, decoder = 0;
};
std::pair<std::vector<std::string>, std::vector<std::string>> daemon_arguments(const Options& o, const fs::path& dir,
                                                                               const PairPorts& ports) {
  const fs::path self = fs::canonical("/proc/self/exe").parent_path();
  const std::string encoder_bin = (self / "mbasic-encoder").string(), decoder_bin = (self / "mbasic-decoder").string();
  const std::uint16_t control_port = ports.control, proxy_port = ports.proxy, decoder_port = ports.decoder;
  const std::string key = (dir / "psk.key").string();
  std::vector<std::string> enc = {encoder_bin,
                                  "--source",
                                  o.source,
                                  "--frames",
                                  std::to_string(o.frames),
                                  "--control",
                                  "127.0.0.1:" + std::to_string(control_port),
                                  "--key",
                                  key,
                                  "--wait-decoders",
                                  "1",
                                  "--truth-out",
                                  (dir / "truth.jsonl").string(),
                                  "--seed",
                                  std::to_string(o.seed),
                                  "--stats-interval",
                                  "0",
                                  "--extractor",
                                  o.extractor};
  if (o.fps != 30) enc.insert(enc.end(), {"--fps", std::to_string(o.fps)});
  if (o.first_sequence) enc.insert(enc.end(), {"--first-sequence", std::to_string(*o.first_sequence)});
  if (o.cluttered) enc.push_back("--cluttered");
  if (o.smooth) enc.push_back("--smooth");
  if (o.profile != "0") enc.insert(enc.end(), {"--profile", o.profile});
  if (!o.eyes.empty()) enc.insert(enc.end(), {"--eyes", o.eyes});
  if (o.rate_kbps > 0) enc.insert(enc.end(), {"--rate-kbps", std::to_string(o.rate_kbps)});
  if (o.tag_bits != 128) enc.insert(enc.end(), {"--tag-bits", std::to_string(o.tag_bits)});
  if (o.quant) enc.insert(enc.end(), {"--quant", std::to_string(*o.quant)});
  if (o.rd_lambda) enc.insert(enc.end(), {"--rd-lambda", std::to_string(*o.rd_lambda)});
  if (o.codec_version) enc.insert(enc.end(), {"--codec-version", std::to_string(o.codec_version)});
  if (o.frames_per_packet != 1) enc.insert(enc.end(), {"--frames-per-packet", std::to_string(o.frames_per_packet)});
  if (o.noise > 0) enc.insert(enc.end(), {"--noise", std::to_string(o.noise)});
  if (!o.camera_head.empty()) enc.insert(enc.end(), {"--synthetic-head", o.camera_head});
  std::vector<std::string> dec = {decoder_bin,
                                  "--connect",
                                  "127.0.0.1:" + std::to_string(control_port),
                                  "--key",
                                  key,
                                  "--listen",
                                  "127.0.0.1:" + std::to_string(decoder_port),
                                  "--advertise-media-port",
                                  std::to_string(o.proxied() ? proxy_port : decoder_port),
                                  "--render",
                                  o.render,
                                  "--params-out",
                                  (dir / "params.jsonl").string(),
                                  "--stats-interval",
                                  "0"};
  if (!o.video.empty()) dec.insert(dec.end(), {"--record-video", o.video});
  if (!o.head_model.empty()) dec.insert(dec.end(), {"--head-model", o.head_model});
  if (!o.render_mode.empty()) dec.insert(dec.end(), {"--render-mode", o.render_mode});
  if (!o.view.empty()) dec.insert(dec.end(), {"--view", o.view});
  // A file source is measured by what the display shows of each frame (file_fidelity).
  if (o.measure_display()) dec.insert(dec.end(), {"--frames-dir", (dir / "rendered").string()});
  if (o.fps != 30) dec.insert(dec.end(), {"--fps", std::to_string(o.fps)});
  return {enc, dec};
}

// Runs the pair to its end (or a deadline): the encoder first, the decoder once the encoder
// listens, the proxy's io_context turning meanwhile. 0, or the exit code of the harness.
int run_pair(const Options& o, const fs::path& dir, const std::vector<std::string>& enc,
             const std::vector<std::string>& dec, asio::io_context& io) {
  const std::string& encoder_bin = enc.front();
  mbasic::testing::Process encoder_process(enc.front(), std::vector<std::string>(enc.begin() + 1, enc.end()), {},
                                           (dir / "encoder.log").string());
  if (!encoder_process.started()) {
    std::fprintf(stderr, "mbasic-loopback: cannot start %s\n", encoder_bin.c_str());
    return 7;
  }
  // The decoder once the encoder listens: it calibrates on its first frames before it opens
  // its control port (seconds when it finds no face at once), and its log says when.
  if (!encoder_process.wait_for_err("control on ", std::chrono::seconds(60))) {
    if (const auto code = encoder_process.poll()) {
      std::fprintf(stderr, "mbasic-loopback: the encoder exited (%d) before it listened (log in %s)\n", *code,
                   dir.c_str());
      return 1;
    }
  }
  mbasic::testing::Process decoder_process(dec.front(), std::vector<std::string>(dec.begin() + 1, dec.end()), {},
                                           (dir / "decoder.log").string());
  // run_for returns at once when the io_context has no work (no proxy on a clean link): the
  // guard makes it wait its 10 ms, so the harness does not spin a core the pair needs.
  auto keep_waiting = asio::make_work_guard(io);
  const auto deadline = Clock::now() + std::chrono::seconds(static_cast<long>(o.frames / o.fps * 3 + 60));
  std::optional<int> enc_status, dec_status;
  while ((!enc_status || !dec_status) && Clock::now() < deadline) {
    io.run_for(std::chrono::milliseconds(10));
    if (!enc_status) enc_status = encoder_process.poll();
    if (!dec_status) dec_status = decoder_process.poll();
  }
  for (auto* p : {&encoder_process, &decoder_process})
    if (!p->poll()) p->signal(SIGTERM);
  enc_status = encoder_process.wait().exit_code;
  dec_status = decoder_process.wait().exit_code;
  if (*enc_status != 0 || *dec_status != 0) {
    std::fprintf(stderr, "mbasic-loopback: encoder exit %d, decoder exit %d (logs in %s)\n", *enc_status, *dec_status,
                 dir.c_str());
    return 1;
  }
  return 0;
}

// The truth's blinks (a run of frames with a lid at 0.9 or more) and those the decoder shows
// (its lid at 0.5 or more within two frames of the run).
nlohmann::json blinks_shown(const std::vector<double>& truth, const std::vector<double>& decoded) {
  constexpr double kShut = 0.9, kShown = 0.5;
  constexpr std::size_t kWithin = 2;
  int events = 0, shown = 0;
  for (std::size_t i = 0; i < truth.size();) {
    if (truth[i] < kShut) {
      ++i;
      continue;
    }
    std::size_t end = i;
    while (end < truth.size() && truth[end] >= kShut) ++end;
    ++events;
    bool seen = false;
    for (std::size_t k = i >= kWithin ? i - kWithin : 0; k < std::min(decoded.size(), end + kWithin); ++k)
      seen = seen || decoded[k] >= kShown;
    shown += seen ? 1 : 0;
    i = end;
  }
  return {{"truth_events", events}, {"shown", shown}};
}

// Per frame, against the truth and the encoder's line: the samples the measures summarise.
struct Samples {
  nlohmann::json enc_summary, dec_summary;
  std::vector<double> fp_err, rot_err, param_sq, lid_sq, lid_truth, lid_decoded, vertex_err, lat_params, lat_render,
      lat_encoder, lat_decoder, lat_transport, lat_reconstruct, lat_draw;
  std::vector<std::array<double, 2>> gaze_truth, gaze_decoded;  // yaw, pitch (degrees)
  std::size_t gaze_shown = 0;
  std::uint64_t key_frames = 0, key_frames_agree = 0,
                frames_agree = 0;  // frames_agree: every decoded frame whose state hash is the encoder's
  std::int64_t recovered_us = -1;  // outage end to the first frame decoded exactly
};

Samples collect_samples(const std::vector<nlohmann::json>& truth, const std::vector<nlohmann::json>& decoded,
                        const std::optional<Proxy>& proxy, const mbasic::FaceModel& face) {
  const auto moving = mbasic::moving_skin_vertices(face);
  std::map<std::uint32_t, const nlohmann::json*> by_ts;
  Samples x;
  nlohmann::json &enc_summary = x.enc_summary, &dec_summary = x.dec_summary;
  for (const auto& t : truth)
    if (t.value("kind", "") == "summary") enc_summary = t;
    else by_ts[t.at("ts90k").get<std::uint32_t>()] = &t;
  auto &fp_err = x.fp_err, &rot_err = x.rot_err, &param_sq = x.param_sq, &lat_params = x.lat_params,
       &lat_render = x.lat_render, &lat_encoder = x.lat_encoder, &lat_decoder = x.lat_decoder,
       &lat_transport = x.lat_transport, &lat_reconstruct = x.lat_reconstruct, &lat_draw = x.lat_draw;
  for (const auto& d : decoded) {
    const std::string kind = d.value("kind", "");
    if (kind == "summary") {
      dec_summary = d;
      continue;
    }
    auto it = by_ts.find(d.at("ts90k").get<std::uint32_t>());
    if (it == by_ts.end()) continue;
    const nlohmann::json& t = *it->second;
    if (kind == "render") {
      // Latency is for frames showing new parameters; a held face repeats an old capture.
      if (!d.value("fresh", true)) continue;
      lat_render.push_back((d.at("rendered_us").get<std::int64_t>() - t.at("capture_us").get<std::int64_t>()) / 1000.0);
      lat_draw.push_back((d.at("rendered_us").get<std::int64_t>() - d.at("params_ready_us").get<std::int64_t>()) /
                         1000.0);
      continue;
    }
    lat_params.push_back((d.at("ready_us").get<std::int64_t>() - t.at("capture_us").get<std::int64_t>()) / 1000.0);
    // Where the time goes: capture to the datagram sent (analysis, coding, sealing), and from
    // there to parameters ready (transport, jitter buffer, pose and inversion).
    if (t.contains("sent_us")) {
      lat_encoder.push_back((t.at("sent_us").get<std::int64_t>() - t.at("capture_us").get<std::int64_t>()) / 1000.0);
      lat_decoder.push_back((d.at("ready_us").get<std::int64_t>() - t.at("sent_us").get<std::int64_t>()) / 1000.0);
      // ... split at the datagram's arrival: the network; then the jitter buffer (a wait only
      // after a gap), opening, decoding, pose and inversion.
      lat_transport.push_back((d.at("recv_us").get<std::int64_t>() - t.at("sent_us").get<std::int64_t>()) / 1000.0);
      lat_reconstruct.push_back((d.at("ready_us").get<std::int64_t>() - d.at("recv_us").get<std::int64_t>()) / 1000.0);
    }
    const bool exact = t.contains("state_hash") && t.at("state_hash") == d.at("state_hash");
    x.frames_agree += exact ? 1 : 0;
    if (d.value("key", false)) {
      ++x.key_frames;
      x.key_frames_agree += exact ? 1 : 0;
    }
    if (proxy && proxy->outage_started() && x.recovered_us < 0 && exact &&
        d.at("ready_us").get<std::int64_t>() > proxy->outage_end_us())
      x.recovered_us = d.at("ready_us").get<std::int64_t>() - proxy->outage_end_us();
    if (!t.contains("truth")) continue;
    const auto& tp = t.at("truth").at("points");
    for (auto p = d.at("points").begin(); p != d.at("points").end(); ++p)
      if (tp.contains(p.key()))
        fp_err.push_back(std::hypot(p.value()[0].get<double>() - tp[p.key()][0].get<double>(),
                                    p.value()[1].get<double>() - tp[p.key()][1].get<double>()));
    rot_err.push_back(rotation_error_deg(pose_of(d.at("pose")), pose_of(t.at("truth").at("pose"))));
    mbasic::SynthesisParams decoded_params, true_params;
    for (const auto& row : mbasic::param_table()) {
      const std::string n(row.name);
      decoded_params[row.id] = d.at("params").at(n).get<double>();
      true_params[row.id] = t.at("truth").at("params").at(n).get<double>();
      const double e = decoded_params[row.id] - true_params[row.id];
      if (mbasic::index(row.id) < mbasic::kPaperParamCount) param_sq.push_back(e * e);  // the paper's 20
    }
    const double lid_e = mbasic::lid_rmse(decoded_params, true_params);
    x.lid_sq.push_back(lid_e * lid_e);
    x.lid_truth.push_back(std::max(true_params[mbasic::Param::lid_r], true_params[mbasic::Param::lid_l]));
    x.lid_decoded.push_back(std::max(decoded_params[mbasic::Param::lid_r], decoded_params[mbasic::Param::lid_l]));
    // The gaze the decoder shows against the camera's (frames with both).
    if (t.at("truth").contains("gaze")) {
      const auto& tg = t.at("truth").at("gaze");
      x.gaze_truth.push_back({tg.at("yaw").get<double>(), tg.at("pitch").get<double>()});
      const auto g = d.find("gaze");
      x.gaze_decoded.push_back(g == d.end()
                                   ? std::array<double, 2>{0.0, 0.0}
                                   : std::array<double, 2>{g->at("yaw").get<double>(), g->at("pitch").get<double>()});
      x.gaze_shown += g != d.end();
    }
    // On the decoder's head: what the viewer sees of a wrong mix of parameters.
    mbasic::append_vertex_errors(face, moving, decoded_params, true_params, x.vertex_err);
  }
  return x;
}

// The decoded gaze against the truth's: per axis the correlation and the RMSE (degrees), over
// the frames the truth has; a frame the decoder showed no gaze for counts as looking ahead.
nlohmann::json gaze_measures(const Samples& x) {
  if (x.gaze_truth.empty()) return nullptr;
  nlohmann::json out = {{"frames", x.gaze_truth.size()}, {"shown", x.gaze_shown}};
  const char* names[2] = {"yaw", "pitch"};
  for (int a = 0; a < 2; ++a) {
    std::vector<double> t, d;
    double sq = 0;
    for (std::size_t i = 0; i < x.gaze_truth.size(); ++i) {
      t.push_back(x.gaze_truth[i][a]);
      d.push_back(x.gaze_decoded[i][a]);
      sq += (d.back() - t.back()) * (d.back() - t.back());
    }
    const double r = mbasic::testing::pearson(t, d);
    out[names[a]] = {{"r", std::isfinite(r) ? nlohmann::json(r) : nlohmann::json(nullptr)},
                     {"rmse_deg", std::sqrt(sq / x.gaze_truth.size())}};
  }
  return out;
}

// The run's measures against the truth, and what the proxy did: the JSON it prints.
nlohmann::json measure(const Options& o, const std::vector<nlohmann::json>& truth,
                       const std::vector<nlohmann::json>& decoded, const std::optional<Proxy>& proxy,
                       const mbasic::FaceModel& face) {
  const Samples x = collect_samples(truth, decoded, proxy, face);
  const nlohmann::json &enc_summary = x.enc_summary, &dec_summary = x.dec_summary;
  const auto &fp_err = x.fp_err, &rot_err = x.rot_err, &param_sq = x.param_sq, &lat_params = x.lat_params,
             &lat_render = x.lat_render, &lat_encoder = x.lat_encoder, &lat_decoder = x.lat_decoder,
             &lat_transport = x.lat_transport, &lat_reconstruct = x.lat_reconstruct, &lat_draw = x.lat_draw;
  double fp_mean = 0, sq = 0;
  for (double v : fp_err) fp_mean += v;
  for (double v : param_sq) sq += v;
  double lid_sq_sum = 0;
  for (double v : x.lid_sq) lid_sq_sum += v;
  const double seconds = enc_summary.value("seconds", 1.0);
  // Rates per second of the stream (its frames at the source's rate), not of the run: a run
  // that falls behind real time would read low otherwise.
  const double fps = enc_summary.value("fps", 0.0);
  const double stream_seconds =
      fps > 0 && enc_summary.value("captured", 0) > 0 ? enc_summary.value("captured", 0) / fps : seconds;
  return {{"frames",
           {{"captured", enc_summary.value("captured", 0)},
            {"analyzed", enc_summary.value("analyzed", 0)},
            {"by_fallback", enc_summary.value("by_fallback", 0)},
            {"sent", enc_summary.value("sent", 0)},
            {"datagrams", enc_summary.value("datagrams", 0)},
            {"decoded", dec_summary.value("decoded", 0)},
            {"rendered", dec_summary.value("rendered", 0)}}},
          {"payload_kbps", enc_summary.value("payload_bytes", 0) * 8.0 / stream_seconds / 1000},
          // One wire definition (the protocol bench's too): each datagram (RTP header, payload,
          // tag) and the UDP/IPv4 headers it travels in; rtp_kbps without the latter.
          {"wire_kbps", (enc_summary.value("wire_bytes", 0) + kUdpIpv4Bytes * enc_summary.value("datagrams", 0)) * 8.0 /
                            stream_seconds / 1000},
          {"rtp_kbps", enc_summary.value("wire_bytes", 0) * 8.0 / stream_seconds / 1000},
          {"fp_err_px_mean", fp_err.empty() ? nlohmann::json(nullptr) : nlohmann::json(fp_mean / fp_err.size())},
          {"rot_err_deg_median", rot_err.empty() ? nlohmann::json(nullptr) : nlohmann::json(percentile(rot_err, 0.5))},
          {"param_rmse", param_sq.empty() ? nlohmann::json(nullptr) : nlohmann::json(std::sqrt(sq / param_sq.size()))},
          {"lid_param_rmse",
           x.lid_sq.empty() ? nlohmann::json(nullptr) : nlohmann::json(std::sqrt(lid_sq_sum / x.lid_sq.size()))},
          {"blinks", blinks_shown(x.lid_truth, x.lid_decoded)},
          {"gaze", gaze_measures(x)},
          {"vertex_error_mm_median",
           x.vertex_err.empty() ? nlohmann::json(nullptr) : nlohmann::json(percentile(x.vertex_err, 0.5))},
          {"vertex_error_mm_p95",
           x.vertex_err.empty() ? nlohmann::json(nullptr) : nlohmann::json(percentile(x.vertex_err, 0.95))},
          {"latency_ms",
           {{"params_p50", percentile(lat_params, 0.5)},
            {"params_p99", percentile(lat_params, 0.99)},
            {"render_p50", percentile(lat_render, 0.5)},
            {"render_p99", percentile(lat_render, 0.99)},
            {"capture_to_sent_p50", percentile(lat_encoder, 0.5)},
            {"capture_to_sent_p99", percentile(lat_encoder, 0.99)},
            {"sent_to_params_p50", percentile(lat_decoder, 0.5)},
            {"sent_to_params_p99", percentile(lat_decoder, 0.99)},
            {"sent_to_received_p50", percentile(lat_transport, 0.5)},
            {"sent_to_received_p99", percentile(lat_transport, 0.99)},
            {"received_to_params_p50", percentile(lat_reconstruct, 0.5)},
            {"received_to_params_p99", percentile(lat_reconstruct, 0.99)},
            {"params_to_rendered_p50", percentile(lat_draw, 0.5)},
            {"params_to_rendered_p99", percentile(lat_draw, 0.99)}}},
          {"packets",
           {{"via_proxy", proxy.has_value()},
            {"proxy_in", proxy ? proxy->in : 0},
            {"proxy_dropped", proxy ? proxy->dropped + proxy->outage_dropped : 0},
            {"proxy_outage_dropped", proxy ? proxy->outage_dropped : 0},
            {"proxy_duplicated", proxy ? proxy->duplicated : 0},
            {"proxy_reordered", proxy ? proxy->reordered : 0},
            {"proxy_forged", proxy ? proxy->forged : 0},
            {"lost", dec_summary.value("lost", 0)},
            {"late", dec_summary.value("late", 0)},
            {"duplicate", dec_summary.value("duplicate", 0)},
            {"rejected", dec_summary.value("rejected", 0)}}},
          {"key_frames_decoded", x.key_frames},
          {"key_frames_state_equal", x.key_frames_agree},
          {"frames_state_equal", x.frames_agree},
          {"recovery_ms", x.recovered_us < 0 ? nlohmann::json(nullptr) : nlohmann::json(x.recovered_us / 1000.0)},
          {"seconds", seconds},
          {"stream_seconds", stream_seconds},
          {"impairment",
           {{"loss", o.loss},
            {"burst_ms", o.burst_ms},
            {"reorder", o.reorder},
            {"duplicate", o.duplicate},
            {"jitter_ms", o.jitter_ms},
            {"outage_at_s", o.outage_at_s},
            {"outage_ms", o.outage_ms},
            {"outage_datagrams", o.outage_datagrams},
            {"seed", o.seed}}},
          {"authenticated", true},
          {"source", o.source},
          {"extractor", o.extractor},
          {"profile", std::stoi(o.profile)},
          {"rate_kbps_target", o.rate_kbps},
          {"tag_bits", o.tag_bits},
          {"quant_px", o.quant ? nlohmann::json(*o.quant) : nlohmann::json("default")},
          {"rd_lambda", o.rd_lambda ? nlohmann::json(*o.rd_lambda) : nlohmann::json("default")},
          {"codec_version", o.codec_version ? nlohmann::json(o.codec_version) : nlohmann::json("default")},
          {"frames_per_packet", o.frames_per_packet}};
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (const auto done = parse_options(argc, argv, o)) return *done;
  const fs::path dir = o.keep_dir.empty()
                           ? fs::temp_directory_path() / ("mbasic-loopback-" + std::to_string(::getpid()))
                           : fs::path(o.keep_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    std::fprintf(stderr, "mbasic-loopback: cannot create %s\n", dir.c_str());
    return 6;
  }
  write_key(dir / "psk.key");
  asio::io_context io;
  const PairPorts ports{mbasic::testing::free_udp_port(), mbasic::testing::free_udp_port(),
                        mbasic::testing::free_udp_port()};
  const auto [enc, dec] = daemon_arguments(o, dir, ports);
  std::optional<Proxy> proxy;
  if (o.proxied()) {
    auto psk = mbasic::protocol::load_key_file((dir / "psk.key").string());
    proxy.emplace(io, ports.proxy, ports.decoder, o, psk ? std::optional(*psk) : std::nullopt);
  }
  if (const int failed = run_pair(o, dir, enc, dec, io)) return failed;
  const auto truth = read_lines((dir / "truth.jsonl").string());
  const auto decoded = read_lines((dir / "params.jsonl").string());
  // The decoder's head, for the vertex error.
  auto head = mbasic::load_head_option(o.head_model, "");
  if (!head) {
    std::fprintf(stderr, "mbasic-loopback: %s\n", head.error().message.c_str());
    return 4;
  }
  const mbasic::FaceModel face(*head);
  nlohmann::json out = measure(o, truth, decoded, proxy, face);
  if (o.file_source() && !o.measure_display()) {
    // The bitrate and the codec's figures of a real clip need no display.
    std::fprintf(stderr, "mbasic-loopback: --render none: the display's measures (fidelity) are skipped\n");
    out["fidelity"] = {{"skipped", "--render none: nothing was drawn to measure"}};
  }
  if (o.measure_display()) {
    mbasic::loopback::FileFidelityInput fi;
    fi.video = o.source.substr(5);
    fi.rendered_dir = (dir / "rendered").string();
    fi.truth = truth;
    fi.decoded = decoded;
    fi.judge = !o.judge.empty();
    if (fi.judge && !o.demo_dir.empty()) {
      fs::create_directories(o.demo_dir, ec);
      fi.plot_path = o.demo_dir + "/signals.png";
    }
    auto f = mbasic::loopback::file_fidelity(fi);
    if (!f) {
      std::fprintf(stderr, "mbasic-loopback: %s\n", f.error().message.c_str());
      return 6;
    }
    out["fidelity"] = *f;
  }
  if (!o.demo_dir.empty()) {
    mbasic::loopback::DemoInput di;
    di.out_dir = o.demo_dir;
    const auto colon = o.source.find(':');
    di.camera.script = colon == std::string::npos ? "talk" : o.source.substr(colon + 1);
    di.camera.seed = o.seed;
    di.camera.cluttered_background = o.cluttered;
    di.camera.noise_sigma = o.noise;
    di.camera.head = o.camera_head;
    di.decoder_head = o.head_model;
    di.truth = truth;
    di.decoded = decoded;
    mbasic::loopback::FileDemoInput fd{o.head_model, o.demo_dir, o.file_source() ? o.source.substr(5) : "", truth,
                                       decoded};
    auto demo = o.file_source() ? mbasic::loopback::compose_file_demo(fd) : mbasic::loopback::compose_demo(di);
    if (!demo) {
      std::fprintf(stderr, "mbasic-loopback: demo: %s\n", demo.error().message.c_str());
      return 6;
    }
    out["demo"] = *demo;
    std::ofstream(o.demo_dir + "/summary.json") << out.dump(2) << "\n";
  }
  std::printf("%s\n", out.dump(o.json ? -1 : 2).c_str());
  if (o.keep_dir.empty()) fs::remove_all(dir, ec);
  return 0;
}
