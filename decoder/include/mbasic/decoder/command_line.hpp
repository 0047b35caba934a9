#pragma once
// The decoder daemon's command line. Parsing is pure (argv in, options or a message out) so
// that tests can check every bad flag without starting a process.

#include <optional>
#include <string>
#include <vector>

#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

// --pose "yaw=20,pitch=-5,roll=0,x=0,y=0,z=600": degrees and millimetres; missing keys keep
// the defaults (facing the camera at 600 mm).
Result<HeadPose> parse_pose_text(const std::string& text);

struct StillOptions {  // --render-expression: one image, no network
  std::string expression;
  std::string pose_text = "z=600";
  std::string mode = "gouraud";
  bool muscles = false;
  bool points = false;
  int width = 640, height = 480;
  double focal_px = 800;
  std::string out = "face.png";
  bool window = false;  // --window: an interactive window instead of a file (--out still
                        // writes the last frame when given)
  int frames = 0;       // --frames: close the window after this many frames (0: never)
  bool out_given = false;
  std::string video;           // --video FILE: an animation (neutral -> expression -> neutral) of --frames frames
  std::string texture;         // --texture FRAME: the speaker's neutral frame
  std::string texture_points;  // --texture-points JSON: its feature points (FEATURE-POINTS.md form)
};

struct DecoderOptions {
  std::string listen = "127.0.0.1:5004";  // UDP address:port to receive on
  std::string log_level = "info";
  std::string head_mesh, head_annotation;   // --head-model, --head-annotation (default head if empty)
  std::optional<StillOptions> still;
};

// What main() should do after parsing: run with options, or print text and exit.
struct CommandLineOutcome {
  DecoderOptions options;
  bool exit_now = false;  // --help or --version
  std::string text;       // what to print when exit_now
};

// args excludes argv[0]. Unknown flags and bad values give ErrorCode::parse_error.
Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args);

}  // namespace mbasic::decoder
