#pragma once
// mbasic-loopback on a file source: the reenactment measures of a finished run (the learned
// tracker on each source frame and on the decoder's rendering of it; tests/support/fidelity),
// and with judge the second tracker's (tests/support/judged_series, dlib_judge: the same code
// as mbasic-bench fidelity --judge dlib, without its pose-only baseline).
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mbasic/common/result.hpp"

namespace mbasic::loopback {

struct FileFidelityInput {
  std::string video;                    // the source file
  std::string rendered_dir;             // the decoder's --frames-dir (frame_NNNNNN.png, one per render)
  std::vector<nlohmann::json> truth;    // the encoder's --truth-out lines (ts90k, index)
  std::vector<nlohmann::json> decoded;  // the decoder's --params-out lines (its "render" lines in order)
  bool judge = false;                   // --judge dlib: dlib's 68 points on both sides too (judged_series)
  double fps = 0;                       // the source's frame rate (the drift's 30 s windows; 0: the file's)
  std::string plot_path;                // with judge: the judge's signals over time as a PNG (empty: none)
};

Result<nlohmann::json> file_fidelity(const FileFidelityInput& input);

}  // namespace mbasic::loopback
