// mbasic-encoder: the capture PC's daemon. Thin glue: parse, build the pipeline, run.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mbasic/encoder.hpp"

namespace {

int fail(const mbasic::Error& e, int code) {
  std::fprintf(stderr, "mbasic-encoder: %s\n", e.message.c_str());
  return code;
}

// --dump DIR: frames of the synthetic camera as PNG (with the true points drawn in a copy),
// and one JSON line of ground truth per frame in DIR/truth.jsonl.
int dump(const mbasic::encoder::EncoderOptions& o) {
  using namespace mbasic;
  const std::string prefix = "synthetic";
  if (o.source.rfind(prefix, 0) != 0)
    return fail(make_error(ErrorCode::unsupported, "source \"" + o.source + "\": only the synthetic camera is built yet"), 2);
  encoder::SyntheticCameraOptions so;
  so.script = o.source.size() > prefix.size() + 1 && o.source[prefix.size()] == ':' ? o.source.substr(prefix.size() + 1) : "talk";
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
    if (!cv::imwrite(o.dump_dir + "/" + name, f->bgr)) return fail(make_error(ErrorCode::io_error, "cannot write frames"), 6);
    cv::Mat marked = f->bgr.clone();
    for (std::size_t k = 0; k < kFeaturePointCount; ++k)
      if (f->truth.points.valid(static_cast<FeaturePointId>(k)))
        cv::circle(marked, cv::Point(static_cast<int>(std::lround(f->truth.points.position[k].x)), static_cast<int>(std::lround(f->truth.points.position[k].y))),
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
  if (!parsed->options.dump_dir.empty()) return dump(parsed->options);
  // The capture pipeline (source -> analyzer -> codec -> UDP) is not built yet: say so.
  std::fprintf(stderr, "mbasic-encoder: the capture pipeline is not implemented in this build\n");
  return 3;
}
