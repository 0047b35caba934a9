#pragma once
// mbasic-loopback on a file source: the reenactment measures of a finished run (the learned
// tracker on each source frame and on the decoder's rendering of it; tests/support/fidelity).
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
};

Result<nlohmann::json> file_fidelity(const FileFidelityInput& input);

}  // namespace mbasic::loopback
