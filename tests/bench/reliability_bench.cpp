// mbasic-bench reliability: fault scenarios on the real daemons over 127.0.0.1: here those
// through mbasic-loopback (its impairment proxy between them: loss, bursts, outages,
// reordering, duplicates, jitter, forged datagrams) and the daemons' own runs on bad files and
// flags; reliability_daemons.cpp and reliability_control.cpp the daemons run directly.
// One row per scenario: name, injected, result, pass; a failed row fails the run (checks).
// Default: the short versions (about four minutes, ctest bench_reliability_smoke); --long the
// scenarios as docs/benchmarks.md writes them (an outage of two minutes, a ten-minute soak).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "bench.hpp"
#include "free_port.hpp"
#include "process.hpp"
#include "reliability.hpp"

namespace mbasic::bench {

const std::filesystem::path& reliability::bin_dir() {
  static const std::filesystem::path dir = std::filesystem::canonical("/proc/self/exe").parent_path();
  return dir;
}

namespace {

namespace fs = std::filesystem;
using reliability::bin_dir;
using reliability::Row;

// One mbasic-loopback run (--extractor truth: the faults are the transport's; no rendering
// unless the row asks for it); its JSON, or null when it failed (the error in result).
nlohmann::json loopback(std::vector<std::string> args, std::string& error) {
  if (std::find(args.begin(), args.end(), "--render") == args.end()) args.insert(args.end(), {"--render", "none"});
  args.insert(args.end(), {"--extractor", "truth", "--json"});
  const auto r = testing::run_process((bin_dir() / "mbasic-loopback").string(), args);
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  if (r.exit_code != 0 || j.is_discarded()) {
    error = "mbasic-loopback exit " + std::to_string(r.exit_code) + ": " +
            r.err.substr(r.err.size() > 400 ? r.err.size() - 400 : 0);
    return nullptr;
  }
  return j;
}

std::string joined(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) s += (s.empty() ? "" : " ") + a;
  return s;
}

// The figures of a pair run every row reports.
nlohmann::json summary(const nlohmann::json& j) {
  return {{"sent", j["frames"]["sent"]},
          {"decoded", j["frames"]["decoded"]},
          {"rendered", j["frames"]["rendered"]},
          {"key_frames_decoded", j["key_frames_decoded"]},
          {"key_frames_state_equal", j["key_frames_state_equal"]},
          {"recovery_ms", j["recovery_ms"]},
          {"lost", j["packets"]["lost"]},
          {"rejected", j["packets"]["rejected"]},
          {"duplicate", j["packets"]["duplicate"]},
          {"proxy",
           {{"dropped", j["packets"]["proxy_dropped"]},
            {"outage_dropped", j["packets"]["proxy_outage_dropped"]},
            {"duplicated", j["packets"]["proxy_duplicated"]},
            {"reordered", j["packets"]["proxy_reordered"]},
            {"forged", j["packets"]["proxy_forged"]}}}};
}

int as_int(const nlohmann::json& v) { return v.is_number() ? v.get<int>() : -1; }

// Every key frame the decoder decoded left it in the encoder's state (the stream is exact
// again at each key frame), and there were some.
bool exact_at_key_frames(const nlohmann::json& j) {
  return as_int(j["key_frames_decoded"]) > 0 && j["key_frames_state_equal"] == j["key_frames_decoded"];
}

Row pair_row(const std::string& name, const std::vector<std::string>& args,
             const std::function<bool(const nlohmann::json&)>& pass) {
  Row row{name, joined(args), nullptr, false};
  std::string error;
  const auto j = loopback(args, error);
  if (j.is_null()) {
    row.result = {{"error", error}};
    return row;
  }
  row.result = summary(j);
  row.pass = pass(j);
  return row;
}

// A daemon run that must fail with `code` and say `says` on stderr.
Row refusal_row(const std::string& name, const std::string& injected, const std::string& daemon,
                const std::vector<std::string>& args, int code, const std::string& says) {
  const auto r = testing::run_process((bin_dir() / daemon).string(), args);
  Row row{name, injected, nullptr, false};
  // The line that says it (else the first).
  std::string said = r.err.substr(0, r.err.find('\n'));
  if (const auto at = r.err.find(says); at != std::string::npos) {
    const auto begin = r.err.rfind('\n', at), end = r.err.find('\n', at);
    said = r.err.substr(begin == std::string::npos ? 0 : begin + 1,
                        end == std::string::npos ? std::string::npos : end - begin - 1);
  }
  row.result = {{"exit", r.exit_code}, {"stderr", said.substr(0, 200)}};
  row.pass = r.exit_code == code && r.err.find(says) != std::string::npos;
  return row;
}

std::vector<Row> files_and_flags() {
  std::vector<Row> rows;
  const fs::path dir = testing::scratch_dir();
  const fs::path open_key = dir / "open.key", short_key = dir / "short.key", toml = dir / "bad.toml",
                 pcap = dir / "cut.pcap", pcapng = dir / "cut.pcapng";
  std::ofstream(open_key) << std::string(64, 'c') << "\n";
  fs::permissions(open_key, fs::perms::owner_read | fs::perms::owner_write | fs::perms::others_read,
                  fs::perm_options::replace);
  std::ofstream(short_key) << std::string(60, 'c') << "\n";
  fs::permissions(short_key, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  std::ofstream(toml) << "listen = [unterminated\n";
  {
    // A pcap file header and the first 10 bytes of a record header: cut mid-record.
    const unsigned char head[] = {0xd4, 0xc3, 0xb2, 0xa1, 2, 0, 4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff,
                                  0xff, 0,    0,    1,    0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
    std::ofstream(pcap, std::ios::binary).write(reinterpret_cast<const char*>(head), sizeof head);
    // A pcapng section header block (type, length 28, byte-order magic, version 1.0) cut
    // before its section length and trailer.
    const unsigned char shb[] = {0x0a, 0x0d, 0x0d, 0x0a, 28, 0, 0, 0, 0x4d, 0x3c, 0x2b, 0x1a, 1, 0, 0, 0};
    std::ofstream(pcapng, std::ios::binary).write(reinterpret_cast<const char*>(shb), sizeof shb);
  }
  rows.push_back(refusal_row("key_file_open_to_others", "key file mode 0604", "mbasic-decoder",
                             {"--connect", "127.0.0.1:5005", "--key", open_key.string(), "--render", "none"}, 10,
                             "chmod 600"));
  rows.push_back(refusal_row("key_file_wrong_length", "60 hexadecimal digits", "mbasic-encoder",
                             {"--source", "synthetic", "--frames", "3", "--key", short_key.string()}, 10,
                             "64 hexadecimal digits"));
  rows.push_back(refusal_row("bad_toml", "an unterminated array", "mbasic-decoder", {"--config", toml.string()}, 2,
                             "line 1, column"));
  rows.push_back(refusal_row("truncated_pcap", "a pcap cut mid-record", "mbasic-decoder",
                             {"--replay", pcap.string(), "--render", "none", "--replay-fast"}, 12, "cut.pcap"));
  rows.push_back(refusal_row("truncated_pcapng", "a pcapng cut inside its section header", "mbasic-decoder",
                             {"--replay", pcapng.string(), "--render", "none", "--replay-fast"}, 12, "cut.pcapng"));
  // A control port another process holds.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof a;
  std::string port = "0";
  if (fd >= 0 && ::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0 && ::listen(fd, 1) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0)
    port = std::to_string(ntohs(a.sin_port));
  rows.push_back(
      refusal_row("control_port_in_use", "port " + port + " held by another socket", "mbasic-encoder",
                  {"--source", "synthetic", "--frames", "3", "--control", "127.0.0.1:" + port, "--stats-interval", "0"},
                  9, "in use"));
  if (fd >= 0) ::close(fd);
  return rows;
}

// The scenarios through mbasic-loopback's proxy: loss, bursts, outages, reordering, forgery.
void pair_rows(std::vector<Row>& rows, bool long_run, const std::string& seed) {
  const auto frames = [&](int seconds) { return std::to_string(30 * seconds); };
  const int loss_s = long_run ? 60 : 10;
  for (const char* loss : {"0.1", "0.2"}) {
    const double p = std::stod(loss);
    rows.push_back(pair_row(std::string("uniform_loss_") + (p < 0.15 ? "10" : "20"),
                            {"--frames", frames(loss_s), "--loss", loss, "--seed", seed, "--render", "offscreen"},
                            [](const nlohmann::json& j) {
                              // A frame every tick (a decoded one, or the held face while a
                              // predicted frame lacks its reference), exact at every key frame.
                              return exact_at_key_frames(j) &&
                                     as_int(j["frames"]["rendered"]) >= 0.9 * as_int(j["frames"]["sent"]);
                            }));
  }
  rows.push_back(pair_row("bursts", {"--frames", frames(loss_s), "--loss", "0.05", "--burst-ms", "30", "--seed", seed},
                          [](const nlohmann::json& j) { return exact_at_key_frames(j); }));
  const auto recovers = [](const nlohmann::json& j) {
    return exact_at_key_frames(j) && j["recovery_ms"].is_number() && j["recovery_ms"].get<double>() <= 1000.0 &&
           as_int(j["packets"]["rejected"]) == 0;
  };
  rows.push_back(pair_row("outage_1s", {"--frames", frames(6), "--outage-at", "2", "--outage-ms", "1000"}, recovers));
  // Beyond RFC 3550's dropout (3000 datagrams, 100 s at 30 fps), compressed: 240 fps.
  rows.push_back(pair_row("outage_3500_datagrams",
                          {"--frames", "4300", "--fps", "240", "--outage-at", "1", "--outage-datagrams", "3500"},
                          recovers));
  // A stream in its third sequence cycle, the outage across the next wrap.
  rows.push_back(pair_row("outage_across_a_wrap_in_cycle_3",
                          {"--frames", frames(5), "--outage-at", "1", "--outage-ms", "1000", "--first-sequence",
                           std::to_string(3 * 65536 - 45)},
                          recovers));
  if (long_run) {
    rows.push_back(
        pair_row("outage_120s", {"--frames", frames(130), "--outage-at", "4", "--outage-ms", "120000"}, recovers));
    rows.push_back(pair_row(
        "outage_20min", {"--frames", frames(20 * 60 + 10), "--outage-at", "4", "--outage-ms", "1200000"}, recovers));
    rows.push_back(pair_row("outage_more_than_a_cycle",
                            {"--frames", "70000", "--fps", "240", "--outage-at", "1", "--outage-datagrams", "66000"},
                            recovers));
  }
  rows.push_back(pair_row("reorder_duplicates_jitter",
                          {"--frames", frames(long_run ? 60 : 8), "--reorder", "0.1", "--duplicate", "0.05",
                           "--jitter-ms", "5", "--seed", seed},
                          [](const nlohmann::json& j) {
                            // Each once (never more decoded than sent), the copies counted, exact.
                            return exact_at_key_frames(j) &&
                                   as_int(j["frames"]["decoded"]) <= as_int(j["frames"]["sent"]) &&
                                   as_int(j["packets"]["duplicate"]) >= as_int(j["packets"]["proxy_duplicated"]) / 2;
                          }));
  // Six kinds in turn (mbasic-loopback --forge); --long: 108,000 forged in a minute.
  rows.push_back(pair_row("forgery", {"--frames", frames(long_run ? 60 : 5), "--forge", long_run ? "60" : "6"},
                          [](const nlohmann::json& j) {
                            // Every genuine datagram decoded, every forged one refused, the state exact.
                            const int forged = as_int(j["packets"]["proxy_forged"]);
                            return forged > 0 && exact_at_key_frames(j) &&
                                   j["frames"]["decoded"] == j["frames"]["sent"] &&
                                   as_int(j["packets"]["rejected"]) + as_int(j["packets"]["duplicate"]) >= forged;
                          }));
}

}  // namespace

Result<nlohmann::json> run_reliability_bench(const Options& opt) {
  const bool long_run = opt.long_run;
  const std::string seed = std::to_string(opt.seed);
  std::vector<Row> rows;
  const std::vector<std::string> groups = {"pair", "files", "restarts", "camera", "control", "many", "load"};
  if (!opt.only.empty() && std::find(groups.begin(), groups.end(), opt.only) == groups.end())
    return make_error(ErrorCode::invalid_argument,
                      "--only: no group '" + opt.only + "' (pair, files, restarts, camera, control, many, load)");
  const auto want = [&](const char* group) { return opt.only.empty() || opt.only == group; };
  if (want("pair")) pair_rows(rows, long_run, seed);
  if (want("files"))
    for (auto& r : files_and_flags()) rows.push_back(std::move(r));
  const std::pair<const char*, std::vector<Row> (*)(bool)> daemon_groups[] = {
      {"restarts", &reliability::restart_rows},
      {"camera", &reliability::camera_rows},
      {"control", &reliability::control_channel_rows},
      {"many", &reliability::many_decoder_rows},
      {"load", &reliability::load_rows}};
  for (const auto& [group, make] : daemon_groups)
    if (want(group))
      for (auto& r : make(long_run)) rows.push_back(std::move(r));

  nlohmann::json out;
  out["rows"] = nlohmann::json::array();
  for (const auto& r : rows) {
    out["rows"].push_back({{"name", r.name}, {"injected", r.injected}, {"result", r.result}, {"pass", r.pass}});
    out["checks"][r.name] = r.pass;
  }
  out["long"] = long_run;
  return out;
}

}  // namespace mbasic::bench
