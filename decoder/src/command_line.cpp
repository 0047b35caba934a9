#include "mbasic/decoder/command_line.hpp"

#include <algorithm>

#include <CLI/CLI.hpp>

#include "mbasic/common/version.hpp"

namespace mbasic::decoder {

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-decoder: feature points in, a synthesized face out", "mbasic-decoder"};
  app.set_version_flag("--version", std::string("mbasic-decoder ") + kVersion);
  app.add_option("--listen", out.options.listen, "UDP address:port to receive the stream on");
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
    return make_error(ErrorCode::parse_error, std::string("mbasic-decoder: ") + e.what());
  }
  return out;
}

}  // namespace mbasic::decoder
