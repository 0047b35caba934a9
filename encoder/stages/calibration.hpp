#pragma once
// The capture pipeline's calibration: the speaker's neutral face from the source's first
// steady frames, the camera's intrinsics, the neutral frame for texturing.
#include <vector>

#include "analysis.hpp"
#include "mbasic/encoder/command_line.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/protocol.hpp"

namespace mbasic::encoder {

struct CalibrationSettings {
  int frames = 5;                  // --calibration-frames
  bool send_neutral_frame = true;  // not --no-neutral-frame
  // The stream carries the eyes: the neutral irises go with the calibration. Without them
  // the calibration holds none, so decoders from before the eyes (whose calibration mask ends at
  // the lip contour) take it.
  bool irises = false;
  static CalibrationSettings from(const EncoderOptions& o) {
    return {o.calibration_frames, o.send_neutral_frame, has_eyes(o.profile)};
  }
};

struct CalibrationOutcome {
  std::vector<CapturedFrame> held;  // the frames it read (a file's or the synthetic camera's are streamed)
  protocol::Calibration calibration;
};

// The median points of the first steady frames are the speaker's neutral face (a run of
// `frames` frames in which no point moves more than 2 px; if none comes
// within four times as many frames, the steadiest run). With them the camera's intrinsics
// and, unless --no-neutral-frame, the run's first frame as JPEG for texturing.
Result<CalibrationOutcome> calibrate(FrameSource& source, AnalysisStage& analysis, const CalibrationSettings& s);

}  // namespace mbasic::encoder
