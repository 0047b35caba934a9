#pragma once
// encoder/: the capture PC. Frame sources, the feature point analyzer, the daemon's glue.
#include "mbasic/encoder/analyzer.hpp"  // FeatureExtractor: PfpeExtractor (the paper's), DlibExtractor, ResizingExtractor
#include "mbasic/encoder/camera_intrinsics.hpp"  // --camera / --hfov: a real camera's intrinsics, points undistorted
#include "mbasic/encoder/command_line.hpp"       // parse_command_line: the daemon's flags
#include "mbasic/encoder/frame_source.hpp"       // FrameSource, open_source("KIND:ARG")
#include "mbasic/encoder/mesh.hpp"      // MeshExtractor: BlazeFace + MediaPipe's face mesh (the learned tracker)
#include "mbasic/encoder/one_euro.hpp"  // OneEuroFilter, PointSetFilter: temporal smoothing
#include "mbasic/encoder/synthetic_camera.hpp"  // SyntheticCamera: rendered frames with ground truth
#include "mbasic/encoder/v4l2_source.hpp"       // V4l2Source: a camera through open/ioctl/mmap/poll
