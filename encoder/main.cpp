// mbasic-encoder: the capture PC's daemon. Thin glue: parse, build the pipeline, run.
#include <cstdio>
#include <string>
#include <vector>

#include "mbasic/encoder.hpp"

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  const auto parsed = mbasic::encoder::parse_command_line(args);
  if (!parsed) {
    std::fprintf(stderr, "%s\nRun with --help for usage.\n", parsed.error().message.c_str());
    return 2;
  }
  if (parsed->exit_now) {
    std::fputs(parsed->text.c_str(), stdout);
    return 0;
  }
  // The capture pipeline (source -> analyzer -> codec -> UDP) is not built yet: say so.
  std::fprintf(stderr, "mbasic-encoder: the capture pipeline is not implemented in this build\n");
  return 3;
}
