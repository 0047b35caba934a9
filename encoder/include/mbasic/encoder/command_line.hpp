#pragma once
// The encoder daemon's command line. Parsing is pure (argv in, options or a message out) so
// that tests can check every bad flag without starting a process.

#include <cstdint>
#include <string>
#include <vector>

#include "mbasic/common/result.hpp"

namespace mbasic::encoder {

struct EncoderOptions {
  // synthetic[:SCRIPT] (talk, expressions, head-turn, mixed, or a script file) |
  // v4l2:DEVICE | file:PATH | images:DIR (only synthetic is built yet)
  std::string source = "synthetic";
  std::string log_level = "info";
  // --dump DIR: write N frames of the source with their ground truth and exit (no network).
  std::string dump_dir;
  int frames = 30;
  std::uint32_t seed = 1;
  bool cluttered = false;
  double noise = 0;
};

// What main() should do after parsing: run with options, or print text and exit.
struct CommandLineOutcome {
  EncoderOptions options;
  bool exit_now = false;  // --help or --version
  std::string text;       // what to print when exit_now
};

// args excludes argv[0]. Unknown flags and bad values give ErrorCode::parse_error.
Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args);

}  // namespace mbasic::encoder
