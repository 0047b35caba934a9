#include "mbasic/encoder/command_line.hpp"

#include "mbasic/common/command_line.hpp"

namespace mbasic::encoder {

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-encoder: camera frames in, 22 facial feature points out", "mbasic-encoder"};
  add_common_options(app, "mbasic-encoder", out.options.log_level);
  app.add_option("--source", out.options.source,
                 "frame source: synthetic[:talk|expressions|head-turn|mixed|SCRIPT.json] (v4l2:, file:, images: not built yet)");
  app.add_option("--dump", out.options.dump_dir, "write --frames frames with their ground truth to DIR and exit");
  app.add_option("--frames", out.options.frames, "how many frames --dump writes")->check(CLI::Range(1, 100000));
  app.add_option("--seed", out.options.seed, "seed of the synthetic camera");
  app.add_flag("--cluttered", out.options.cluttered, "synthetic camera: a cluttered background");
  app.add_option("--noise", out.options.noise, "synthetic camera: sensor noise sigma (8-bit levels)")->check(CLI::Range(0.0, 64.0));
  auto parsed = mbasic::parse_command_line(app, "mbasic-encoder", args);
  if (!parsed) return parsed.error();
  out.exit_now = parsed->exit_now;
  out.text = parsed->text;
  return out;
}

}  // namespace mbasic::encoder
