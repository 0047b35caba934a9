#pragma once
// The part of every tool's command line that is the same: --help, --version, --log-level,
// and turning CLI11's exceptions into values. Each tool adds its own options to the app.

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <toml++/toml.h>
#include <CLI/CLI.hpp>

#include "mbasic/common/data_dir.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/common/version.hpp"

namespace mbasic {

// What main() should do after parsing: run, or print text and exit 0.
struct CommandLineExit {
  bool exit_now = false;  // --help or --version
  std::string text;       // what to print when exit_now
};

// Adds --version, --config and --log-level (into log_level) to app. --config FILE reads the
// same options from a TOML file (key = value, keys are the long flag names without "--");
// flags on the command line win; an unknown key is an error.
inline void add_common_options(CLI::App& app, const std::string& program, std::string& log_level) {
  app.set_version_flag("--version", program + " " + kVersion);
  app.set_config("--config", "", "read options from a TOML file (docs/running.md)")->check(CLI::ExistingFile);
  app.allow_config_extras(false);
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  // The run-time data's folder (the default head, the synthetic camera's scripts): sets
  // MBASIC_DATA_DIR for this process, which data_dir() reads. Parsed before any is loaded.
  app.add_option_function<std::string>(
         "--data-dir", [](const std::string& dir) { ::setenv(kDataDirVariable, dir.c_str(), 1); },
         "the run-time data's folder (default: share/mbasic beside the bin folder; or MBASIC_DATA_DIR)")
      ->check(CLI::ExistingDirectory);
}

// Parses args (without argv[0]). Unknown flags and bad values: ErrorCode::parse_error with a
// message that starts with the program's name.
inline Result<CommandLineExit> parse_command_line(CLI::App& app, const std::string& program,
                                                  const std::vector<std::string>& args) {
  // CLI11's own config reader takes a line it cannot parse as a value: the file must be
  // TOML first (toml++ says where it is not).
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string path;
    if (args[i] == "--config" && i + 1 < args.size()) path = args[i + 1];
    else if (args[i].rfind("--config=", 0) == 0) path = args[i].substr(9);
    if (path.empty() || !std::filesystem::is_regular_file(path)) continue;
    try {
      (void)toml::parse_file(path);
    } catch (const toml::parse_error& e) {
      return make_error(ErrorCode::parse_error, program + ": --config " + path + ": line " +
                                                    std::to_string(e.source().begin.line) + ", column " +
                                                    std::to_string(e.source().begin.column) + ": " +
                                                    std::string(e.description()));
    }
  }
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 takes them reversed
  CommandLineExit out;
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    out.exit_now = true;
    out.text = app.help();
  } catch (const CLI::CallForVersion&) {
    out.exit_now = true;
    out.text = app.version() + "\n";
  } catch (const CLI::ParseError& e) {
    return make_error(ErrorCode::parse_error, program + ": " + e.what());
  }
  return out;
}

}  // namespace mbasic
