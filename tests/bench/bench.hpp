#pragma once
// mbasic-bench: evaluation commands, one JSON object on stdout each.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::bench {

// What a datagram costs beyond its payload: IPv4 (20) + UDP (8) + RTP (12) + the AEAD tag (16).
inline constexpr double kWireOverheadBytes = 20 + 8 + 12 + 16;

struct Options {
  std::uint32_t seed = 1;
  bool quick = false;     // a shorter run, for the ctest smoke test
  bool json = true;       // --json: accepted; JSON is the only output
  bool long_run = false;  // reliability --long: the scenarios at their full lengths
  std::string only;  // reliability --only GROUP: one group of rows (pair, files, restarts, camera, control, many, load)
  std::string dump_dir;             // analyzer: write each real-photo crop with both point sets drawn here
  std::vector<std::string> videos;  // video, fidelity --video FILE (repeatable): these clips instead of the set-up's
  std::string extractor = "mesh";   // fidelity --extractor: the analyzer on the camera's and the display's frames
  std::string render_mode = "textured";        // fidelity --render-mode
  PointProfile profile = PointProfile::paper;  // fidelity --profile: the points that travel
  std::string eyes = "off";                    // fidelity --eyes: the irises too (as the encoder's: off, on, auto)
  std::string judge;                           // fidelity --judge dlib: a second tracker judges the display
  int frames = 0;                              // fidelity --frames N: each clip's first N frames (0: whole clips)
  std::string display_video;                   // fidelity --display-video FILE: the display, one frame a source frame
  std::string plot_dir;                        // fidelity --plot DIR: the judge's signals over time, a PNG a clip
  std::vector<int> split_at;       // fidelity --split-at N: the judge's figures also before and from frame N
  double rest_l1 = -1;             // fidelity --rest-l1: the reconstruction's pull to rest (negative: the decoder's)
  double neutral_percentile = -1;  // fidelity --neutral-percentile: the neutral from the frames so far (neutral.hpp)
  double pose_prior = -1;          // fidelity --pose-prior: px a degree (negative: the decoder's)
  std::string params_out;     // fidelity --params-out FILE: a JSON line a frame (the decoder's answer, the judge's)
  std::string plot_path;      // protocol --plot FILE: the rate-distortion curves as a PNG
  int viewers = 20;           // relay --viewers N: native viewers through Janus
  int browsers = 2;           // relay --browsers N: headless Chromium viewers (the browser page) at the same time
  std::string snapshot_path;  // relay --snapshot FILE.png: the first browser's textured frame
};

Result<nlohmann::json> run_protocol_bench(const Options& options);
// protocol's block "truth_streams" (protocol_truth.cpp): rate against the error to the truth.
Result<nlohmann::json> run_truth_block(const Options& options);
Result<nlohmann::json> run_synth_bench(const Options& options);
// synth's block "temporal" (synth_temporal.cpp): the reconstruction's state across frames.
Result<nlohmann::json> run_temporal_block(const Options& options);
// synth's block "points" (synth_points.cpp): the Cramer-Rao bound for more points than the 22.
Result<nlohmann::json> run_points_block(const Options& options);
Result<nlohmann::json> run_render_bench(const Options& options);
Result<nlohmann::json> run_analyzer_bench(const Options& options);
Result<nlohmann::json> run_reliability_bench(const Options& options);
Result<nlohmann::json> run_video_bench(const Options& options);
Result<nlohmann::json> run_fidelity_bench(const Options& options);
// relay (relay_bench.cpp): many viewers through Janus, in a network namespace.
Result<nlohmann::json> run_relay_bench(const Options& options);

}  // namespace mbasic::bench
