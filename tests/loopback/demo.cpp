// The demo video of mbasic-loopback --demo: like the paper's Fig. 7, side by side, the camera
// frame with the 22 points the analyzer found, the wireframe head with its muscles, the
// Gouraud head and the head textured with the speaker's first frame, all driven by what the
// decoder decoded. The camera frames are rendered again from the same seeded script (the
// synthetic camera is deterministic), so the encoder did not have to store them.
#include "demo.hpp"

#include <filesystem>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/pose.hpp"
#include "mbasic/decoder/renderer.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"

namespace mbasic::loopback {
namespace {

HeadPose pose_of(const nlohmann::json& j) {
  return HeadPose::from_euler_deg(j.at("yaw").get<double>(), j.at("pitch").get<double>(), j.at("roll").get<double>(),
                                  Vec3(j.at("x").get<double>(), j.at("y").get<double>(), j.at("z").get<double>()));
}

SynthesisParams params_of(const nlohmann::json& j) {
  SynthesisParams p;
  for (const auto& row : param_table()) p[row.id] = j.at(std::string(row.name)).get<double>();
  return p;
}

void label(cv::Mat& img, const std::string& text) {
  cv::putText(img, text, {12, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(img, text, {12, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
}

// The points the encoder sent with a frame (none: an empty set).
FeaturePointSet sent_points(const nlohmann::json& line) {
  if (!line.contains("points")) return {};
  auto p = feature_points_from_json({{"ok", true}, {"points", line.at("points")}});
  return p ? *p : FeaturePointSet{};
}

// The texture from the first frame with a whole face, posed from its own points, as the
// decoder does; whether it took.
bool texture_from(decoder::HeadRenderer& renderer, const cv::Mat& frame, const PinholeCamera& camera,
                  const FaceModel& face, const FeaturePointSet& points) {
  if (!points.core_complete()) return false;
  auto pose = decoder::solve_pose_refined(camera, points, face.neutral_feature_points());
  return pose && renderer.set_texture(frame.clone(), camera, pose->pose).ok();
}

// What the encoder saw and sent, by RTP timestamp; what the decoder made of it, in order.
struct RunLines {
  std::map<std::uint32_t, const nlohmann::json*> sent;
  std::vector<const nlohmann::json*> decoded;
};
Result<RunLines> index_run(const std::string& out_dir, const std::vector<nlohmann::json>& truth,
                           const std::vector<nlohmann::json>& decoded) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return make_error(ErrorCode::io_error, "cannot create " + out_dir);
  RunLines run;
  for (const auto& t : truth)
    if (t.contains("ts90k") && t.contains("index")) run.sent[t.at("ts90k").get<std::uint32_t>()] = &t;
  for (const auto& d : decoded)
    if (d.value("kind", "") == "params") run.decoded.push_back(&d);
  if (run.decoded.empty()) return make_error(ErrorCode::not_found, "demo: the decoder decoded nothing");
  return run;
}

// The demo video and its stills: every frame to the video, every `still_every`-th to a PNG (six at most).
class DemoWriter {
 public:
  DemoWriter(std::string out_dir, int still_every) : out_dir_(std::move(out_dir)), still_every_(still_every) {}
  bool open(double fps, cv::Size size) {
    return video_.open(out_dir_ + "/demo.avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, size);
  }
  void write(const cv::Mat& frame) {
    video_.write(frame);
    if (written_ % still_every_ == 0 && stills_ < 6) {
      char name[64];
      std::snprintf(name, sizeof name, "/still_%03d.png", written_);
      cv::imwrite(out_dir_ + name, frame);
      ++stills_;
    }
    ++written_;
  }
  nlohmann::json summary(bool textured) const {
    return {{"video", out_dir_ + "/demo.avi"}, {"frames", written_}, {"stills", stills_}, {"textured", textured}};
  }

 private:
  std::string out_dir_;
  int still_every_;
  cv::VideoWriter video_;
  int written_ = 0, stills_ = 0;
};

}  // namespace

// Long on purpose: the demo video's layout, panel by panel.
Result<nlohmann::json> compose_demo(const DemoInput& in) {
  auto run = index_run(in.out_dir, in.truth, in.decoded);
  if (!run) return run.error();
  const auto& [sent, decoded] = *run;

  encoder::SyntheticCameraOptions so = in.camera;
  auto cam = encoder::SyntheticCamera::create(so);
  if (!cam) return cam.error();
  auto gl = decoder::create_headless_context();
  if (!gl) return gl.error();
  auto head = load_head_option(in.decoder_head, "");
  if (!head) return head.error();
  const FaceModel face(*head);
  const PinholeCamera camera = (*cam)->camera();
  auto renderer = decoder::HeadRenderer::create(*head, camera);
  if (!renderer) return renderer.error();

  DemoWriter out(in.out_dir, 45);
  if (!out.open(so.fps, cv::Size(2 * so.width, 2 * so.height)))
    return make_error(ErrorCode::io_error, "cannot write " + in.out_dir + "/demo.avi");

  std::uint64_t camera_index = 0;
  encoder::SyntheticFrame frame;
  bool textured = false;
  std::vector<glm::vec3> positions;
  for (const auto* d : decoded) {
    auto it = sent.find(d->at("ts90k").get<std::uint32_t>());
    if (it == sent.end()) continue;
    const auto want = it->second->at("index").get<std::uint64_t>();
    // The camera frame of this index: the camera runs forward to it.
    while (camera_index <= want) {
      auto f = (*cam)->next();
      if (!f) return f.error();
      frame = std::move(*f);
      ++camera_index;
    }
    const FeaturePointSet analyzed = sent_points(*it->second);
    if (!textured) textured = texture_from(**renderer, frame.bgr, camera, face, analyzed);
    const HeadPose pose = pose_of(d->at("pose"));
    face.deform(params_of(d->at("params")), positions);
    auto wire = (*renderer)->render(positions, pose, {decoder::RenderMode::wireframe, true, false});
    auto gouraud = (*renderer)->render(positions, pose, {decoder::RenderMode::gouraud, false, false});
    if (!wire || !gouraud) return make_error(ErrorCode::unavailable, "demo: rendering failed");
    cv::Mat wire_img = wire->clone(), gouraud_img = gouraud->clone(), tex_img;
    if (textured) {
      auto t = (*renderer)->render(positions, pose, {decoder::RenderMode::textured, false, false});
      if (!t) return t.error();
      tex_img = t->clone();
    } else {
      tex_img = cv::Mat(gouraud_img.size(), gouraud_img.type(), cv::Scalar(40, 40, 40));
    }
    cv::Mat camera_img = encoder::draw_points(frame.bgr, analyzed);
    label(camera_img, "camera + 22 points (encoder)");
    label(wire_img, "wireframe + muscles (decoder)");
    label(gouraud_img, "Gouraud (decoder)");
    label(tex_img, textured ? "textured (decoder)" : "textured: waiting for a face");
    cv::Mat top, bottom, grid;
    cv::hconcat(camera_img, wire_img, top);
    cv::hconcat(gouraud_img, tex_img, bottom);
    cv::vconcat(top, bottom, grid);
    out.write(grid);
  }
  return out.summary(textured);
}

// Long on purpose: the file demo's loop, frame by frame, beside compose_demo's.
Result<nlohmann::json> compose_file_demo(const FileDemoInput& in) {
  auto run = index_run(in.out_dir, in.truth, in.decoded);
  if (!run) return run.error();
  const auto& [sent, decoded] = *run;
  cv::VideoCapture cap(in.video, cv::CAP_FFMPEG);
  if (!cap.isOpened()) return make_error(ErrorCode::io_error, "demo: cannot open " + in.video);
  const int width = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
  const int height = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  const double fps = cap.get(cv::CAP_PROP_FPS) > 0 ? cap.get(cv::CAP_PROP_FPS) : 25.0;
  auto camera = PinholeCamera::create(width, width, height);
  if (!camera) return camera.error();
  auto gl = decoder::create_headless_context();
  if (!gl) return gl.error();
  auto head = load_head_option(in.decoder_head, "");
  if (!head) return head.error();
  const FaceModel face(*head);
  auto renderer = decoder::HeadRenderer::create(*head, *camera);
  if (!renderer) return renderer.error();
  DemoWriter out(in.out_dir, 75);
  if (!out.open(fps, cv::Size(3 * width, height)))
    return make_error(ErrorCode::io_error, "cannot write " + in.out_dir + "/demo.avi");
  std::int64_t at = -1;
  cv::Mat frame;
  bool textured = false;
  std::vector<glm::vec3> positions;
  for (const auto* d : decoded) {
    auto it = sent.find(d->at("ts90k").get<std::uint32_t>());
    if (it == sent.end()) continue;
    const auto want = it->second->at("index").get<std::int64_t>();
    if (want <= at) continue;
    while (at < want) {
      if (!cap.read(frame) || frame.empty())
        return make_error(ErrorCode::io_error, "demo: " + in.video + " ended before frame " + std::to_string(want));
      ++at;
    }
    const FeaturePointSet analyzed = sent_points(*it->second);
    if (!textured) textured = texture_from(**renderer, frame, *camera, face, analyzed);
    const HeadPose pose = pose_of(d->at("pose"));
    face.deform(params_of(d->at("params")), positions);
    auto phong = (*renderer)->render(positions, pose, {decoder::RenderMode::phong, false, false});
    if (!phong) return make_error(ErrorCode::unavailable, "demo: rendering failed");
    cv::Mat phong_img = phong->clone(), tex_img;
    if (textured) {
      auto t = (*renderer)->render(positions, pose, {decoder::RenderMode::textured, false, false});
      if (!t) return t.error();
      tex_img = t->clone();
    } else {
      tex_img = cv::Mat(phong_img.size(), phong_img.type(), cv::Scalar(40, 40, 40));
    }
    cv::Mat camera_img = encoder::draw_points(frame, analyzed);
    label(camera_img, "camera + 22 points (encoder)");
    label(tex_img, textured ? "textured (decoder)" : "textured: waiting for a face");
    label(phong_img, "phong (decoder)");
    cv::Mat row;
    cv::hconcat(std::vector<cv::Mat>{camera_img, tex_img, phong_img}, row);
    out.write(row);
  }
  return out.summary(textured);
}

}  // namespace mbasic::loopback
