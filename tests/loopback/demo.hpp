#pragma once
// mbasic-loopback --demo: the side-by-side video of a finished loopback run (demo.cpp), on
// the synthetic camera or on a file.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mbasic/common/result.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"

namespace mbasic::loopback {

struct DemoInput {
  std::string decoder_head;  // the decoder's built-in head (empty: the default)
  std::string out_dir;
  encoder::SyntheticCameraOptions camera;  // the encoder's camera, to render its frames again
  std::vector<nlohmann::json> truth;       // the encoder's --truth-out lines
  std::vector<nlohmann::json> decoded;     // the decoder's --params-out lines
};

// Writes OUT/demo.avi (2x2: camera + points, wireframe + muscles, Gouraud, textured) and a
// few OUT/still_NNN.png; returns what it wrote.
Result<nlohmann::json> compose_demo(const DemoInput& input);

// A file source's run: the source frames read again from the file.
struct FileDemoInput {
  std::string decoder_head;  // the decoder's built-in head (empty: the default)
  std::string out_dir;
  std::string video;                    // the source file
  std::vector<nlohmann::json> truth;    // the encoder's --truth-out lines (index, the points it sent)
  std::vector<nlohmann::json> decoded;  // the decoder's --params-out lines
};

// Writes OUT/demo.avi (camera + points | textured | phong, the head in the camera's view as
// the encoder assumes it for a file: a focal length of one frame width) and a few stills.
Result<nlohmann::json> compose_file_demo(const FileDemoInput& input);

}  // namespace mbasic::loopback
