// mbasic-bench render: headless 640x480 frames of the default head, rendered and read back.
#include <algorithm>
#include <chrono>
#include <ctime>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "bench.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/framing.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/renderer.hpp"

namespace mbasic::bench {
namespace {

// Frame i of the bench's talking, turning head: a smile with the jaw opening and closing,
// the head swinging through +-20 degrees of yaw.
SynthesisParams talking(int i) {
  SynthesisParams p = expression_params(Expression::smile);
  p[Param::jaw] = 0.5 + 0.5 * std::sin(i * 0.3);
  return p;
}
HeadPose turning(int i) { return HeadPose::from_euler_deg(20 * std::sin(i * 0.05), 0, 0, Vec3(0, 20, 600)); }

}  // namespace

Result<nlohmann::json> run_render_bench(const Options& opt) {
  auto gl = decoder::create_headless_context();
  if (!gl) return gl.error();
  auto head = load_default_head_model();
  if (!head) return head.error();
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  auto renderer = decoder::HeadRenderer::create(*head, cam);
  if (!renderer) return renderer.error();
  const FaceModel face(*head);
  std::vector<glm::vec3> positions;
  const int frames = opt.quick ? 20 : 300;
  nlohmann::json out;
  out["gl"] = (*gl)->description();
  out["frames"] = frames;
  // The texture: a Gouraud frame of the neutral head stands in for the speaker's frame.
  {
    const HeadPose frame_pose = HeadPose::from_euler_deg(5, 0, 0, Vec3(0, 20, 600));
    face.deform({}, positions);
    auto frame = (*renderer)->render(positions, frame_pose, {});
    if (!frame) return frame.error();
    if (auto t = (*renderer)->set_texture(frame->clone(), cam, frame_pose); !t) return t.error();
  }
  for (auto mode : decoder::kAllRenderModes) {
    double best_fps = 0;
    for (int rep = 0; rep < 3; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int i = 0; i < frames; ++i) {
        // A talking, turning head: deformation and read-back are part of every frame.
        const SynthesisParams p = talking(i);
        face.deform(p, positions);
        const HeadPose pose = turning(i);
        auto img = (*renderer)->render(positions, pose, {mode, false, false});
        if (!img) return img.error();
      }
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      best_fps = std::max(best_fps, frames / s);
    }
    out[std::string(decoder::to_string(mode)) + "_640x480_fps"] = best_fps;
  }
  // The decoder's own view (framed: the face fills two thirds of the height, so about six
  // times the camera view's fragments) in its default mode, phong, against Gouraud.
  {
    decoder::FramingCamera framing(*head, cam);
    double gouraud_s = 0, phong_s = 0;
    for (int i = 0; i < frames; ++i) {
      face.deform(talking(i), positions);
      const HeadPose view = framing.frame(turning(i), 1.0 / 30);
      for (auto mode : {decoder::RenderMode::gouraud, decoder::RenderMode::phong}) {
        const auto t0 = std::chrono::steady_clock::now();
        auto img = (*renderer)->render(positions, view, {mode, false, false});
        if (!img) return img.error();
        (mode == decoder::RenderMode::phong ? phong_s : gouraud_s) +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      }
    }
    out["framed"] = {{"gouraud_640x480_fps", frames / gouraud_s},
                     {"phong_640x480_fps", frames / phong_s},
                     {"phong_vs_gouraud_fps", gouraud_s / phong_s}};
  }
  // Multisampling (the decoder's --msaa): phong and Gouraud with 4 samples a pixel, each
  // against its own mode without, frames interleaved so the machine's noise falls on both.
  {
    auto msaa = decoder::HeadRenderer::create(*head, cam, 4);
    if (!msaa) return msaa.error();
    if (auto t = (*msaa)->set_texture(cv::Mat(cam.height(), cam.width(), CV_8UC3, cv::Scalar(128, 128, 128)), cam,
                                      HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 20, 600)));
        !t)
      return t.error();
    for (auto mode : {decoder::RenderMode::gouraud, decoder::RenderMode::phong}) {
      double plain_s = 0, msaa_s = 0;
      for (int i = 0; i < frames; ++i) {
        face.deform(talking(i), positions);
        for (auto* r : {renderer->get(), msaa->get()}) {
          const auto t0 = std::chrono::steady_clock::now();
          auto img = r->render(positions, turning(i), {mode, false, false});
          if (!img) return img.error();
          (r == renderer->get() ? plain_s : msaa_s) +=
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
      }
      const std::string name(decoder::to_string(mode));
      out["msaa4"][name + "_640x480_fps"] = frames / msaa_s;
      out["msaa4"][name + "_vs_no_msaa_fps"] = plain_s / msaa_s;
    }
  }
  // One Gouraud frame at a time as the decoder renders them, every 33 ms (30 fps), against
  // back to back: per frame, wall time and the process's CPU time (all of llvmpipe's
  // threads). After the idle gap a frame costs more CPU, not more waiting: caches gone cold.
  const auto process_cpu_ms = [] {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
  };
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const int paced = opt.quick ? 10 : 90;
  for (const int gap_ms : {0, 33}) {
    std::vector<double> wall, cpu;
    for (int i = 0; i < paced; ++i) {
      if (gap_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(gap_ms));
      const double c0 = process_cpu_ms();
      const auto t0 = std::chrono::steady_clock::now();
      const SynthesisParams p = talking(i);
      face.deform(p, positions);
      const HeadPose pose = turning(i);
      decoder::RenderOptions no_read_back{decoder::RenderMode::gouraud, false, false};
      no_read_back.read_back = false;  // as the decoder draws them (a window or only the time)
      auto img = (*renderer)->render(positions, pose, no_read_back);
      if (!img) return img.error();
      wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      cpu.push_back(process_cpu_ms() - c0);
    }
    const std::string key = gap_ms > 0 ? "gouraud_every_33ms" : "gouraud_back_to_back";
    out[key] = {{"frame_ms_p50", median(wall)}, {"cpu_ms_p50", median(cpu)}, {"frames", paced}};
  }
  out["gouraud_every_33ms_vs_back_to_back"] = out["gouraud_every_33ms"]["frame_ms_p50"].get<double>() /
                                              out["gouraud_back_to_back"]["frame_ms_p50"].get<double>();
  // Each built-in head, Gouraud 640x480 with read-back, the same talking, turning frames,
  // interleaved (a frame of each in turn) so the machine's noise falls on both alike.
  {
    struct Head {
      std::string name;
      std::unique_ptr<HeadModel> model;  // where renderer and face point: it must not move
      std::unique_ptr<decoder::HeadRenderer> renderer;
      std::unique_ptr<FaceModel> face;
      double seconds = 0;
    };
    std::vector<Head> heads;
    for (const char* name : {"cgal", "makehuman"}) {
      auto h = load_built_in_head(name);
      if (!h) return h.error();
      Head entry{name, std::make_unique<HeadModel>(std::move(*h)), nullptr, nullptr};
      auto r = decoder::HeadRenderer::create(*entry.model, cam);
      if (!r) return r.error();
      entry.renderer = std::move(*r);
      entry.face = std::make_unique<FaceModel>(*entry.model);
      heads.push_back(std::move(entry));
    }
    for (int i = 0; i < frames; ++i)
      for (auto& h : heads) {
        const auto t0 = std::chrono::steady_clock::now();
        const SynthesisParams p = talking(i);
        h.face->deform(p, positions);
        const HeadPose pose = turning(i);
        auto img = h.renderer->render(positions, pose, {decoder::RenderMode::gouraud, false, false});
        if (!img) return img.error();
        h.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      }
    for (const auto& h : heads)
      out["heads"][h.name] = {{"gouraud_640x480_fps", frames / h.seconds},
                              {"vertices", h.model->positions.size()},
                              {"triangles", h.model->triangles.size()}};
    out["heads"]["makehuman_vs_cgal_fps"] = heads[0].seconds / heads[1].seconds;
  }
  return out;
}

}  // namespace mbasic::bench
