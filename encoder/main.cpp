// mbasic-encoder: the capture PC's daemon. Thin glue: parse, build the pipeline, run.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "daemon.hpp"
#include "mbasic/encoder.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/encoder/one_euro.hpp"
#include "mbasic/encoder/v4l2_source.hpp"

namespace {

using mbasic::encoder::fail;

// --dump DIR: frames of the synthetic camera as PNG (with the true points drawn in a copy),
// and one JSON line of ground truth per frame in DIR/truth.jsonl.
int dump(const mbasic::encoder::EncoderOptions& o) {
  using namespace mbasic;
  const std::string prefix = "synthetic";
  if (o.source.rfind(prefix, 0) != 0)
    return fail(
        make_error(ErrorCode::unsupported, "source \"" + o.source + "\": only the synthetic camera is built yet"), 2);
  encoder::SyntheticCameraOptions so;
  so.script = o.source.size() > prefix.size() + 1 && o.source[prefix.size()] == ':' ? o.source.substr(prefix.size() + 1)
                                                                                    : "talk";
  so.seed = o.seed;
  so.cluttered_background = o.cluttered;
  so.noise_sigma = o.noise;
  auto cam = encoder::SyntheticCamera::create(so);
  if (!cam) return fail(cam.error(), cam.error().code == ErrorCode::unavailable ? 5 : 2);
  std::error_code ec;
  std::filesystem::create_directories(o.dump_dir, ec);
  std::ofstream truth(o.dump_dir + "/truth.jsonl");
  if (ec || !truth) return fail(make_error(ErrorCode::io_error, "cannot write to " + o.dump_dir), 6);
  for (int i = 0; i < o.frames; ++i) {
    auto f = (*cam)->next();
    if (!f) return fail(f.error(), 5);
    char name[64];
    std::snprintf(name, sizeof name, "frame_%05d.png", i);
    if (!cv::imwrite(o.dump_dir + "/" + name, f->bgr))
      return fail(make_error(ErrorCode::io_error, "cannot write frames"), 6);
    cv::Mat marked = f->bgr.clone();
    for (std::size_t k = 0; k < kFeaturePointCount; ++k)
      if (f->truth.points.valid(static_cast<FeaturePointId>(k)))
        cv::circle(marked,
                   cv::Point(static_cast<int>(std::lround(f->truth.points.position[k].x)),
                             static_cast<int>(std::lround(f->truth.points.position[k].y))),
                   2, cv::Scalar(0, 255, 0), cv::FILLED);
    std::snprintf(name, sizeof name, "points_%05d.png", i);
    cv::imwrite(o.dump_dir + "/" + name, marked);
    nlohmann::json j = to_json(f->truth.points, name);
    double yaw, pitch, roll;
    f->truth.pose.to_euler_deg(yaw, pitch, roll);
    const auto& t = f->truth.pose.head_to_camera.translation;
    j["time_s"] = f->time_s;
    j["pose"] = {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
    for (const auto& row : param_table()) j["params"][std::string(row.name)] = f->truth.params[row.id];
    truth << j.dump() << "\n";
  }
  std::fprintf(stderr, "mbasic-encoder: wrote %d frames and their truth to %s\n", o.frames, o.dump_dir.c_str());
  return 0;
}

// --list-formats DEVICE: what a V4L2 camera offers.
int list_formats(const std::string& device) {
  auto formats = mbasic::encoder::V4l2Source::list_formats(device);
  if (!formats) return fail(formats.error(), formats.error().code == mbasic::ErrorCode::not_found ? 7 : 8);
  for (const auto& f : *formats) {
    std::printf("%s  %s", f.fourcc.c_str(), f.description.c_str());
    for (const auto& [w, h] : f.sizes) std::printf("  %dx%d", w, h);
    std::printf("\n");
  }
  return 0;
}

// --analyze: the source's frames through the analyzer, one JSON line each (--json), drawn
// copies (--draw DIR); no network. Exit 0 when every frame was read (faces or not), 6 when
// a drawing cannot be written, 7 when the source cannot be opened.
int analyze(const mbasic::encoder::EncoderOptions& o) {
  using namespace mbasic;
  auto source = encoder::open_source(o.source, encoder::source_options(o));
  if (!source) return fail(source.error(), source.error().code == ErrorCode::unavailable ? 8 : 7);
  auto extractor = encoder::make_extractor(o.extractor, !o.no_tracking);
  if (!extractor) return fail(extractor.error(), 7);
  if (!o.draw_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.draw_dir, ec);
    if (ec) return fail(make_error(ErrorCode::io_error, "cannot create " + o.draw_dir), 6);
  }
  encoder::PointSetFilter smoother;
  const bool endless =
      o.source.rfind("synthetic", 0) == 0 || o.source.rfind("v4l2", 0) == 0 || o.source.rfind("gst", 0) == 0;
  const long limit = o.frames_given || endless ? o.frames : -1;
  long done = 0, faces = 0, bad = 0;
  for (; limit < 0 || done < limit; ++done) {
    auto frame = (*source)->next();
    if (!frame && frame.error().code == ErrorCode::end_of_stream) break;
    char fallback[32];
    std::snprintf(fallback, sizeof fallback, "frame_%05ld.png", done);
    nlohmann::json line;
    if (!frame) {
      // A frame that cannot be read: say so for this frame and go on with the next.
      ++bad;
      line = {{"image", fallback}, {"ok", false}, {"error", frame.error().message}};
      if (o.json) std::printf("%s\n", line.dump().c_str());
      else std::fprintf(stderr, "mbasic-encoder: %s\n", frame.error().message.c_str());
      continue;
    }
    const std::string name = frame->name.empty() ? fallback : frame->name;
    auto a = (*extractor)->analyze(frame->bgr);
    FeaturePointSet points;
    if (a) {
      ++faces;
      points = o.smooth ? smoother.filter(a->points, frame->timestamp_us * 1e-6) : a->points;
      line = to_json(points, name);
      const auto& r = a->assumptions;
      line["tracked"] = a->tracked;
      line["eyes_from_eye_detector"] = a->eyes_from_eye_detector;
      line["from_fallback"] = a->from_fallback;
      // null: the backend cannot check that assumption (not "met").
      const auto seen = [&](std::uint8_t bit, bool met) {
        return (r.checked & bit) ? nlohmann::json(met) : nlohmann::json(nullptr);
      };
      using AR = encoder::AssumptionReport;
      line["assumptions"] = {{"a_face_centred", seen(AR::kA, r.face_centred)},
                             {"b_face_large_enough", seen(AR::kB, r.face_large_enough)},
                             {"c_features_visible", seen(AR::kC, r.features_visible)},
                             {"d_no_dark_glasses", seen(AR::kD, r.no_dark_glasses)},
                             {"e_axis_upright", seen(AR::kE, r.axis_upright)},
                             {"face_area_fraction", r.face_area_fraction},
                             {"roll_deg", r.axis_angle_deg}};
    } else {
      if (o.smooth) smoother.reset();
      line = {{"image", name}, {"ok", false}, {"error", a.error().message}};
    }
    if (o.json) std::printf("%s\n", line.dump().c_str());
    if (!o.draw_dir.empty()) {
      const cv::Mat drawn = encoder::draw_points(frame->bgr, points);
      const std::string out =
          o.draw_dir + "/" + std::filesystem::path(name).replace_extension(".png").filename().string();
      if (!cv::imwrite(out, drawn)) return fail(make_error(ErrorCode::io_error, "cannot write " + out), 6);
    }
  }
  std::fflush(stdout);
  std::fprintf(stderr, "mbasic-encoder: analyzed %ld frames with %s: %ld with a face, %ld unreadable\n", done,
               std::string((*extractor)->name()).c_str(), faces, bad);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  const auto parsed = mbasic::encoder::parse_command_line(args);
  if (!parsed) {
    std::fprintf(stderr, "%s\nRun with --help for usage.\n", parsed.error().message.c_str());
    return 2;
  }
  if (parsed->exit_now) {
    std::fputs(parsed->text.c_str(), stdout);
    return 0;
  }
  if (!parsed->options.list_formats.empty()) return list_formats(parsed->options.list_formats);
  if (!parsed->options.dump_dir.empty()) return dump(parsed->options);
  if (parsed->options.analyze) return analyze(parsed->options);
  return mbasic::encoder::run_capture_pipeline(parsed->options);
}
