// mbasic-bench render: headless 640x480 frames of the default head, rendered and read back.
#include <chrono>

#include "bench.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/renderer.hpp"

namespace mbasic::bench {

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
  for (auto mode : {decoder::RenderMode::wireframe, decoder::RenderMode::flat, decoder::RenderMode::gouraud,
                    decoder::RenderMode::textured}) {
    double best_fps = 0;
    for (int rep = 0; rep < 3; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int i = 0; i < frames; ++i) {
        // A talking, turning head: deformation and read-back are part of every frame.
        SynthesisParams p = expression_params(Expression::smile);
        p[Param::jaw] = 0.5 + 0.5 * std::sin(i * 0.3);
        face.deform(p, positions);
        const HeadPose pose = HeadPose::from_euler_deg(20 * std::sin(i * 0.05), 0, 0, Vec3(0, 20, 600));
        auto img = (*renderer)->render(positions, pose, {mode, false, false});
        if (!img) return img.error();
      }
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      best_fps = std::max(best_fps, frames / s);
    }
    out[std::string(decoder::to_string(mode)) + "_640x480_fps"] = best_fps;
  }
  return out;
}

}  // namespace mbasic::bench
