// mbasic-decoder: the display machine's daemon. Thin glue: parse, build, run.
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder.hpp"

namespace {

int fail(const mbasic::Error& e, int code) {
  std::fprintf(stderr, "mbasic-decoder: %s\n", e.message.c_str());
  return code;
}

// --render-expression: the synthesizer makes an expression by itself (the paper's claim).
int render_still(const mbasic::decoder::DecoderOptions& o) {
  using namespace mbasic;
  const auto& s = *o.still;
  auto expression = expression_from_name(s.expression);
  if (!expression) return fail(expression.error(), 2);
  auto pose = decoder::parse_pose_text(s.pose_text);
  if (!pose) return fail(pose.error(), 2);
  auto mode = decoder::render_mode_from_name(s.mode);
  if (!mode) return fail(mode.error(), 2);
  auto camera = PinholeCamera::create(s.focal_px, s.width, s.height);
  if (!camera) return fail(camera.error(), 2);
  auto head = o.head_mesh.empty() ? load_default_head_model() : load_head_model(o.head_mesh, o.head_annotation);
  if (!head) return fail(head.error(), 4);
  auto gl = decoder::create_headless_context();
  if (!gl) return fail(gl.error(), 5);
  auto renderer = decoder::HeadRenderer::create(*head, *camera);
  if (!renderer) return fail(renderer.error(), 5);
  const FaceModel face(*head);
  std::vector<glm::vec3> positions;
  face.deform(expression_params(*expression), positions);
  auto image = (*renderer)->render(positions, *pose, {*mode, s.muscles, s.points});
  if (!image) return fail(image.error(), 5);
  bool written = false;
  try {
    written = cv::imwrite(s.out, *image);
  } catch (const cv::Exception&) {
    written = false;
  }
  if (!written) return fail(make_error(ErrorCode::io_error, "cannot write " + s.out), 6);
  std::fprintf(stderr, "mbasic-decoder: wrote %s (%s, %s, %dx%d)\n", s.out.c_str(), std::string(to_string(*expression)).c_str(),
               std::string(decoder::to_string(*mode)).c_str(), s.width, s.height);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  const auto parsed = mbasic::decoder::parse_command_line(args);
  if (!parsed) {
    std::fprintf(stderr, "%s\nRun with --help for usage.\n", parsed.error().message.c_str());
    return 2;
  }
  if (parsed->exit_now) {
    std::fputs(parsed->text.c_str(), stdout);
    return 0;
  }
  if (parsed->options.still) return render_still(parsed->options);
  // The display pipeline (UDP -> codec -> pose -> muscles -> render) is not built yet: say so.
  std::fprintf(stderr, "mbasic-decoder: the display pipeline is not implemented in this build\n");
  return 3;
}
