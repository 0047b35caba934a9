#include "mbasic/decoder/renderer.hpp"

#include "mbasic/decoder/head_look.hpp"

#include <epoxy/gl.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>

#include <glm/geometric.hpp>
#include <glm/mat4x4.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace mbasic::decoder {
namespace {

Result<GLuint> compile(GLenum type, const char* source, RenderMode mode, ShadedPart part) {
  const std::string header = "#version 330 core\n" + shader_defines(static_cast<int>(mode), part);
  const char* parts[] = {header.c_str(), source};
  const GLuint s = glCreateShader(type);
  glShaderSource(s, 2, parts, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetShaderInfoLog(s, sizeof log, nullptr, log);
    glDeleteShader(s);
    return make_error(ErrorCode::unavailable, std::string("renderer: shader does not compile: ") + log);
  }
  return s;
}

}  // namespace

struct HeadRenderer::Gl {
  // By RenderMode and ShadedPart; overlays use a wireframe one (flat colour).
  std::array<std::array<GLuint, 4>, kRenderModes> programs{};
  // The triangles sorted by ShadedPart (of the provoking, last, vertex: v_part is flat):
  // part k's are indices [part_first[k], part_first[k + 1]).
  std::array<GLsizei, 5> part_first{};
  GLuint vao = 0, position_vbo = 0, normal_vbo = 0, colour_vbo = 0, part_vbo = 0, uv_vbo = 0, neutral_vbo = 0, ebo = 0;
  GLuint paint_texture = 0;
  glm::vec4 paint_frame{0.0f, 0.0f, 0.0f, 0.0f};  // x-y origin (mm), texture units per mm
  GLuint texture = 0;
  glm::vec3 speaker_tone{0.87f, 0.68f, 0.56f};  // the frame's skin tone (set_texture)
  GLuint line_vao = 0, line_vbo = 0;
  GLuint fbo = 0, colour_rb = 0, depth_rb = 0;
  // Multisampled: fbo's buffers hold the samples, resolved into resolve_fbo after each frame;
  // else resolve_fbo is fbo. Reads (the pixels, a window's blit) come from resolve_fbo.
  GLuint resolve_fbo = 0, resolve_rb = 0;
  int samples = 0;
  GLsizei index_count = 0;
  ~Gl() {
    for (const auto& by_part : programs)
      for (GLuint p : by_part) glDeleteProgram(p);
    GLuint buffers[] = {position_vbo, normal_vbo, colour_vbo, part_vbo, uv_vbo, neutral_vbo, ebo, line_vbo};
    glDeleteBuffers(8, buffers);
    glDeleteTextures(1, &texture);
    glDeleteTextures(1, &paint_texture);
    GLuint arrays[] = {vao, line_vao};
    glDeleteVertexArrays(2, arrays);
    GLuint rbs[] = {colour_rb, depth_rb, resolve_rb};
    glDeleteRenderbuffers(3, rbs);
    if (resolve_fbo != fbo) glDeleteFramebuffers(1, &resolve_fbo);
    glDeleteFramebuffers(1, &fbo);
  }
};

void HeadRenderer::blit_to_window(int ww, int wh) const {
  const int w = camera_.width(), h = camera_.height();
  const double scale = std::min(double(ww) / w, double(wh) / h);
  const int dw = static_cast<int>(w * scale), dh = static_cast<int>(h * scale);
  const int x0 = (ww - dw) / 2, y0 = (wh - dh) / 2;
  glBindFramebuffer(GL_READ_FRAMEBUFFER, gl_->resolve_fbo);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  glViewport(0, 0, ww, wh);
  glClearColor(0, 0, 0, 1);
  glClear(GL_COLOR_BUFFER_BIT);
  glBlitFramebuffer(0, 0, w, h, x0, y0, x0 + dw, y0 + dh, GL_COLOR_BUFFER_BIT, GL_LINEAR);
  glBindFramebuffer(GL_FRAMEBUFFER, gl_->fbo);
}

Result<void> HeadRenderer::set_texture(const cv::Mat& frame, const PinholeCamera& cam, const HeadPose& pose,
                                       bool eyes_turn) {
  if (frame.empty() || frame.type() != CV_8UC3)
    return make_error(ErrorCode::invalid_argument, "texture: the frame must be a non-empty 8-bit BGR image");
  if (frame.cols != cam.width() || frame.rows != cam.height())
    return make_error(ErrorCode::invalid_argument, "texture: the frame's size is not the camera's");
  if (auto v = validate(pose); !v) return make_error(ErrorCode::invalid_argument, "texture: " + v.error().message);
  auto seen = frame_texture(
      head_, cam, pose,
      [&](int x, int y) {
        const auto& bgr = frame.at<cv::Vec3b>(y, x);
        return std::array<std::uint8_t, 3>{bgr[2], bgr[1], bgr[0]};
      },
      eyes_turn);
  if (!seen) return seen.error();
  const std::vector<glm::vec3>& uv_seen = seen->uv_seen;
  gl_->speaker_tone = seen->tone;
  Gl& g = *gl_;
  glBindBuffer(GL_ARRAY_BUFFER, g.uv_vbo);
  glBufferSubData(GL_ARRAY_BUFFER, 0, static_cast<GLsizeiptr>(uv_seen.size() * sizeof(glm::vec3)), uv_seen.data());
  cv::Mat rgb;
  cv::cvtColor(frame, rgb, cv::COLOR_BGR2RGB);  // rows top first: v = 0 is the top, as the coordinates
  if (!g.texture) glGenTextures(1, &g.texture);
  glBindTexture(GL_TEXTURE_2D, g.texture);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, rgb.cols, rgb.rows, 0, GL_RGB, GL_UNSIGNED_BYTE, rgb.data);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  has_texture_ = true;
  return {};
}

Result<void> HeadRenderer::set_camera(const PinholeCamera& camera) {
  if (camera.width() != camera_.width() || camera.height() != camera_.height())
    return make_error(ErrorCode::invalid_argument, "renderer: the camera's image size is not the framebuffer's");
  camera_ = camera;
  return {};
}

Result<void> HeadRenderer::warm_up(RenderMode mode) {
  RenderOptions o{mode, false, false};
  o.read_back = false;
  auto r = render(head_.positions, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), o);
  if (!r) return r.error();
  return {};
}

Result<RenderMode> render_mode_from_name(std::string_view name) {
  for (auto m : kAllRenderModes)
    if (to_string(m) == name) return m;
  return make_error(ErrorCode::not_found,
                    "unknown render mode \"" + std::string(name) + "\" (wireframe, flat, gouraud, textured, phong)");
}

std::string_view to_string(RenderMode mode) noexcept {
  switch (mode) {
    case RenderMode::wireframe:
      return "wireframe";
    case RenderMode::flat:
      return "flat";
    case RenderMode::gouraud:
      return "gouraud";
    case RenderMode::textured:
      return "textured";
    case RenderMode::phong:
      return "phong";
  }
  return "unknown";
}

HeadRenderer::HeadRenderer(const HeadModel& head, const PinholeCamera& camera) : head_(head), camera_(camera) {}
HeadRenderer::~HeadRenderer() = default;

// Long on purpose: the GL objects made in the order they depend on one another (programs per mode
// and part, buffers, textures), each failure released by RAII.
Result<std::unique_ptr<HeadRenderer>> HeadRenderer::create(const HeadModel& head, const PinholeCamera& camera,
                                                           int samples) {
  if (samples < 0 || samples == 1 || samples > kMaxSamples)
    return make_error(ErrorCode::invalid_argument,
                      "renderer: samples a pixel must be 0 (none) or 2.." + std::to_string(kMaxSamples));
  std::unique_ptr<HeadRenderer> r(new HeadRenderer(head, camera));
  r->gl_ = std::make_unique<Gl>();
  Gl& g = *r->gl_;
  for (auto mode : kAllRenderModes)
    for (auto part : kShadedParts) {
      if (mode == RenderMode::wireframe && part != ShadedPart::painted_skin) continue;  // one colour, one draw
      auto vs = compile(GL_VERTEX_SHADER, kHeadVertexShader, mode, part);
      if (!vs) return vs.error();
      auto fs = compile(GL_FRAGMENT_SHADER, kHeadFragmentShader, mode, part);
      if (!fs) {
        glDeleteShader(*vs);
        return fs.error();
      }
      GLuint& program = g.programs[static_cast<std::size_t>(mode)][static_cast<std::size_t>(part)];
      program = glCreateProgram();
      glAttachShader(program, *vs);
      glAttachShader(program, *fs);
      glLinkProgram(program);
      glDeleteShader(*vs);
      glDeleteShader(*fs);
      GLint linked = 0;
      glGetProgramiv(program, GL_LINK_STATUS, &linked);
      if (!linked) return make_error(ErrorCode::unavailable, "renderer: shaders do not link");
    }

  const HeadSurface surface = head_surface(head);
  glGenVertexArrays(1, &g.vao);
  glBindVertexArray(g.vao);
  auto buffer = [](GLuint& id, GLuint location, int components, const void* data, std::size_t bytes, GLenum usage) {
    glGenBuffers(1, &id);
    glBindBuffer(GL_ARRAY_BUFFER, id);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(bytes), data, usage);
    glEnableVertexAttribArray(location);
    glVertexAttribPointer(location, components, GL_FLOAT, GL_FALSE, 0, nullptr);
  };
  buffer(g.position_vbo, 0, 3, head.positions.data(), head.positions.size() * sizeof(glm::vec3), GL_DYNAMIC_DRAW);
  buffer(g.normal_vbo, 1, 3, head.normals.data(), head.normals.size() * sizeof(glm::vec3), GL_DYNAMIC_DRAW);
  buffer(g.colour_vbo, 2, 3, surface.colours.data(), surface.colours.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  buffer(g.part_vbo, 3, 1, surface.parts.data(), surface.parts.size() * sizeof(float), GL_STATIC_DRAW);
  const std::vector<glm::vec3> unseen(head.positions.size(), glm::vec3(0.0f));
  buffer(g.uv_vbo, 4, 3, unseen.data(), unseen.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  buffer(g.neutral_vbo, 5, 3, head.positions.data(), head.positions.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  {
    constexpr int kPaintTexels = HeadSurface::kPaintTexels;
    const std::vector<std::uint8_t>& texels = surface.paint_texels;
    g.paint_frame = surface.paint_frame;
    glGenTextures(1, &g.paint_texture);
    glBindTexture(GL_TEXTURE_2D, g.paint_texture);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, kPaintTexels, kPaintTexels, 0, GL_RGBA, GL_UNSIGNED_BYTE, texels.data());
    // Nearest: a painted edge stays an edge (a texel is a fifth of a millimetre).
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_BORDER);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_BORDER);
    const float no_paint[4] = {0, 0, 0, 0};
    glTexParameterfv(GL_TEXTURE_2D, GL_TEXTURE_BORDER_COLOR, no_paint);
  }
  const auto& sorted = surface.triangles;
  for (std::size_t k = 0; k < g.part_first.size(); ++k) g.part_first[k] = static_cast<GLsizei>(surface.part_first[k]);
  glGenBuffers(1, &g.ebo);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, g.ebo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(sorted.size() * sizeof(sorted[0])), sorted.data(),
               GL_STATIC_DRAW);
  g.index_count = static_cast<GLsizei>(sorted.size() * 3);
  glGenVertexArrays(1, &g.line_vao);
  glBindVertexArray(g.line_vao);
  glGenBuffers(1, &g.line_vbo);
  glBindBuffer(GL_ARRAY_BUFFER, g.line_vbo);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  glBindVertexArray(0);

  if (samples > 0) {
    GLint max_samples = 0;
    glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
    if (samples > max_samples)
      return make_error(ErrorCode::unavailable, "renderer: " + std::to_string(samples) +
                                                    " samples a pixel asked, the GL offers " +
                                                    std::to_string(max_samples));
  }
  g.samples = samples;
  glGenFramebuffers(1, &g.fbo);
  glBindFramebuffer(GL_FRAMEBUFFER, g.fbo);
  glGenRenderbuffers(1, &g.colour_rb);
  glBindRenderbuffer(GL_RENDERBUFFER, g.colour_rb);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_RGBA8, camera.width(), camera.height());
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, g.colour_rb);
  glGenRenderbuffers(1, &g.depth_rb);
  glBindRenderbuffer(GL_RENDERBUFFER, g.depth_rb);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT24, camera.width(), camera.height());
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, g.depth_rb);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
    return make_error(ErrorCode::unavailable, "renderer: the offscreen framebuffer is incomplete");
  g.resolve_fbo = g.fbo;
  if (samples > 0) {
    glGenFramebuffers(1, &g.resolve_fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, g.resolve_fbo);
    glGenRenderbuffers(1, &g.resolve_rb);
    glBindRenderbuffer(GL_RENDERBUFFER, g.resolve_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, camera.width(), camera.height());
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, g.resolve_rb);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      return make_error(ErrorCode::unavailable, "renderer: the resolve framebuffer is incomplete");
    glBindFramebuffer(GL_FRAMEBUFFER, g.fbo);
  }
  return r;
}

// Long on purpose: one frame's GL state and draws by part, in the order the pipeline needs them.
Result<cv::Mat> HeadRenderer::render(const std::vector<glm::vec3>& positions, const HeadPose& pose,
                                     const RenderOptions& options) {
  if (positions.size() != head_.positions.size())
    return make_error(ErrorCode::invalid_argument, "renderer: vertex count does not match the head model");
  if (auto v = validate(pose); !v) return make_error(ErrorCode::invalid_argument, "renderer: " + v.error().message);
  if (options.mode == RenderMode::textured && !has_texture_)
    return make_error(ErrorCode::invalid_argument, "renderer: textured mode needs set_texture() first");
  Gl& g = *gl_;
  const int w = camera_.width(), h = camera_.height();
  compute_vertex_normals(positions, head_.triangles, normals_);

  const glm::mat4 model_view = gl_model_view(pose);
  const glm::mat4 proj = gl_projection(camera_);

  glBindFramebuffer(GL_FRAMEBUFFER, g.fbo);
  glViewport(0, 0, w, h);
  glEnable(GL_DEPTH_TEST);
  // The surfaces face outward (build_head_model winds them so; the mouth's inside faces into
  // the mouth): filled modes skip the triangles turned away, about a quarter of the frame's
  // time on MakeHuman's head. Wireframe draws every edge, as the paper's figure.
  if (options.mode == RenderMode::wireframe) glDisable(GL_CULL_FACE);
  else glEnable(GL_CULL_FACE);
  glClearColor(options.background.r, options.background.g, options.background.b, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  // The mode's program for a part, or a wireframe one for overlays: every uniform it reads.
  auto use_program = [&](RenderMode mode, ShadedPart part) {
    const GLuint program = g.programs[static_cast<std::size_t>(mode)][static_cast<std::size_t>(part)];
    glUseProgram(program);
    glUniformMatrix4fv(glGetUniformLocation(program, "u_model_view"), 1, GL_FALSE, &model_view[0][0]);
    glUniformMatrix4fv(glGetUniformLocation(program, "u_projection"), 1, GL_FALSE, &proj[0][0]);
    glUniform3f(glGetUniformLocation(program, "u_flat_colour"), 0.75f, 0.85f, 0.75f);
    if (mode == RenderMode::wireframe) return program;
    const auto& eyes = head_.annotation.eyes;
    const float eye_centres[6] = {static_cast<float>(eyes[0].centre.x), static_cast<float>(eyes[0].centre.y),
                                  static_cast<float>(eyes[0].centre.z), static_cast<float>(eyes[1].centre.x),
                                  static_cast<float>(eyes[1].centre.y), static_cast<float>(eyes[1].centre.z)};
    glUniform3fv(glGetUniformLocation(program, "u_eye_centre"), 2, eye_centres);
    glUniform2f(glGetUniformLocation(program, "u_iris_pupil"), static_cast<float>(eyes[0].iris_radius_mm),
                static_cast<float>(eyes[0].pupil_radius_mm));
    glUniform1f(glGetUniformLocation(program, "u_mouth_front_z"),
                static_cast<float>(head_.annotation.feature_points[index(FeaturePointId::lip_upper_r)].z));
    glUniform3fv(glGetUniformLocation(program, "u_skin_tone"), 1, &g.speaker_tone[0]);
    glUniform1i(glGetUniformLocation(program, "u_texture"), 0);
    glUniform1i(glGetUniformLocation(program, "u_paint"), 1);
    glUniform4fv(glGetUniformLocation(program, "u_paint_frame"), 1, &g.paint_frame[0]);
    return program;
  };
  glActiveTexture(GL_TEXTURE1);
  glBindTexture(GL_TEXTURE_2D, g.paint_texture);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, g.texture);

  glBindVertexArray(g.vao);
  glBindBuffer(GL_ARRAY_BUFFER, g.position_vbo);
  glBufferSubData(GL_ARRAY_BUFFER, 0, static_cast<GLsizeiptr>(positions.size() * sizeof(glm::vec3)), positions.data());
  glBindBuffer(GL_ARRAY_BUFFER, g.normal_vbo);
  glBufferSubData(GL_ARRAY_BUFFER, 0, static_cast<GLsizeiptr>(normals_.size() * sizeof(glm::vec3)), normals_.data());
  glPolygonMode(GL_FRONT_AND_BACK, options.mode == RenderMode::wireframe ? GL_LINE : GL_FILL);
  if (options.mode == RenderMode::wireframe) {
    use_program(options.mode, ShadedPart::painted_skin);  // one colour for every part: one draw
    glDrawElements(GL_TRIANGLES, g.index_count, GL_UNSIGNED_INT, nullptr);
  } else {
    for (auto part : kShadedParts) {
      const auto k = static_cast<std::size_t>(part);
      const GLsizei count = g.part_first[k + 1] - g.part_first[k];
      if (count == 0) continue;
      use_program(options.mode, part);
      glDrawElements(
          GL_TRIANGLES, count, GL_UNSIGNED_INT,
          reinterpret_cast<const void*>(static_cast<std::uintptr_t>(g.part_first[k]) * sizeof(std::uint32_t)));
    }
  }
  glPolygonMode(GL_FRONT_AND_BACK, GL_FILL);

  // Overlays, on top of everything.
  auto draw_lines = [&](const std::vector<glm::vec3>& pts, GLenum prim, glm::vec3 colour) {
    if (pts.empty()) return;
    glDisable(GL_DEPTH_TEST);
    const GLuint program = use_program(RenderMode::wireframe, ShadedPart::painted_skin);
    glUniform3f(glGetUniformLocation(program, "u_flat_colour"), colour.r, colour.g, colour.b);
    glBindVertexArray(g.line_vao);
    glBindBuffer(GL_ARRAY_BUFFER, g.line_vbo);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(pts.size() * sizeof(glm::vec3)), pts.data(), GL_STREAM_DRAW);
    glVertexAttrib3f(1, 0, 0, 1);
    glVertexAttrib3f(2, 1, 1, 1);
    glVertexAttrib1f(3, 0);
    glVertexAttrib3f(4, 0, 0, 0);
    glDrawArrays(prim, 0, static_cast<GLsizei>(pts.size()));
    glEnable(GL_DEPTH_TEST);
  };
  if (options.muscles) {
    std::vector<glm::vec3> lines;
    for (const auto& m : head_.annotation.linear_muscles) {
      lines.emplace_back(m.attachment.x, m.attachment.y, m.attachment.z);
      lines.emplace_back(m.insertion.x, m.insertion.y, m.insertion.z);
    }
    for (const auto& s : head_.annotation.sphincters)
      for (int k = 0; k < 24; ++k)
        for (int e = 0; e < 2; ++e) {
          const double a = 2 * kPi * (k + e) / 24;
          lines.emplace_back(s.centre.x + s.semi_axis_x_mm * std::cos(a), s.centre.y + s.semi_axis_y_mm * std::sin(a),
                             s.centre.z + 2);
        }
    draw_lines(lines, GL_LINES, {0.9f, 0.25f, 0.2f});
  }
  if (options.feature_points) {
    std::vector<glm::vec3> dots;
    for (const auto& p : head_.feature_positions(positions)) dots.emplace_back(p.x, p.y, p.z);
    glPointSize(5.0f);
    draw_lines(dots, GL_POINTS, {0.2f, 1.0f, 0.3f});
  }

  if (g.samples > 0) {
    glBindFramebuffer(GL_READ_FRAMEBUFFER, g.fbo);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, g.resolve_fbo);
    glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    glBindFramebuffer(GL_FRAMEBUFFER, g.resolve_fbo);
  }
  if (!options.read_back) {
    glFinish();
    if (glGetError() != GL_NO_ERROR) return make_error(ErrorCode::unavailable, "renderer: OpenGL reported an error");
    return cv::Mat();
  }
  cv::Mat rgba(h, w, CV_8UC4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data);
  if (glGetError() != GL_NO_ERROR) return make_error(ErrorCode::unavailable, "renderer: OpenGL reported an error");
  cv::Mat bgr;
  cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
  cv::flip(bgr, bgr, 0);  // GL's first row is the bottom one
  return bgr;
}

}  // namespace mbasic::decoder
