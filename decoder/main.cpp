// mbasic-decoder: the display machine's daemon. Thin glue: parse, build, run.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "daemon.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/json_file.hpp"
#include "mbasic/decoder.hpp"

namespace {

using mbasic::decoder::fail;

// The speaker's neutral points, one JSON object in the form of ../shared/FEATURE-POINTS.md.
mbasic::Result<mbasic::FeaturePointSet> read_points(const std::string& path) {
  using namespace mbasic;
  auto j = read_json_file(path, "--texture-points");
  if (!j) return j.error();
  auto points = feature_points_from_json(*j);
  if (!points) return make_error(points.error().code, "--texture-points: " + points.error().message);
  return points;
}

// The generic head adapted to the speaker of the texture frame (eye spacing, brows, nose,
// mouth), so the frame's features land on the head's.
mbasic::Result<mbasic::HeadModel> adapt_to_speaker(const std::string& points_path, const mbasic::HeadModel& generic,
                                                   const mbasic::PinholeCamera& camera) {
  using namespace mbasic;
  auto points = read_points(points_path);
  if (!points) return points.error();
  const FaceModel face(generic);
  auto shape = decoder::fit_speaker_shape(face, camera, *points);
  if (!shape) return make_error(shape.error().code, "--texture-points: " + shape.error().message);
  return decoder::adapt_head_model(generic, *shape);
}

// --texture FRAME --texture-points JSON: the pose in the frame from its feature points, then
// the frame mapped onto the head.
mbasic::Result<void> load_texture(const mbasic::decoder::StillOptions& s, const mbasic::FaceModel& face,
                                  const mbasic::PinholeCamera& camera, mbasic::decoder::HeadRenderer& renderer) {
  using namespace mbasic;
  cv::Mat frame;
  try {
    frame = cv::imread(s.texture, cv::IMREAD_COLOR);
  } catch (const cv::Exception&) {}
  if (frame.empty()) return make_error(ErrorCode::io_error, "--texture: cannot read an image from " + s.texture);
  auto points = read_points(s.texture_points);
  if (!points) return points.error();
  auto pose = decoder::solve_pose_refined(camera, *points, face.neutral_feature_points());
  if (!pose) return make_error(pose.error().code, "--texture-points: " + pose.error().message);
  return renderer.set_texture(frame, camera, pose->pose);
}

int write_image(const cv::Mat& image, const std::string& path) {
  bool written = false;
  try {
    written = cv::imwrite(path, image);
  } catch (const cv::Exception&) {
    written = false;
  }
  if (!written) return fail(mbasic::make_error(mbasic::ErrorCode::io_error, "cannot write " + path), 6);
  return 0;
}

// The still's view of a pose: framed, or the pose as given (--view).
using ViewOf = std::function<mbasic::HeadPose(const mbasic::HeadPose&)>;

// --window: the same renderer, shown; keys switch what is drawn.

int run_window(const mbasic::decoder::StillOptions& s, const mbasic::HeadModel& head, mbasic::decoder::RenderMode mode,
               mbasic::Expression expression, const mbasic::HeadPose& start_pose, const mbasic::PinholeCamera& camera,
               const ViewOf& view) {
  using namespace mbasic;
  auto window = decoder::create_window_context(s.width, s.height, "mbasic-decoder");
  if (!window) return fail(window.error(), 5);
  auto renderer = decoder::HeadRenderer::create(head, camera, s.msaa);
  if (!renderer) return fail(renderer.error(), 5);
  const FaceModel face(head);
  if (!s.texture.empty())
    if (auto t = load_texture(s, face, camera, **renderer); !t) return fail(t.error(), 4);
  decoder::RenderOptions options{mode, s.muscles, s.points};
  double yaw = 0, pitch = 0, roll = 0;
  start_pose.to_euler_deg(yaw, pitch, roll);
  const double yaw0 = yaw, pitch0 = pitch;
  std::size_t expression_index = 0;
  for (std::size_t i = 0; i < kExpressions.size(); ++i)
    if (kExpressions[i] == expression) expression_index = i;
  (*window)->on_key = [&](int key) {
    switch (key) {
      case '1':
        options.mode = decoder::RenderMode::wireframe;
        break;
      case '2':
        options.mode = decoder::RenderMode::flat;
        break;
      case '3':
        options.mode = decoder::RenderMode::gouraud;
        break;
      case '4':
        if ((*renderer)->has_texture()) options.mode = decoder::RenderMode::textured;
        break;
      case '5':
        options.mode = decoder::RenderMode::phong;
        break;
      case 'M':
        options.muscles = !options.muscles;
        break;
      case 'P':
        options.feature_points = !options.feature_points;
        break;
      case 'E':
        expression_index = (expression_index + 1) % kExpressions.size();
        break;
      case 'R':
        yaw = yaw0;
        pitch = pitch0;
        break;
      case 262:
        yaw += 5;
        break;  // right arrow
      case 263:
        yaw -= 5;
        break;  // left arrow
      case 264:
        pitch += 5;
        break;  // down arrow
      case 265:
        pitch -= 5;
        break;  // up arrow
      case 'Q':
      case 256:
        (*window)->request_close();
        break;  // Esc
      default:
        break;
    }
  };
  std::vector<glm::vec3> positions;
  cv::Mat last;
  auto t0 = std::chrono::steady_clock::now();
  int frames = 0, frames_since = 0;
  while (!(*window)->should_close()) {
    face.deform(expression_params(kExpressions[expression_index]), positions);
    const HeadPose pose = HeadPose::from_euler_deg(yaw, pitch, roll, start_pose.head_to_camera.translation);
    auto image = (*renderer)->render(positions, view(pose), options);
    if (!image) return fail(image.error(), 5);
    last = *image;
    int w = 0, h = 0;
    (*window)->framebuffer_size(w, h);
    (*renderer)->blit_to_window(w, h);
    (*window)->swap_and_poll();
    ++frames;
    ++frames_since;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (elapsed > 0.5) {
      char title[160];
      std::snprintf(title, sizeof title, "mbasic-decoder - %s, %s - %.0f fps",
                    std::string(to_string(kExpressions[expression_index])).c_str(),
                    std::string(decoder::to_string(options.mode)).c_str(), frames_since / elapsed);
      (*window)->set_title(title);
      t0 = std::chrono::steady_clock::now();
      frames_since = 0;
    }
    if (s.frames > 0 && frames >= s.frames) (*window)->request_close();
  }
  std::fprintf(stderr, "mbasic-decoder: window closed after %d frames\n", frames);
  if (s.out_given && !last.empty()) return write_image(last, s.out);
  return 0;
}

// --render-expression all --out DIR: each preset as DIR/NAME.png, and DIR/contact_sheet.png
// with all of them side by side, labelled, to judge them against each other at a glance.
int write_contact_sheet(const mbasic::decoder::StillOptions& s, const mbasic::FaceModel& face,
                        mbasic::decoder::HeadRenderer& renderer, const mbasic::HeadPose& pose,
                        mbasic::decoder::RenderMode mode) {
  using namespace mbasic;
  std::error_code ec;
  std::filesystem::create_directories(s.out, ec);
  if (ec || !std::filesystem::is_directory(s.out))
    return fail(make_error(ErrorCode::io_error,
                           "--render-expression all: --out " + s.out + " is not a folder that can be made"),
                6);
  constexpr int kColumns = 4;
  const int rows = static_cast<int>((kExpressions.size() + kColumns - 1) / kColumns);
  cv::Mat sheet(rows * s.height, kColumns * s.width, CV_8UC3, cv::Scalar(0, 0, 0));
  std::vector<glm::vec3> positions;
  for (std::size_t i = 0; i < kExpressions.size(); ++i) {
    const Expression e = kExpressions[i];
    face.deform(expression_params(e), positions);
    auto image = renderer.render(positions, pose, {mode, s.muscles, s.points});
    if (!image) return fail(image.error(), 5);
    const std::string name(to_string(e));
    if (int rc = write_image(*image, (std::filesystem::path(s.out) / (name + ".png")).string()); rc != 0) return rc;
    cv::Mat cell = sheet(cv::Rect(static_cast<int>(i % kColumns) * s.width, static_cast<int>(i / kColumns) * s.height,
                                  s.width, s.height));
    image->copyTo(cell);
    cv::putText(cell, name, cv::Point(12, 36), cv::FONT_HERSHEY_SIMPLEX, 1.0, cv::Scalar(255, 255, 255), 2,
                cv::LINE_AA);
  }
  const std::string sheet_path = (std::filesystem::path(s.out) / "contact_sheet.png").string();
  if (int rc = write_image(sheet, sheet_path); rc != 0) return rc;
  std::fprintf(stderr, "mbasic-decoder: wrote %zu expressions and %s\n", kExpressions.size(), sheet_path.c_str());
  return 0;
}

// --render-expression: the synthesizer makes an expression by itself (the paper's claim).
int render_still(const mbasic::decoder::DecoderOptions& o) {
  using namespace mbasic;
  const auto& s = *o.still;
  auto expression = expression_from_name(s.expression == "all" ? "neutral" : s.expression);
  if (!expression) return fail(expression.error(), 2);
  auto pose = decoder::parse_pose_text(s.pose_text);
  if (!pose) return fail(pose.error(), 2);
  auto mode = decoder::render_mode_from_name(s.mode);
  if (!mode) return fail(mode.error(), 2);
  auto camera = PinholeCamera::create(s.focal_px, s.width, s.height);
  if (!camera) return fail(camera.error(), 2);
  auto head = load_head_option(o.head_mesh, o.head_annotation);
  if (!head) return fail(head.error(), 4);
  if (!s.texture.empty()) {
    auto adapted = adapt_to_speaker(s.texture_points, *head, *camera);
    if (!adapted) return fail(adapted.error(), 4);
    head = std::move(*adapted);
  }
  std::optional<decoder::FramingCamera> framing;
  if (o.daemon.view == "framed") framing.emplace(*head, *camera);
  const ViewOf view = [&framing](const HeadPose& p) { return framing ? framing->frame(p, -1) : p; };
  if (s.window) return run_window(s, *head, *mode, *expression, *pose, *camera, view);
  auto gl = decoder::create_headless_context();
  if (!gl) return fail(gl.error(), 5);
  auto renderer = decoder::HeadRenderer::create(*head, *camera, s.msaa);
  if (!renderer) return fail(renderer.error(), 5);
  const FaceModel face(*head);
  if (!s.texture.empty())
    if (auto t = load_texture(s, face, *camera, **renderer); !t) return fail(t.error(), 4);
  std::vector<glm::vec3> positions;
  if (!s.video.empty()) {
    // neutral -> expression -> neutral, the head turning through the given yaw and back.
    const int frames = s.frames > 0 ? s.frames : 60;
    const bool avi = s.video.size() > 4 && s.video.substr(s.video.size() - 4) == ".avi";
    cv::VideoWriter writer(
        s.video, avi ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G') : cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 30.0,
        cv::Size(s.width, s.height));
    if (!writer.isOpened()) return fail(make_error(ErrorCode::io_error, "cannot open the video file " + s.video), 6);
    double yaw = 0, pitch = 0, roll = 0;
    pose->to_euler_deg(yaw, pitch, roll);
    const SynthesisParams target = expression_params(*expression);
    for (int i = 0; i < frames; ++i) {
      const double phase = std::sin(kPi * i / std::max(1, frames - 1));  // 0 -> 1 -> 0
      SynthesisParams p;
      for (std::size_t k = 0; k < kParamCount; ++k) p.value[k] = target.value[k] * phase;
      face.deform(p, positions);
      const HeadPose at =
          HeadPose::from_euler_deg(yaw * std::sin(2 * kPi * i / frames), pitch, roll, pose->head_to_camera.translation);
      auto image = (*renderer)->render(positions, view(at), {*mode, s.muscles, s.points});
      if (!image) return fail(image.error(), 5);
      writer.write(*image);
    }
    std::fprintf(stderr, "mbasic-decoder: wrote %s (%d frames)\n", s.video.c_str(), frames);
    return 0;
  }
  if (s.expression == "all") return write_contact_sheet(s, face, **renderer, view(*pose), *mode);
  auto params = decoder::apply_param_text(s.set_text, expression_params(*expression));
  if (!params) return fail(params.error(), 2);
  face.deform(*params, positions);
  auto image = (*renderer)->render(positions, view(*pose), {*mode, s.muscles, s.points});
  if (!image) return fail(image.error(), 5);
  if (int rc = write_image(*image, s.out); rc != 0) return rc;
  std::fprintf(stderr, "mbasic-decoder: wrote %s (%s, %s, %dx%d)\n", s.out.c_str(),
               std::string(to_string(*expression)).c_str(), std::string(decoder::to_string(*mode)).c_str(), s.width,
               s.height);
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
  if (!parsed->options.daemon.replay.empty()) return mbasic::decoder::run_replay(parsed->options);
  if (!parsed->options.daemon.connect.empty() || parsed->options.daemon.in_band)
    return mbasic::decoder::run_display_pipeline(parsed->options);
  std::fprintf(
      stderr,
      "mbasic-decoder: nothing to do: --connect HOST:PORT (an encoder), --in-band (a stream that describes itself), --replay CAPTURE or --render-expression NAME\n");
  return 2;
}
