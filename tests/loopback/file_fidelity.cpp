#include "file_fidelity.hpp"

#include <cstdio>
#include <filesystem>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "dlib_judge.hpp"
#include "fidelity.hpp"
#include "gaze_series.hpp"
#include "judged_series.hpp"
#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::loopback {
namespace {}  // namespace

Result<nlohmann::json> file_fidelity(const FileFidelityInput& in) {
  // Which source frame each render shows: the render's timestamp, the encoder's line for it.
  std::map<std::uint32_t, std::int64_t> index_of;
  for (const auto& t : in.truth)
    if (t.contains("ts90k") && t.contains("index"))
      index_of[t.at("ts90k").get<std::uint32_t>()] = t.at("index").get<std::int64_t>();
  std::vector<std::pair<std::int64_t, std::size_t>> shown;  // (source frame, render number), fresh renders only
  std::size_t render = 0;
  for (const auto& d : in.decoded) {
    if (d.value("kind", "") != "render") continue;
    const std::size_t k = render++;
    if (!d.value("fresh", false)) continue;
    auto it = index_of.find(d.at("ts90k").get<std::uint32_t>());
    if (it != index_of.end()) shown.emplace_back(it->second, k);
  }
  if (shown.empty())
    return make_error(ErrorCode::not_found, "fidelity: the decoder rendered none of the source's frames");
  cv::VideoCapture cap(in.video, cv::CAP_FFMPEG);
  if (!cap.isOpened()) return make_error(ErrorCode::io_error, "fidelity: cannot open " + in.video);
  auto on_camera = encoder::make_extractor("mesh");
  auto on_display = encoder::make_extractor("mesh");
  if (!on_camera) return on_camera.error();
  if (!on_display) return on_display.error();
  testing::FidelitySeries series;
  // The judge: one instance a side (each remembers where its last face was).
  std::vector<testing::DlibJudge> judges;
  for (int side = 0; in.judge && side < 2; ++side) {
    auto j = testing::DlibJudge::create();
    if (!j) return j.error();
    judges.push_back(std::move(*j));
  }
  const double clip_fps = cap.get(cv::CAP_PROP_FPS);
  testing::JudgedSeries judged(in.fps > 0 ? in.fps : clip_fps > 0 ? clip_fps : 25.0);
  testing::GazeSeries gaze;
  std::int64_t at = -1;
  cv::Mat frame;
  for (const auto& [index, k] : shown) {
    if (index < at) continue;  // renders in order; a repeat of an older frame is not news
    while (at < index) {
      if (!cap.read(frame) || frame.empty())
        return make_error(ErrorCode::io_error,
                          "fidelity: " + in.video + " ended before frame " + std::to_string(index));
      ++at;
    }
    char name[64];
    std::snprintf(name, sizeof name, "/frame_%06zu.png", k);
    const cv::Mat rendered = cv::imread(in.rendered_dir + name, cv::IMREAD_COLOR);
    if (rendered.empty())
      return make_error(ErrorCode::io_error, "fidelity: no rendered frame " + in.rendered_dir + name);
    auto seen = testing::track_face(**on_camera, frame);
    if (!seen) return seen.error();
    auto again = testing::track_face(**on_display, rendered);
    if (!again) return again.error();
    if (*seen && *again) series.add(**seen, **again);
    if (*seen && *again) gaze.add(static_cast<int>(index), (*seen)->points, (*again)->points);
    if (judges.empty()) continue;
    auto on_camera_judged = judges[0].judge(frame);
    if (!on_camera_judged) return on_camera_judged.error();
    auto on_display_judged = judges[1].judge(rendered);
    if (!on_display_judged) return on_display_judged.error();
    if (*on_camera_judged && *on_display_judged)
      judged.add(static_cast<int>(index), (*on_camera_judged)->points, (*on_display_judged)->points, nullptr,
                 *seen ? &(*seen)->points : nullptr);
  }
  nlohmann::json out = series.summary();
  out["frames_shown"] = shown.size();
  if (in.judge) {
    out["judged"] = judged.summary();
    out["judged"]["judge"] = "dlib";
    out["judged"]["gaze"] = gaze.summary();
    if (!in.plot_path.empty() && judged.size() > 0) {
      if (auto p = judged.plot(in.plot_path, std::filesystem::path(in.video).filename().string()); !p) return p.error();
      out["judged"]["plot"] = in.plot_path;
    }
  }
  return out;
}

}  // namespace mbasic::loopback
