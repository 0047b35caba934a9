// mbasic-decoder: the display machine's daemon. Thin glue: parse, build the pipeline, run.
#include <cstdio>
#include <string>
#include <vector>

#include "mbasic/decoder.hpp"

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  const auto parsed = mbasic::decoder::parse_command_line(args);
  if (!parsed) {
    std::fprintf(stderr, "%s\nRun with --help for usage.\n", parsed.error().message.c_str());
    return 2;
  }
  if (parsed->exit_now) {
    std::fputs(parsed->text.c_str(), stdout);
    return 0;
  }
  // The display pipeline (UDP -> codec -> pose -> muscles -> render) is not built yet: say so.
  std::fprintf(stderr, "mbasic-decoder: the display pipeline is not implemented in this build\n");
  return 3;
}
