#pragma once
// mbasic-bench reliability: the rows both of its files build (reliability_bench.cpp: pair
// runs through mbasic-loopback, bad files and flags; reliability_daemons.cpp: the daemons run
// directly: restarts, starvation, a soak, many decoders, control-channel attacks, a camera
// that vanishes).
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mbasic::bench::reliability {

struct Row {
  std::string name, injected;
  nlohmann::json result;
  bool pass = false;
};

// build/bin, where mbasic-bench and the daemons are.
const std::filesystem::path& bin_dir();

std::vector<Row> restart_rows(bool long_run);
std::vector<Row> load_rows(bool long_run);  // starvation and the soak
std::vector<Row> many_decoder_rows(bool long_run);
std::vector<Row> control_channel_rows(bool long_run);
std::vector<Row> camera_rows(bool long_run);

}  // namespace mbasic::bench::reliability
