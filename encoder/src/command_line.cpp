#include "mbasic/encoder/command_line.hpp"

#include <algorithm>

#include <CLI/CLI.hpp>

#include "mbasic/common/version.hpp"

namespace mbasic::encoder {

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-encoder: camera frames in, 22 facial feature points out", "mbasic-encoder"};
  app.set_version_flag("--version", std::string("mbasic-encoder ") + kVersion);
  app.add_option("--source", out.options.source,
                 "frame source: synthetic | v4l2:DEVICE | file:PATH | images:DIR");
  app.add_option("--log-level", out.options.log_level, "trace|debug|info|warn|error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 wants them reversed
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    out.exit_now = true;
    out.text = app.help();
  } catch (const CLI::CallForVersion&) {
    out.exit_now = true;
    out.text = app.version() + "\n";
  } catch (const CLI::ParseError& e) {
    return make_error(ErrorCode::parse_error, std::string("mbasic-encoder: ") + e.what());
  }
  return out;
}

}  // namespace mbasic::encoder
