#pragma once
// decoder/: the display machine. Pose, muscles, the head model and its renderer, the daemon.
#include "mbasic/decoder/command_line.hpp"    // parse_command_line: the daemon's flags
#include "mbasic/decoder/framing.hpp"         // FramingCamera: the view that frames the face
#include "mbasic/decoder/gl_context.hpp"      // GlContext: headless EGL
#include "mbasic/decoder/muscles.hpp"         // invert_paper, invert_joint: parameters from points
#include "mbasic/decoder/pose.hpp"            // solve_p3p(_lambda_twist), solve_pose_paper, solve_pose_refined
#include "mbasic/decoder/reconstruction.hpp"  // ReconstructionPipeline: received points to pose + parameters
#include "mbasic/decoder/renderer.hpp"        // HeadRenderer: wireframe, flat, Gouraud
#include "mbasic/decoder/speaker.hpp"         // SpeakerShape: adapt the head to a speaker
