#pragma once
// The capture pipeline's loop: capture, analysis, coding and sending, each frame, until the
// source ends, the frame limit or a signal; and the run's summary.
#include <cstdint>
#include <fstream>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <nlohmann/json.hpp>

#include "analysis.hpp"
#include "mbasic/common/log.hpp"
#include "mbasic/encoder/command_line.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "roster.hpp"
#include "sending.hpp"

namespace mbasic::encoder {

struct LoopSettings {
  long frame_limit = -1;  // --frames (-1: until the source ends)
  int no_face_skip = 4;   // --no-face-skip: FaceSearchPacer's max_skip
  bool smooth = false;    // --smooth: the One Euro filter on the points
  double stats_interval_s = 5;
  double fps = 30;    // the source's, or --fps
  bool pace = false;  // a file or the synthetic camera at its frame rate (not --no-pace)
  static LoopSettings from(const EncoderOptions& o, const FrameSource& source);
};

struct LoopCounters {
  std::uint64_t captured = 0, analyzed = 0, unreadable = 0, not_searched = 0, by_fallback = 0;
  double seconds = 0;
};

struct LoopContext {
  const LoopSettings& settings;
  const Logger& logger;
  FrameSource& source;
  std::vector<CapturedFrame>& held;  // the calibration's frames, streamed first unless live
  AnalysisStage& analysis;
  StreamSender& stream;
  const DecoderRoster& roster;
  boost::asio::io_context& io;
  std::ofstream& truth_out;  // --truth-out: a JSON line per frame (not open: none)
  const bool& stopping;      // a signal came
};

LoopCounters run_frames(const LoopContext& c);

// The run's summary line (the log's last, and --truth-out's).
nlohmann::json summary_of(const LoopCounters& n, const StreamSender& stream, const transport::MediaSender& sender,
                          const DecoderRoster& roster, double fps);

}  // namespace mbasic::encoder
