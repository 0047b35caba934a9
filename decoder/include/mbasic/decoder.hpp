#pragma once
// decoder/: the display machine. Pose, muscles, the head model and its renderer, the daemon.
#include "mbasic/decoder/command_line.hpp"  // parse_command_line: the daemon's flags
