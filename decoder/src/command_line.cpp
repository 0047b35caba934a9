#include "mbasic/decoder/command_line.hpp"

#include "mbasic/common/command_line.hpp"

namespace mbasic::decoder {

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-decoder: feature points in, a synthesized face out", "mbasic-decoder"};
  add_common_options(app, "mbasic-decoder", out.options.log_level);
  app.add_option("--listen", out.options.listen, "UDP address:port to receive the stream on");
  auto parsed = mbasic::parse_command_line(app, "mbasic-decoder", args);
  if (!parsed) return parsed.error();
  out.exit_now = parsed->exit_now;
  out.text = parsed->text;
  return out;
}

}  // namespace mbasic::decoder
