#pragma once
// encoder/: the capture PC. Frame sources, the feature point analyzer, the daemon's glue.
#include "mbasic/encoder/command_line.hpp"      // parse_command_line: the daemon's flags
#include "mbasic/encoder/synthetic_camera.hpp"  // SyntheticCamera: rendered frames with ground truth
