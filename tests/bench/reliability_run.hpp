#pragma once
// The daemons run directly by a reliability scenario: a folder with a key (mode 600), the
// command lines, the JSON lines they write (the encoder's --truth-out, the decoders'
// --params-out), and what the scenario reads from them: when the output was exact again,
// latencies, a process's memory and descriptors.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "free_port.hpp"
#include "process.hpp"
#include "reliability.hpp"

namespace mbasic::bench::reliability {

namespace fs = std::filesystem;

inline std::int64_t now_us() {
  // The daemons' clock (steady, system-wide): their stamps and the scenario's compare.
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

inline void sleep_ms(double ms) {
  std::this_thread::sleep_for(std::chrono::microseconds(static_cast<std::int64_t>(ms * 1000)));
}

class Run {
 public:
  explicit Run(const std::string& name) : dir_(testing::scratch_dir() / name), port_(testing::free_tcp_port()) {
    fs::create_directories(dir_);
    key_ = (dir_ / "psk.key").string();
    std::ofstream(key_) << "5eb3f1c0a9d84e27b6c15f0e3a7d92c48e1b6f5a0c3d7e29b4a8f6c1d0e5b7a3\n";
    fs::permissions(key_, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  }
  const fs::path& dir() const { return dir_; }
  std::string control() const { return "127.0.0.1:" + std::to_string(port_); }
  std::uint16_t port() const { return port_; }
  const std::string& key_file() const { return key_; }
  fs::path truth(const std::string& name) const { return dir_ / (name + ".truth.jsonl"); }
  fs::path params(const std::string& name) const { return dir_ / (name + ".params.jsonl"); }
  fs::path log(const std::string& name) const { return dir_ / (name + ".log"); }

  // An encoder `name` of the synthetic camera's talk script at 30 fps, keyed, sending the
  // camera's true points (the faults here are not the analyzer's).
  testing::Process* encoder(const std::string& name, int frames, std::vector<std::string> extra = {},
                            std::vector<std::string> env = {}) {
    std::vector<std::string> args = {
        "--frames", std::to_string(frames), "--control",          control(),          "--key",
        key_,       "--truth-out",          truth(name).string(), "--stats-interval", "0"};
    if (std::find(extra.begin(), extra.end(), "--source") == extra.end())
      args.insert(args.end(), {"--source", "synthetic:talk", "--extractor", "truth"});
    args.insert(args.end(), extra.begin(), extra.end());
    return start(name, "mbasic-encoder", args, env);
  }
  testing::Process* decoder(const std::string& name, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"--connect",           control(),          "--key", key_, "--params-out",
                                     params(name).string(), "--stats-interval", "0"};
    if (std::find(extra.begin(), extra.end(), "--render") == extra.end()) args.insert(args.end(), {"--render", "none"});
    args.insert(args.end(), extra.begin(), extra.end());
    return start(name, "mbasic-decoder", args, {});
  }
  testing::Process* start(const std::string& name, const std::string& bin, const std::vector<std::string>& args,
                          const std::vector<std::string>& env) {
    processes_.push_back(std::make_unique<testing::Process>((bin_dir() / bin).string(), args, env, log(name).string()));
    return processes_.back().get();
  }

 private:
  fs::path dir_;
  std::uint16_t port_;
  std::string key_;
  std::vector<std::unique_ptr<testing::Process>> processes_;  // killed with the run if still there
};

inline std::vector<nlohmann::json> read_lines(const fs::path& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded()) out.push_back(std::move(j));
  }
  return out;
}

// The encoders' frames by RTP timestamp (the capture time: unique across restarts).
struct SentFrame {
  std::int64_t capture_us = 0;
  std::uint64_t state_hash = 0;
};
using SentFrames = std::map<std::uint32_t, SentFrame>;
// A frame's line of --truth-out that went out (the summary line has a count called "sent").
inline bool sent_frame(const nlohmann::json& t) {
  return t.contains("ts90k") && t.value("kind", "") != "summary" && t["sent"].is_boolean() && t["sent"].get<bool>();
}
inline void add_sent(SentFrames& frames, const fs::path& truth) {
  for (const auto& t : read_lines(truth))
    if (sent_frame(t))
      frames[t.at("ts90k").get<std::uint32_t>()] = {t.at("capture_us").get<std::int64_t>(),
                                                    t.at("state_hash").get<std::uint64_t>()};
}

// A decoder's frames joined with the encoders': when ready, exact or not, the latency.
struct DecodedFrame {
  std::int64_t ready_us = 0, capture_us = 0;
  bool exact = false;
  double latency_ms() const { return (ready_us - capture_us) / 1000.0; }
};
inline std::vector<DecodedFrame> decoded(const fs::path& params, const SentFrames& sent) {
  std::vector<DecodedFrame> out;
  for (const auto& d : read_lines(params)) {
    if (d.value("kind", "") != "params") continue;
    const auto it = sent.find(d.at("ts90k").get<std::uint32_t>());
    if (it == sent.end()) continue;
    out.push_back({d.at("ready_us").get<std::int64_t>(), it->second.capture_us,
                   it->second.state_hash == d.at("state_hash").get<std::uint64_t>()});
  }
  return out;
}

// A pair's end: both waited for, the encoder's sent frames and the decoder's joined to them.
struct PairOutcome {
  testing::ProcessOutcome encoder, decoder;
  SentFrames sent;
  std::vector<DecodedFrame> frames;
};
// A decoder with --reconnect (`reconnecting`) would wait for the encoder's next session: the
// encoder's Bye ends its part, and SIGTERM the rest.
inline PairOutcome finish(const Run& run, testing::Process& encoder, const std::string& encoder_name,
                          testing::Process& decoder, const std::string& decoder_name, bool reconnecting = false) {
  PairOutcome out;
  out.encoder = encoder.wait();
  if (reconnecting) {
    decoder.wait_for_err("peer said bye", std::chrono::seconds(5));
    decoder.signal(SIGTERM);
  }
  out.decoder = decoder.wait();
  add_sent(out.sent, run.truth(encoder_name));
  out.frames = decoded(run.params(decoder_name), out.sent);
  return out;
}

// Milliseconds from t0 to the first exact frame decoded after it; nothing if none came.
inline std::optional<double> exact_after(const std::vector<DecodedFrame>& frames, std::int64_t t0_us) {
  for (const auto& f : frames)
    if (f.ready_us >= t0_us && f.exact) return (f.ready_us - t0_us) / 1000.0;
  return std::nullopt;
}

inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

// Latencies of the frames captured in [from_us, to_us).
inline std::vector<double> latencies(const std::vector<DecodedFrame>& frames, std::int64_t from_us,
                                     std::int64_t to_us) {
  std::vector<double> out;
  for (const auto& f : frames)
    if (f.capture_us >= from_us && f.capture_us < to_us) out.push_back(f.latency_ms());
  return out;
}

// A process's resident memory (kB) and open descriptors, from /proc.
struct Footprint {
  long rss_kb = -1, anon_kb = -1, file_kb = -1, fds = -1;  // resident: all, heap and stacks, file-backed
};
inline Footprint footprint(pid_t pid) {
  Footprint f;
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string key; status >> key;) {
    if (key == "VmRSS:") status >> f.rss_kb;
    else if (key == "RssAnon:") status >> f.anon_kb;
    else if (key == "RssFile:") status >> f.file_kb;
  }
  std::error_code ec;
  f.fds = 0;
  for (auto it = fs::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec);
       !ec && it != fs::directory_iterator(); it.increment(ec))
    ++f.fds;
  return f;
}

inline std::size_t count(const std::string& text, const std::string& needle) {
  std::size_t n = 0;
  for (auto at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

// The summary a daemon logs as it ends (its last JSON line on stderr); null if none.
inline nlohmann::json summary_in(const std::string& log) {
  const auto at = log.rfind("{\"");
  if (at == std::string::npos) return nullptr;
  auto j = nlohmann::json::parse(log.substr(at, log.find('\n', at) - at), nullptr, false);
  return j.is_discarded() ? nlohmann::json(nullptr) : j;
}

inline nlohmann::json ms_or_null(const std::optional<double>& ms) {
  return ms ? nlohmann::json(*ms) : nlohmann::json(nullptr);
}

}  // namespace mbasic::bench::reliability
