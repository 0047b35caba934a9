#include "mbasic/decoder/renderer.hpp"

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

// The shaders are compiled once per mode and kind of surface (MODE the RenderMode's value,
// PART 0 skin, 1 mouth cavity, 2 eye; PAINT 1 for skin that may lie under the paint):
// llvmpipe runs a shader's branches on masks, so one program for every mode and part would
// pay for all their work (the paint and photo lookups, the eye's iris, the flat normal) on
// every fragment. The triangles are drawn in one range per ShadedPart.
constexpr const char* kVertexShader = R"(
layout(location = 0) in vec3 a_position;   // head frame, mm
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_colour;
layout(location = 3) in float a_part;      // 0 skin, 1 mouth cavity, 2 right eye, 3 left eye
layout(location = 4) in vec3 a_uv_seen;    // texture coordinates, and 1 where the frame saw it
layout(location = 5) in vec3 a_neutral;    // the neutral position: where the skin paint is defined
uniform mat4 u_model_view;                  // head frame -> GL eye space
uniform mat4 u_projection;
out vec3 v_eye_pos;
out vec3 v_normal;                          // GL eye space, per fragment in textured and phong
out vec3 v_uv_seen;
out vec3 v_colour;
out vec3 v_head_pos;
out vec3 v_neutral;
out float v_shade;
flat out int v_part;
flat out vec3 v_part_colour;  // the provoking vertex's colour: a mouth triangle is all of its part
const vec3 kKey = normalize(vec3(-0.4, 0.5, 0.8));
const vec3 kFill = normalize(vec3(0.6, -0.1, 0.7));
void main() {
  vec4 eye = u_model_view * vec4(a_position, 1.0);
  v_eye_pos = eye.xyz;
  v_head_pos = a_position;
  v_neutral = a_neutral;
  v_part = int(a_part + 0.5);
  vec3 n = normalize(mat3(u_model_view) * a_normal);
  v_normal = n;
  float d = max(dot(n, kKey), 0.0) * 0.7 + max(dot(n, kFill), 0.0) * 0.25;  // key and fill light
  v_shade = 0.28 + d;
  // Gouraud: light at the vertices, interpolate the colour.
  v_colour = MODE == 2 ? a_colour * v_shade : a_colour;
  v_part_colour = a_colour;
  v_uv_seen = a_uv_seen;
  gl_Position = u_projection * eye;
}
)";

// MODE 4 (phong) lights each fragment: a soft key light from the upper left and a fill from
// the right, wrapped past the terminator as skin scatters light, and a Blinn-Phong highlight
// (broad and faint on skin, tight and bright on the wet eyes and lips). Textured (3) takes
// the same per-fragment diffuse, softened: the photograph carries its own light.
constexpr const char* kFragmentShader = R"(
in vec3 v_eye_pos;
in vec3 v_normal;
in vec3 v_colour;
in vec3 v_head_pos;
in vec3 v_neutral;
in float v_shade;
flat in int v_part;
flat in vec3 v_part_colour;
in vec3 v_uv_seen;
uniform sampler2D u_texture;
uniform vec3 u_eye_centre[2];
uniform vec2 u_iris_pupil;   // radii, mm
uniform float u_mouth_front_z;  // the lips' front (head frame, mm)
uniform vec3 u_skin_tone;       // textured: the speaker's skin where the frame did not see it
uniform vec3 u_flat_colour;  // wireframe and overlays (drawn with the wireframe program)
// The skin's paint (common/head_model.hpp, region_contains) rasterised once over the
// neutral head's x-y: rgb the colour, alpha the region's z limit (0: no paint).
uniform sampler2D u_paint;
uniform vec4 u_paint_frame;  // x-y origin (mm), then texture units per mm: uv = (xy - origin) * scale
out vec4 o_colour;
const vec3 kKey = normalize(vec3(-0.4, 0.5, 0.8));
const vec3 kFill = normalize(vec3(0.6, -0.1, 0.7));
const vec3 kSkin = vec3(0.87, 0.68, 0.56);
// Diffuse light at a normal, wrapped by w (0: Lambert).
float diffuse(vec3 n, float w) {
  return clamp((dot(n, kKey) + w) / (1.0 + w), 0.0, 1.0) * 0.7 + clamp((dot(n, kFill) + w) / (1.0 + w), 0.0, 1.0) * 0.25;
}
void main() {
  if (MODE == 0) { o_colour = vec4(u_flat_colour, 1.0); return; }
  vec3 base = v_part_colour;  // the unlit surface colour
  float gloss = 0.0;          // the highlight's strength (phong)
  float sharpness = 16.0;     // and its Blinn-Phong exponent
  bool painted = false;       // skin under a region's paint (brows, lips, nostrils)
#if PART == 0
  base = v_colour;  // Gouraud's is lit at the vertices; the others' is the skin tone
  gloss = 0.07;
#if PAINT
  // Per fragment, from the neutral position: painted edges are where the regions say.
  vec4 paint = texture(u_paint, (v_neutral.xy - u_paint_frame.xy) * u_paint_frame.zw);
  if (paint.a > 0.0 && v_neutral.z >= paint.a * 255.0 - 128.0) {
    base = MODE == 2 ? paint.rgb * v_shade : paint.rgb;
    painted = true;
    if (paint.r > paint.g * 2.0) gloss = 0.18, sharpness = 40.0;  // the lips' red: moister
  }
#endif
#elif PART == 1
  // The mouth's parts: a lining triangle that shares corners with the lips' skin is lining
  // throughout (interpolated, the skin tone of those corners would spread over it). Light
  // reaches the inside through the lips only: the deeper, the darker (the back teeth and the
  // walls in shadow, the front teeth lit).
  base = v_part_colour * mix(1.0, 0.3, smoothstep(12.0, 40.0, u_mouth_front_z - v_head_pos.z));
  if (MODE == 2) base *= v_shade;
  gloss = 0.12, sharpness = 30.0;
#elif PART == 2
  // The eye: white sclera, a dark iris and a black pupil around the forward axis.
  vec3 d = v_head_pos - u_eye_centre[v_part - 2];
  float r = length(d.xy);
  base = vec3(0.92, 0.92, 0.9);
  if (d.z > 0.0 && r < u_iris_pupil.x) base = vec3(0.22, 0.14, 0.08);
  if (d.z > 0.0 && r < u_iris_pupil.y) base = vec3(0.02);
  if (MODE == 2) base *= 0.9;
  gloss = 0.6, sharpness = 90.0;
#endif
  vec3 colour = base;
  if (MODE == 1) {
    // Flat: one normal per triangle, from the screen-space derivatives of the position.
    vec3 n = normalize(cross(dFdx(v_eye_pos), dFdy(v_eye_pos)));
    float d = max(dot(n, kKey), 0.0) * 0.7 + max(dot(n, kFill), 0.0) * 0.25;
    colour = base * (0.28 + d);
  }
  if (MODE >= 3) {
    vec3 n = normalize(v_normal);
    if (MODE == 4) {
      vec3 h = normalize(kKey + normalize(-v_eye_pos));
      float highlight = gloss * pow(max(dot(n, h), 0.0), sharpness);
#if PART == 2
      colour = base * (0.7 + 0.3 * diffuse(n, 0.0)) + vec3(highlight);  // the eye lit by the room, not shaded
#else
      colour = base * (0.24 + diffuse(n, 0.35)) * vec3(1.0, 0.97, 0.95) + vec3(highlight);
#endif
    } else {
      // Textured: the speaker's frame where it saw the skin (it carries its own lighting, so
      // only a soft shading on top), the skin tone lit elsewhere; eyes and mouth as painted.
      // Unseen vertices carry (0, 0, 0) and seen ones (u, v, 1): dividing by the interpolated
      // third component averages the coordinates over the seen corners only, and that
      // component is how much of the corner weight was seen, for a soft seam to the skin tone.
      // The third component is also how far the frame is trusted there (set_texture): the
      // photograph fades into the speaker's own skin tone toward the silhouette and the hair.
      float light = 0.55 + 0.45 * diffuse(n, 0.0) / 0.95;
#if PART == 1
      colour = base * light;
#elif PART == 0
      if (!painted) base = u_skin_tone;
      colour = base * (0.6 + 0.4 * light);
#endif
#if PART != 1
      if (v_uv_seen.z > 0.01) {
        vec3 photo = texture(u_texture, v_uv_seen.xy / v_uv_seen.z).rgb * (0.6 + 0.4 * light);
        colour = mix(colour, photo, smoothstep(0.1, 0.9, v_uv_seen.z));
      }
#endif
    }
  }
  o_colour = vec4(colour, 1.0);
}
)";

// What a fragment shader does by the mesh part under it. Most of the skin (the head's back
// and sides, the cheeks, the forehead) lies under no paint and skips the lookup.
enum class ShadedPart : int { painted_skin = 0, plain_skin, mouth_cavity, eyeball };
constexpr std::array<ShadedPart, 4> kShadedParts = {ShadedPart::painted_skin, ShadedPart::plain_skin, ShadedPart::mouth_cavity,
                                                    ShadedPart::eyeball};

// The triangle's part, by its provoking (last) vertex as v_part is flat.
ShadedPart shaded_part(MeshPart p, bool under_paint) {
  switch (p) {
    case MeshPart::skin: return under_paint ? ShadedPart::painted_skin : ShadedPart::plain_skin;
    case MeshPart::mouth_cavity:
    case MeshPart::mouth_lining:
    case MeshPart::teeth:
    case MeshPart::tongue: return ShadedPart::mouth_cavity;  // lit vertex colour
    case MeshPart::eyeball_r:
    case MeshPart::eyeball_l: break;
  }
  return ShadedPart::eyeball;
}

Result<GLuint> compile(GLenum type, const char* source, RenderMode mode, ShadedPart part) {
  const int code = part == ShadedPart::mouth_cavity ? 1 : part == ShadedPart::eyeball ? 2 : 0;
  const std::string header = "#version 330 core\n#define MODE " + std::to_string(static_cast<int>(mode)) + "\n#define PART " +
                             std::to_string(code) + "\n#define PAINT " + (part == ShadedPart::painted_skin ? "1" : "0") + "\n";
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

glm::vec3 skin_colour(SkinRegion r) {
  switch (r) {
    case SkinRegion::brow: return {0.20f, 0.14f, 0.10f};
    case SkinRegion::lip: return {0.72f, 0.28f, 0.28f};
    case SkinRegion::nostril: return {0.30f, 0.17f, 0.14f};
    case SkinRegion::skin: break;
  }
  return {0.87f, 0.68f, 0.56f};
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

Result<void> HeadRenderer::set_texture(const cv::Mat& frame, const PinholeCamera& cam, const HeadPose& pose) {
  if (frame.empty() || frame.type() != CV_8UC3)
    return make_error(ErrorCode::invalid_argument, "texture: the frame must be a non-empty 8-bit BGR image");
  if (frame.cols != cam.width() || frame.rows != cam.height())
    return make_error(ErrorCode::invalid_argument, "texture: the frame's size is not the camera's");
  if (auto v = validate(pose); !v) return make_error(ErrorCode::invalid_argument, "texture: " + v.error().message);
  // Texture coordinates from the neutral head seen in the frame, each with a weight: how far
  // to trust the frame there. It fades out toward the silhouette (where a pixel smears over
  // much skin and the background bleeds in) and outside the face (above the forehead the
  // frame shows hair, below the chin collar and background), so the photograph blends into
  // the speaker's skin tone instead of ending in a seam. The eyeballs take the frame too: the
  // speaker's own irises where they were.
  const auto points = head_.feature_positions(head_.positions);
  const auto fp = [&](FeaturePointId id) { return points[index(id)]; };
  const double brow_y = std::max(fp(FeaturePointId::brow_r_mid).y, fp(FeaturePointId::brow_l_mid).y);
  const double chin_y = head_.annotation.feature_points[index(FeaturePointId::chin)].y;
  const double half_width = 0.5 * std::abs(fp(FeaturePointId::eye_l_outer).x - fp(FeaturePointId::eye_r_outer).x);
  // The face's ellipse on the neutral head (x-y): the eyes' span and a third more, brows to
  // chin and the forehead above (a third of that height).
  const double centre_y = 0.5 * (brow_y + chin_y) + 0.15 * (brow_y - chin_y);
  const double ax = 1.35 * half_width, ay = 0.5 * (brow_y - chin_y) * 1.3;
  const auto smooth = [](double e0, double e1, double x) {
    const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
    return t * t * (3 - 2 * t);
  };
  std::vector<glm::vec3> uv_seen(head_.positions.size(), glm::vec3(0.0f));
  std::size_t seen = 0;
  std::vector<cv::Vec3b> skin_pixels;
  for (std::size_t v = 0; v < head_.positions.size(); ++v) {
    const MeshPart part = head_.part[v];
    if (part != MeshPart::skin && part != MeshPart::eyeball_r && part != MeshPart::eyeball_l) continue;
    const Vec3 p(head_.positions[v].x, head_.positions[v].y, head_.positions[v].z);
    const Vec3 pc = pose.head_to_camera.apply(p);
    const Vec3 n = pose.head_to_camera.rotation * Vec3(head_.normals[v].x, head_.normals[v].y, head_.normals[v].z);
    const auto px = cam.project(pc);
    if (!px || !cam.in_image(*px)) continue;
    // Facing the camera: the normal points back along the ray.
    const double facing = smooth(0.25, 0.6, -glm::dot(n, glm::normalize(pc)));
    const double e = std::hypot(p.x / ax, (p.y - centre_y) / ay);
    const double in_face = part == MeshPart::skin ? 1.0 - smooth(0.8, 1.05, e) : 1.0;
    const double w = facing * in_face;
    if (w <= 0.0) continue;
    const double u = (px->x + 0.5) / cam.width(), t = (px->y + 0.5) / cam.height();
    uv_seen[v] = glm::vec3(static_cast<float>(u * w), static_cast<float>(t * w), static_cast<float>(w));
    if (part != MeshPart::skin) continue;
    ++seen;
    // The skin tone: the cheeks and the forehead, well inside the face, away from brows,
    // eyes, nose and lips (no region paints them).
    if (w > 0.9 && e < 0.7 && std::abs(p.x) > 0.35 * half_width &&
        std::none_of(head_.annotation.regions.begin(), head_.annotation.regions.end(),
                     [&](const RegionSpec& r) { return region_contains(r, p); }) &&
        (p.y > brow_y + 8.0 || (p.y < fp(FeaturePointId::eye_r_outer).y - 12.0 && p.y > fp(FeaturePointId::mouth_r).y)))
      skin_pixels.push_back(frame.at<cv::Vec3b>(static_cast<int>(px->y), static_cast<int>(px->x)));
  }
  if (seen < head_.skin_vertices / 10)
    return make_error(ErrorCode::degenerate, "texture: the frame sees almost none of the head (wrong pose?)");
  // The median of each channel (the frame is BGR), or the painted skin tone if none was found.
  glm::vec3 tone = skin_colour(SkinRegion::skin);
  if (skin_pixels.size() >= 20) {
    for (int c = 0; c < 3; ++c) {
      std::vector<std::uint8_t> values;
      values.reserve(skin_pixels.size());
      for (const auto& q : skin_pixels) values.push_back(q[c]);
      std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
      tone[2 - c] = values[values.size() / 2] / 255.0f;
    }
  }
  gl_->speaker_tone = tone;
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
    case RenderMode::wireframe: return "wireframe";
    case RenderMode::flat: return "flat";
    case RenderMode::gouraud: return "gouraud";
    case RenderMode::textured: return "textured";
    case RenderMode::phong: return "phong";
  }
  return "unknown";
}

HeadRenderer::HeadRenderer(const HeadModel& head, const PinholeCamera& camera) : head_(head), camera_(camera) {}
HeadRenderer::~HeadRenderer() = default;

// Long on purpose: the GL objects made in the order they depend on one another (programs per mode
// and part, buffers, textures), each failure released by RAII.
Result<std::unique_ptr<HeadRenderer>> HeadRenderer::create(const HeadModel& head, const PinholeCamera& camera, int samples) {
  if (samples < 0 || samples == 1 || samples > kMaxSamples)
    return make_error(ErrorCode::invalid_argument, "renderer: samples a pixel must be 0 (none) or 2.." + std::to_string(kMaxSamples));
  std::unique_ptr<HeadRenderer> r(new HeadRenderer(head, camera));
  r->gl_ = std::make_unique<Gl>();
  Gl& g = *r->gl_;
  for (auto mode : kAllRenderModes)
    for (auto part : kShadedParts) {
      if (mode == RenderMode::wireframe && part != ShadedPart::painted_skin) continue;  // one colour, one draw
      auto vs = compile(GL_VERTEX_SHADER, kVertexShader, mode, part);
      if (!vs) return vs.error();
      auto fs = compile(GL_FRAGMENT_SHADER, kFragmentShader, mode, part);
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

  std::vector<glm::vec3> colours(head.positions.size());
  std::vector<float> parts(head.positions.size());
  for (std::size_t v = 0; v < head.positions.size(); ++v) {
    // Teeth and tongue are shaded as the cavity is: their vertex colour, lit.
    const MeshPart part = head.part[v];
    const bool in_mouth = part == MeshPart::teeth || part == MeshPart::tongue || part == MeshPart::mouth_lining;
    parts[v] = static_cast<float>(in_mouth ? MeshPart::mouth_cavity : part);
    // The skin's regions are painted per fragment (the shader); vertices carry the skin tone.
    colours[v] = part == MeshPart::mouth_cavity ? glm::vec3(0.16f, 0.04f, 0.05f)
                 : part == MeshPart::teeth      ? glm::vec3(0.92f, 0.89f, 0.80f)
                 : part == MeshPart::tongue     ? glm::vec3(0.72f, 0.33f, 0.36f)
                 : part == MeshPart::mouth_lining ? glm::vec3(0.45f, 0.14f, 0.16f)
                                                : skin_colour(SkinRegion::skin);
  }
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
  buffer(g.colour_vbo, 2, 3, colours.data(), colours.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  buffer(g.part_vbo, 3, 1, parts.data(), parts.size() * sizeof(float), GL_STATIC_DRAW);
  const std::vector<glm::vec3> unseen(head.positions.size(), glm::vec3(0.0f));
  buffer(g.uv_vbo, 4, 3, unseen.data(), unseen.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  buffer(g.neutral_vbo, 5, 3, head.positions.data(), head.positions.size() * sizeof(glm::vec3), GL_STATIC_DRAW);
  // The paint texture: every texel of the regions' x-y bounds tested once on the CPU. A
  // triangle is under the paint when a painted texel lies within its x-y bounds (a texel's
  // margin for rounding) and its nearest vertex reaches that texel's z limit: its fragments
  // interpolate inside those bounds, so the others never take paint.
  std::vector<bool> under_paint(head.triangles.size(), false);
  {
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    for (const auto& reg : head.annotation.regions)
      for (const auto& q : reg.polyline) {
        const auto m = static_cast<float>(reg.half_width_mm);
        x0 = std::min(x0, static_cast<float>(q.x) - m), y0 = std::min(y0, static_cast<float>(q.y) - m);
        x1 = std::max(x1, static_cast<float>(q.x) + m), y1 = std::max(y1, static_cast<float>(q.y) + m);
      }
    constexpr int kPaintTexels = 512;  // about 0.2 mm a texel over a face
    std::vector<std::uint8_t> texels(std::size_t{4} * kPaintTexels * kPaintTexels, 0);
    if (x1 > x0 && y1 > y0) {
      const float sx = kPaintTexels / (x1 - x0), sy = kPaintTexels / (y1 - y0);
      for (int ty = 0; ty < kPaintTexels; ++ty)
        for (int tx = 0; tx < kPaintTexels; ++tx) {
          const Vec2 xy(x0 + (tx + 0.5) / sx, y0 + (ty + 0.5) / sy);
          for (const auto& reg : head.annotation.regions) {
            // The z limit is the texel's alpha; region_contains tests x-y at the limit itself.
            const double z_limit = region_z_limit(reg);
            if (!region_contains(reg, Vec3(xy.x, xy.y, z_limit))) continue;
            const glm::vec3 c = skin_colour(reg.region);
            std::uint8_t* t = &texels[4 * (static_cast<std::size_t>(ty) * kPaintTexels + tx)];
            t[0] = static_cast<std::uint8_t>(std::lround(c.r * 255)), t[1] = static_cast<std::uint8_t>(std::lround(c.g * 255));
            t[2] = static_cast<std::uint8_t>(std::lround(c.b * 255));
            t[3] = static_cast<std::uint8_t>(std::clamp(std::lround(z_limit + 128.0), 1L, 255L));
          }
        }
      g.paint_frame = {x0, y0, sx / kPaintTexels, sy / kPaintTexels};
      for (std::size_t k = 0; k < head.triangles.size(); ++k) {
        const auto& t = head.triangles[k];
        float lx = 1e30f, ly = 1e30f, hx = -1e30f, hy = -1e30f, hz = -1e30f;
        for (auto v : t) {
          const glm::vec3& p = head.positions[v];
          lx = std::min(lx, p.x), ly = std::min(ly, p.y), hx = std::max(hx, p.x), hy = std::max(hy, p.y), hz = std::max(hz, p.z);
        }
        const auto texel = [&](float v, float origin, float scale) {
          return std::clamp(static_cast<int>(std::floor((v - origin) * scale)), -1, kPaintTexels);
        };
        const int tx0 = std::max(texel(lx, x0, sx) - 1, 0), tx1 = std::min(texel(hx, x0, sx) + 1, kPaintTexels - 1);
        const int ty0 = std::max(texel(ly, y0, sy) - 1, 0), ty1 = std::min(texel(hy, y0, sy) + 1, kPaintTexels - 1);
        for (int ty = ty0; ty <= ty1 && !under_paint[k]; ++ty)
          for (int tx = tx0; tx <= tx1; ++tx) {
            const std::uint8_t a = texels[4 * (static_cast<std::size_t>(ty) * kPaintTexels + tx) + 3];
            if (a > 0 && hz >= a - 128.0f - 1.0f) {
              under_paint[k] = true;
              break;
            }
          }
      }
    }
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
  std::vector<std::array<std::uint32_t, 3>> sorted;
  sorted.reserve(head.triangles.size());
  for (auto part : kShadedParts) {
    g.part_first[static_cast<std::size_t>(part)] = static_cast<GLsizei>(sorted.size() * 3);
    for (std::size_t k = 0; k < head.triangles.size(); ++k)
      if (shaded_part(head.part[head.triangles[k][2]], under_paint[k]) == part) sorted.push_back(head.triangles[k]);
  }
  g.part_first.back() = static_cast<GLsizei>(sorted.size() * 3);
  glGenBuffers(1, &g.ebo);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, g.ebo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(sorted.size() * sizeof(sorted[0])), sorted.data(), GL_STATIC_DRAW);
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
      return make_error(ErrorCode::unavailable, "renderer: " + std::to_string(samples) + " samples a pixel asked, the GL offers " +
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

  // Head frame -> OpenCV camera (pose) -> GL eye space (y and z flipped).
  glm::mat4 model_view(1.0f);
  const Mat3& rot = pose.head_to_camera.rotation;
  const Vec3& t = pose.head_to_camera.translation;
  for (int c = 0; c < 3; ++c)
    for (int row = 0; row < 3; ++row) model_view[c][row] = static_cast<float>((row == 0 ? 1 : -1) * rot[c][row]);
  for (int row = 0; row < 3; ++row) model_view[3][row] = static_cast<float>((row == 0 ? 1 : -1) * t[row]);
  // The pinhole projection in clip space (pixel centres at integers, as in OpenCV).
  const float n = 50.0f, f = 5000.0f;
  glm::mat4 proj(0.0f);
  proj[0][0] = static_cast<float>(2 * camera_.fx() / w);
  proj[2][0] = static_cast<float>(1 - 2 * (camera_.cx() + 0.5) / w);
  proj[1][1] = static_cast<float>(2 * camera_.fy() / h);
  proj[2][1] = static_cast<float>(2 * (camera_.cy() + 0.5) / h - 1);
  proj[2][2] = -(f + n) / (f - n);
  proj[3][2] = -2 * f * n / (f - n);
  proj[2][3] = -1.0f;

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
      glDrawElements(GL_TRIANGLES, count, GL_UNSIGNED_INT,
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
          lines.emplace_back(s.centre.x + s.semi_axis_x_mm * std::cos(a), s.centre.y + s.semi_axis_y_mm * std::sin(a), s.centre.z + 2);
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
