#include "frame_loop.hpp"

#include <chrono>
#include <string>
#include <thread>

#include "mbasic/common/clock.hpp"
#include "mbasic/encoder/one_euro.hpp"

namespace mbasic::encoder {
namespace {

using Clock = std::chrono::steady_clock;

// The synthetic camera's truth for a frame's JSON line (--truth-out).
void add_truth(const CapturedFrame& f, nlohmann::json& line) {
  if (!f.truth) return;
  double yaw, pitch, roll;
  f.truth->pose.to_euler_deg(yaw, pitch, roll);
  const auto& t = f.truth->pose.head_to_camera.translation;
  line["truth"]["pose"] = {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
  for (const auto& row : param_table()) line["truth"]["params"][std::string(row.name)] = f.truth->params[row.id];
  line["truth"]["points"] = to_json(f.truth->points, "")["points"];
  line["truth"]["gaze"] = {{"yaw", f.truth->gaze.yaw_deg}, {"pitch", f.truth->gaze.pitch_deg}};
}

}  // namespace

LoopSettings LoopSettings::from(const EncoderOptions& o, const FrameSource& source) {
  LoopSettings s;
  s.frame_limit = o.frames_given ? o.frames : -1;
  s.no_face_skip = o.no_face_skip;
  s.smooth = o.smooth;
  s.stats_interval_s = o.stats_interval_s;
  s.fps = source.fps() > 0 ? source.fps() : o.fps;
  s.pace = !o.no_pace && (o.source.rfind("synthetic", 0) == 0 || o.source.rfind("file:", 0) == 0 ||
                          o.source.rfind("images:", 0) == 0);
  return s;
}

LoopCounters run_frames(const LoopContext& c) {
  const LoopSettings& o = c.settings;
  const Logger& logger = c.logger;
  LoopCounters n;
  const long limit = o.frame_limit;
  FaceSearchPacer pacer(o.no_face_skip);
  const auto start = Clock::now();
  auto last_stats = start;
  std::uint64_t bytes_at_stats = 0, frames_at_stats = 0;
  std::size_t held_at = c.source.live() ? c.held.size() : 0;
  PointSetFilter smoother;
  // A run of failed reads (a camera unplugged and looked for again) logs each new message
  // once, and the frame that ends it says how long it lasted. --frames counts frames read.
  std::string last_failure;
  std::uint64_t failed_run = 0;
  auto failed_since = Clock::now();
  std::int64_t ticks = 0;  // frames paced (read or not)
  while (!c.stopping && (limit < 0 || n.captured < static_cast<std::uint64_t>(limit))) {
    Result<CapturedFrame> f =
        held_at < c.held.size() ? Result<CapturedFrame>(std::move(c.held[held_at++])) : c.source.next();
    const std::int64_t capture_us = steady_now_us();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      ++n.unreadable;
      if (failed_run++ == 0) failed_since = Clock::now();
      if (f.error().message != last_failure) logger.log(LogLevel::warn, "%s", f.error().message.c_str());
      last_failure = f.error().message;
      c.io.poll();
      ++ticks;
      continue;
    }
    if (failed_run > 0)
      logger.log(LogLevel::info, "frames again from %s after %llu failed reads in %.1f s",
                 c.source.description().c_str(), static_cast<unsigned long long>(failed_run),
                 std::chrono::duration<double>(Clock::now() - failed_since).count());
    failed_run = 0;
    last_failure.clear();
    ++n.captured;
    // The RTP timestamp is the capture time on the 90 kHz clock (monotonic, so a harness on
    // the same machine can measure latency).
    const auto ts90k = static_cast<std::uint32_t>((capture_us * 9 / 100) & 0xffffffffu);
    Result<FeaturePointSet> a = make_error(ErrorCode::no_face, "no face: not searched (--no-face-skip)");
    if (pacer.search_this_frame()) {
      a = c.analysis.analyze(*f);
      pacer.searched(a.ok());
    } else {
      ++n.not_searched;
    }
    // --smooth: the One Euro filter on the points, by the frame's own capture time; a frame
    // without a face restarts it.
    if (o.smooth) {
      if (a) *a = smoother.filter(*a, f->timestamp_us * 1e-6);
      else smoother.reset();
    }
    nlohmann::json line = {{"ts90k", ts90k}, {"capture_us", capture_us}, {"index", f->index}};
    if (a) {
      ++n.analyzed;
      if (c.analysis.from_fallback()) {
        ++n.by_fallback;
        line["from_fallback"] = true;
      }
      line["points"] = to_json(*a, "")["points"];
      if (c.truth_out) add_truth(*f, line);
      for (const auto& done : c.stream.send(*a, ts90k, std::move(line)))
        if (c.truth_out) c.truth_out << done.dump() << "\n";
    } else {
      line["error"] = a.error().message;
      if (c.truth_out) {
        add_truth(*f, line);
        c.truth_out << line.dump() << "\n";
      }
    }
    c.io.poll();
    const double dt = std::chrono::duration<double>(Clock::now() - last_stats).count();
    if (o.stats_interval_s > 0 && dt >= o.stats_interval_s) {
      logger.log(LogLevel::info, "%.1f fps, %.2f kbit/s payload, %d decoders, loss reported %d",
                 (n.captured - frames_at_stats) / dt, (c.stream.payload_bytes() - bytes_at_stats) * 8 / dt / 1000,
                 static_cast<int>(c.roster.connected()), c.roster.last_report().cumulative_lost);
      last_stats = Clock::now();
      bytes_at_stats = c.stream.payload_bytes();
      frames_at_stats = n.captured;
    }
    ++ticks;
    if (o.pace)
      std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<std::int64_t>(ticks * 1e6 / o.fps)));
  }
  n.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return n;
}

nlohmann::json summary_of(const LoopCounters& n, const StreamSender& stream, const transport::MediaSender& sender,
                          const DecoderRoster& roster, double fps) {
  return {{"kind", "summary"},
          {"captured", n.captured},
          {"analyzed", n.analyzed},
          {"not_searched", n.not_searched},
          {"by_fallback", n.by_fallback},
          {"sent", stream.sent()},
          {"datagrams", stream.datagrams()},
          {"send_errors", sender.send_errors()},
          {"unreadable", n.unreadable},
          {"payload_bytes", stream.payload_bytes()},
          {"wire_bytes", stream.wire_bytes()},
          {"description_datagrams", stream.description_datagrams()},
          {"description_bytes", stream.description_bytes()},
          {"carousel_datagrams", stream.carousel_datagrams()},
          {"seconds", n.seconds},
          {"key_requests", roster.key_requests()},
          {"reports", roster.reports()},
          {"control_refused", roster.refused_connections()},
          {"fps", fps}};
}

}  // namespace mbasic::encoder
