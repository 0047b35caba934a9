// mbasic-bench SUITE [--json] [--seed N] [--quick] [--long]: runs one evaluation, prints one JSON
// object; exits 3 when one of its checks fails.
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "bench.hpp"

namespace {
int usage() {
  std::fputs(
      "usage: mbasic-bench protocol|synth|render|analyzer|reliability|video|fidelity|relay [--json] [--seed N] [--quick] [--long] [--only GROUP] (reliability) [--dump DIR (analyzer: the real crops, drawn)] [--video FILE (video, fidelity: repeatable)] [--extractor E] [--render-mode M] [--profile 0|1] (fidelity) [--plot FILE.png] (protocol) [--viewers N] [--browsers N] [--snapshot FILE.png] (relay)\n",
      stderr);
  return 2;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return usage();
  const std::string suite = argv[1];
  mbasic::bench::Options opt;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json") continue;  // JSON is the only output format
    if (a == "--quick") {
      opt.quick = true;
      continue;
    }
    if (a == "--long") {
      opt.long_run = true;
      continue;
    }
    if (a == "--dump" && i + 1 < argc) {
      opt.dump_dir = argv[++i];
      continue;
    }
    if (a == "--only" && i + 1 < argc) {
      opt.only = argv[++i];
      continue;
    }
    if (a == "--video" && i + 1 < argc) {
      opt.videos.emplace_back(argv[++i]);
      continue;
    }
    if (a == "--extractor" && i + 1 < argc) {
      opt.extractor = argv[++i];
      continue;
    }
    if (a == "--render-mode" && i + 1 < argc) {
      opt.render_mode = argv[++i];
      continue;
    }
    if (a == "--plot" && i + 1 < argc) {
      opt.plot_path = argv[++i];
      continue;
    }
    if (a == "--viewers" && i + 1 < argc) {
      const int n = std::atoi(argv[++i]);
      if (n < 1 || n > 200) {
        std::fprintf(stderr, "mbasic-bench: --viewers wants 1..200, got '%s'\n", argv[i]);
        return 2;
      }
      opt.viewers = n;
      continue;
    }
    if (a == "--browsers" && i + 1 < argc) {
      const int n = std::atoi(argv[++i]);
      if (n < 0 || n > 8 || !std::isdigit(static_cast<unsigned char>(argv[i][0]))) {
        std::fprintf(stderr, "mbasic-bench: --browsers wants 0..8, got '%s'\n", argv[i]);
        return 2;
      }
      opt.browsers = n;
      continue;
    }
    if (a == "--snapshot" && i + 1 < argc) {
      opt.snapshot_path = argv[++i];
      continue;
    }
    if (a == "--profile" && i + 1 < argc) {
      auto p = mbasic::point_profile_from_name(argv[++i]);
      if (!p) {
        std::fprintf(stderr, "mbasic-bench: --profile: %s\n", p.error().message.c_str());
        return 2;
      }
      opt.profile = *p;
      continue;
    }
    if (a == "--seed" && i + 1 < argc) {
      try {
        opt.seed = static_cast<std::uint32_t>(std::stoul(argv[++i]));
      } catch (const std::exception&) {
        std::fprintf(stderr, "mbasic-bench: --seed wants a number, got '%s'\n", argv[i]);
        return 2;
      }
      continue;
    }
    std::fprintf(stderr, "mbasic-bench: unknown argument '%s'\n", a.c_str());
    return usage();
  }
  mbasic::Result<nlohmann::json> r = mbasic::make_error(mbasic::ErrorCode::not_found, "");
  if (suite == "protocol") r = mbasic::bench::run_protocol_bench(opt);
  else if (suite == "synth") r = mbasic::bench::run_synth_bench(opt);
  else if (suite == "render") r = mbasic::bench::run_render_bench(opt);
  else if (suite == "analyzer") r = mbasic::bench::run_analyzer_bench(opt);
  else if (suite == "reliability") r = mbasic::bench::run_reliability_bench(opt);
  else if (suite == "video") r = mbasic::bench::run_video_bench(opt);
  else if (suite == "fidelity") r = mbasic::bench::run_fidelity_bench(opt);
  else if (suite == "relay") r = mbasic::bench::run_relay_bench(opt);
  else {
    std::fprintf(stderr, "mbasic-bench: unknown suite '%s'\n", suite.c_str());
    return usage();
  }
  if (!r) {
    std::fprintf(stderr, "mbasic-bench %s: %s\n", suite.c_str(), r.error().message.c_str());
    return 1;
  }
  std::printf("%s\n", r->dump(2).c_str());
  // A suite's "checks" are consistency conditions inside it (the decoder's state equal to
  // the encoder's, say): any false one fails the run, whatever the figures.
  int failed = 0;
  if (r->contains("checks"))
    for (const auto& [name, ok] : r->at("checks").items())
      if (!ok.is_boolean() || !ok.get<bool>()) {
        std::fprintf(stderr, "mbasic-bench %s: check %s failed\n", suite.c_str(), name.c_str());
        ++failed;
      }
  return failed ? 3 : 0;
}
