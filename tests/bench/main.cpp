// mbasic-bench SUITE [options]: runs one evaluation, prints one JSON object; exits 3 when one of
// its checks fails, 2 on a bad command line, 1 when the suite cannot run. Each suite is a
// subcommand with its own options (mbasic-bench SUITE --help).
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <string>

#include <CLI/CLI.hpp>

#include "bench.hpp"

namespace {

using mbasic::bench::Options;
using Runner = mbasic::Result<nlohmann::json> (*)(const Options&);

struct Suite {
  const char* name;
  const char* what;
  Runner run;
};

constexpr Suite kSuites[] = {
    {"protocol", "the codec: rate against distortion, the datagrams' cost, the truth streams",
     mbasic::bench::run_protocol_bench},
    {"synth", "the synthesis: pose and parameters from the synthetic camera's points, deformation time",
     mbasic::bench::run_synth_bench},
    {"render", "the renderer: frames a second per mode", mbasic::bench::run_render_bench},
    {"analyzer", "the extractors on the synthetic camera and on real photographs", mbasic::bench::run_analyzer_bench},
    {"reliability", "the daemons through faults: loss, outages, restarts, attacks",
     mbasic::bench::run_reliability_bench},
    {"video", "the extractors on real clips: jitter and agreement", mbasic::bench::run_video_bench},
    {"fidelity", "the pair on real clips: the displayed face against the speaker's", mbasic::bench::run_fidelity_bench},
    {"relay", "many viewers through Janus, native and in browsers", mbasic::bench::run_relay_bench},
};

// The options every suite takes.
void add_common(CLI::App& s, Options& o) {
  s.add_flag("--json", o.json, "JSON on stdout (the only output; accepted for scripts)");
  s.add_option("--seed", o.seed, "the random seed")->capture_default_str();
  s.add_flag("--quick", o.quick, "a shorter run (the ctest smoke test)");
}

// Each suite's own.
void add_suite_options(const std::string& suite, CLI::App& s, Options& o) {
  if (suite == "protocol") s.add_option("--plot", o.plot_path, "the rate-distortion curves as a PNG");
  if (suite == "analyzer") s.add_option("--dump", o.dump_dir, "write each real-photo crop with both point sets drawn");
  if (suite == "fidelity")
    s.add_option("--dump", o.dump_dir, "every 60th compared frame, camera and display side by side");
  if (suite == "reliability") {
    s.add_flag("--long", o.long_run, "the scenarios at their full lengths");
    s.add_option("--only", o.only, "one group of rows")
        ->check(CLI::IsMember({"pair", "files", "restarts", "camera", "control", "many", "load"}));
  }
  if (suite == "video" || suite == "fidelity")
    s.add_option("--video", o.videos, "this clip instead of the set-up's (repeatable)");
  if (suite == "fidelity") {
    s.add_option("--extractor", o.extractor, "the analyzer on the camera's and the display's frames")
        ->capture_default_str();
    s.add_option("--render-mode", o.render_mode, "the display's mode")->capture_default_str();
    s.add_option_function<std::string>(
        "--profile",
        [&o](const std::string& name) {
          auto p = mbasic::point_profile_from_name(name);
          if (!p) throw CLI::ValidationError("--profile", p.error().message);
          o.profile = *p;
        },
        "the points that travel (0: the paper's 22, 1: with the lip contour)");
    s.add_option("--eyes", o.eyes, "the irises travel too: off (as the encoder's default), on, or auto (with mesh)")
        ->check(CLI::IsMember({"auto", "on", "off"}))
        ->capture_default_str();
    s.add_option("--judge", o.judge, "a second tracker on the camera's and the display's frames (dlib)")
        ->check(CLI::IsMember({"dlib"}));
    s.add_option("--frames", o.frames, "each clip's first N frames (default: whole clips)")->check(CLI::PositiveNumber);
    s.add_option("--display-video", o.display_video,
                 "the display's frames, one for each source frame (MJPG; with several clips, one file each)");
    s.add_option("--plot", o.plot_dir, "with --judge: the judge's signals over time, a PNG a clip, in this directory");
    s.add_option("--split-at", o.split_at,
                 "with --judge: the figures also for the frames before and from N (repeatable)")
        ->check(CLI::PositiveNumber);
    s.add_option("--rest-l1", o.rest_l1, "the reconstruction's pull to rest, px^2 a unit (default: the decoder's)")
        ->check(CLI::NonNegativeNumber);
    s.add_option("--pose-prior", o.pose_prior,
                 "px a degree the joint fit may turn the head from the rigid points' pose (0: free; default: the "
                 "decoder's)")
        ->check(CLI::NonNegativeNumber);
    s.add_option("--neutral-percentile", o.neutral_percentile,
                 "the speaker's neutral from the frames so far: the percentile along a one-way axis (0: off, "
                 "the default; at most 0.5)")
        ->check(CLI::Range(0.0, 0.5));
    s.add_option("--params-out", o.params_out,
                 "a JSON line a frame: the decoder's pose and parameters, the judge's signals (one clip)");
  }
  if (suite == "relay") {
    s.add_option("--viewers", o.viewers, "native viewers through Janus")
        ->check(CLI::Range(1, 200))
        ->capture_default_str();
    s.add_option("--browsers", o.browsers, "headless Chromium viewers beside them")
        ->check(CLI::Range(0, 8))
        ->capture_default_str();
    s.add_option("--snapshot", o.snapshot_path, "the first browser's textured frame as a PNG");
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"mbasic-bench: the project's evaluations, one JSON object on stdout each", "mbasic-bench"};
  app.require_subcommand(1);
  Options opt;
  const Suite* chosen = nullptr;
  for (const Suite& suite : kSuites) {
    CLI::App* s = app.add_subcommand(suite.name, suite.what);
    add_common(*s, opt);
    add_suite_options(suite.name, *s, opt);
    s->callback([&chosen, &suite] { chosen = &suite; });
  }
  if (argc > 1 && argv[1][0] != '-' && std::none_of(std::begin(kSuites), std::end(kSuites), [&](const Suite& x) {
        return std::strcmp(x.name, argv[1]) == 0;
      })) {
    std::string names;
    for (const Suite& x : kSuites) names += std::string(names.empty() ? "" : ", ") + x.name;
    std::fprintf(stderr, "mbasic-bench: unknown suite '%s' (%s)\nRun with --help for more information.\n", argv[1],
                 names.c_str());
    return 2;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // --help: the usage on stdout, 0; else the error named on stderr
    return code == 0 ? 0 : 2;
  }
  mbasic::Result<nlohmann::json> r = chosen->run(opt);
  if (!r) {
    std::fprintf(stderr, "mbasic-bench %s: %s\n", chosen->name, r.error().message.c_str());
    return 1;
  }
  std::printf("%s\n", r->dump(2).c_str());
  // A suite's "checks" are consistency conditions inside it (the decoder's state equal to
  // the encoder's, say): any false one fails the run, whatever the figures.
  int failed = 0;
  if (r->contains("checks"))
    for (const auto& [name, ok] : r->at("checks").items())
      if (!ok.is_boolean() || !ok.get<bool>()) {
        std::fprintf(stderr, "mbasic-bench %s: check %s failed\n", chosen->name, name.c_str());
        ++failed;
      }
  return failed ? 3 : 0;
}
