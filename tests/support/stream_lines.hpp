#pragma once
// What tests of the daemons read back: their JSON lines (the encoder's --truth-out, the
// decoder's --params-out), the summary line each ends its log with, and the decoder's
// frames against the encoder's by state hash at the same timestamp. Also a key file.
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "process.hpp"

namespace mbasic::testing {

inline std::string write_key_file(const std::string& name, char digit) {
  const std::filesystem::path p = scratch_dir() / (name + ".key");
  std::ofstream(p) << std::string(64, digit) << "\n";
  std::filesystem::permissions(p, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write,
                               std::filesystem::perm_options::replace);
  return p.string();
}

inline std::string slurp_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  return {std::istreambuf_iterator<char>(in), {}};
}

// Waits until a file (a daemon's own log) holds `needle`; false after `limit`.
inline bool wait_for_file_text(const std::filesystem::path& path, const std::string& needle,
                               std::chrono::seconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (slurp_file(path).find(needle) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// NAME=value lines (relay/janus.sh's secrets.env).
inline std::map<std::string, std::string> read_env_file(const std::string& path) {
  std::map<std::string, std::string> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);)
    if (const auto eq = line.find('='); eq != std::string::npos) out[line.substr(0, eq)] = line.substr(eq + 1);
  return out;
}

inline std::vector<nlohmann::json> json_lines(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);)
    if (auto j = nlohmann::json::parse(line, nullptr, false); !j.is_discarded()) out.push_back(j);
  return out;
}

// The last JSON object of a daemon's log (its summary), or null.
inline nlohmann::json summary_of(const std::string& log) {
  const auto at = log.rfind("{\"");
  if (at == std::string::npos) return {};
  return nlohmann::json::parse(log.substr(at, log.find('\n', at) - at), nullptr, false);
}

// The decoder's decoded frames against the encoder's: how many, how many exact, whether the
// first was a key frame.
struct Agreement {
  int decoded = 0, exact = 0;
  bool first_is_key = false;
};
inline Agreement agreement(const std::string& encoder_lines, const std::string& decoder_lines) {
  std::map<std::uint32_t, std::uint64_t> sent;
  for (const auto& l : json_lines(encoder_lines))
    if (l.contains("state_hash") && l.contains("ts90k"))
      sent[l["ts90k"].get<std::uint32_t>()] = l["state_hash"].get<std::uint64_t>();
  Agreement a;
  for (const auto& l : json_lines(decoder_lines)) {
    if (l.value("kind", "") != "params") continue;
    if (a.decoded++ == 0) a.first_is_key = l.value("key", false);
    const auto it = sent.find(l["ts90k"].get<std::uint32_t>());
    a.exact += it != sent.end() && it->second == l["state_hash"].get<std::uint64_t>();
  }
  return a;
}

}  // namespace mbasic::testing
