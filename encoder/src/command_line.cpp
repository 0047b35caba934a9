#include "mbasic/encoder/command_line.hpp"

#include "mbasic/common/command_line.hpp"

namespace mbasic::encoder {

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-encoder: camera frames in, 22 facial feature points out", "mbasic-encoder"};
  add_common_options(app, "mbasic-encoder", out.options.log_level);
  app.add_option("--source", out.options.source,
                 "frame source: synthetic | v4l2:DEVICE | file:PATH | images:DIR");
  auto parsed = mbasic::parse_command_line(app, "mbasic-encoder", args);
  if (!parsed) return parsed.error();
  out.exit_now = parsed->exit_now;
  out.text = parsed->text;
  return out;
}

}  // namespace mbasic::encoder
