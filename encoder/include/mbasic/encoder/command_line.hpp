#pragma once
// The encoder daemon's command line. Parsing is pure (argv in, options or a message out) so
// that tests can check every bad flag without starting a process.

#include <string>
#include <vector>

#include "mbasic/common/result.hpp"

namespace mbasic::encoder {

struct EncoderOptions {
  std::string source = "synthetic";  // synthetic | v4l2:DEVICE | file:PATH | images:DIR
  std::string log_level = "info";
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
