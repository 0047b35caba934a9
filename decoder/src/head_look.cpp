#include "mbasic/decoder/head_look.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>

namespace mbasic::decoder {

// The shaders are compiled once per mode and kind of surface (MODE the RenderMode's value,
// PART 0 skin, 1 mouth cavity, 2 eye; PAINT 1 for skin that may lie under the paint):
// llvmpipe runs a shader's branches on masks, so one program for every mode and part would
// pay for all their work (the paint and photo lookups, the eye's iris, the flat normal) on
// every fragment. The triangles are drawn in one range per ShadedPart.
const char* const kHeadVertexShader = R"(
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
const char* const kHeadFragmentShader = R"(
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
  // The eye: white sclera, a dark iris and a black pupil around the forward axis, painted
  // from the neutral position: a gaze slides the eyeball's surface (common/gaze.hpp) and the
  // iris goes with it.
  vec3 d = v_neutral - u_eye_centre[v_part - 2];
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

std::string shader_defines(int mode, ShadedPart part) {
  const int code = part == ShadedPart::mouth_cavity ? 1 : part == ShadedPart::eyeball ? 2 : 0;
  return "#define MODE " + std::to_string(mode) + "\n#define PART " + std::to_string(code) + "\n#define PAINT " +
         (part == ShadedPart::painted_skin ? "1" : "0") + "\n";
}

glm::vec3 skin_colour(SkinRegion r) {
  switch (r) {
    case SkinRegion::brow:
      return {0.20f, 0.14f, 0.10f};
    case SkinRegion::lip:
      return {0.72f, 0.28f, 0.28f};
    case SkinRegion::nostril:
      return {0.30f, 0.17f, 0.14f};
    case SkinRegion::skin:
      break;
  }
  return {0.87f, 0.68f, 0.56f};
}

namespace {

// The triangle's part, by its provoking (last) vertex as v_part is flat.
ShadedPart shaded_part(MeshPart p, bool under_paint) {
  switch (p) {
    case MeshPart::skin:
      return under_paint ? ShadedPart::painted_skin : ShadedPart::plain_skin;
    case MeshPart::mouth_cavity:
    case MeshPart::mouth_lining:
    case MeshPart::teeth:
    case MeshPart::tongue:
      return ShadedPart::mouth_cavity;  // lit vertex colour
    case MeshPart::eyeball_r:
    case MeshPart::eyeball_l:
      break;
  }
  return ShadedPart::eyeball;
}

}  // namespace

// Long on purpose: the paint texture, then which triangles lie under it, then the ranges.
HeadSurface head_surface(const HeadModel& head) {
  HeadSurface out;
  out.colours.resize(head.positions.size());
  out.parts.resize(head.positions.size());
  for (std::size_t v = 0; v < head.positions.size(); ++v) {
    // Teeth and tongue are shaded as the cavity is: their vertex colour, lit.
    const MeshPart part = head.part[v];
    const bool in_mouth = part == MeshPart::teeth || part == MeshPart::tongue || part == MeshPart::mouth_lining;
    out.parts[v] = static_cast<float>(in_mouth ? MeshPart::mouth_cavity : part);
    // The skin's regions are painted per fragment (the shader); vertices carry the skin tone.
    out.colours[v] = part == MeshPart::mouth_cavity   ? glm::vec3(0.16f, 0.04f, 0.05f)
                     : part == MeshPart::teeth        ? glm::vec3(0.92f, 0.89f, 0.80f)
                     : part == MeshPart::tongue       ? glm::vec3(0.72f, 0.33f, 0.36f)
                     : part == MeshPart::mouth_lining ? glm::vec3(0.45f, 0.14f, 0.16f)
                                                      : skin_colour(SkinRegion::skin);
  }
  // The paint texture: every texel of the regions' x-y bounds tested once. A triangle is
  // under the paint when a painted texel lies within its x-y bounds (a texel's margin for
  // rounding) and its nearest vertex reaches that texel's z limit: its fragments interpolate
  // inside those bounds, so the others never take paint.
  constexpr int kTexels = HeadSurface::kPaintTexels;
  std::vector<bool> under_paint(head.triangles.size(), false);
  float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
  for (const auto& reg : head.annotation.regions)
    for (const auto& q : reg.polyline) {
      const auto m = static_cast<float>(reg.half_width_mm);
      x0 = std::min(x0, static_cast<float>(q.x) - m), y0 = std::min(y0, static_cast<float>(q.y) - m);
      x1 = std::max(x1, static_cast<float>(q.x) + m), y1 = std::max(y1, static_cast<float>(q.y) + m);
    }
  out.paint_texels.assign(std::size_t{4} * kTexels * kTexels, 0);
  std::vector<std::uint8_t>& texels = out.paint_texels;
  if (x1 > x0 && y1 > y0) {
    const float sx = kTexels / (x1 - x0), sy = kTexels / (y1 - y0);
    for (int ty = 0; ty < kTexels; ++ty)
      for (int tx = 0; tx < kTexels; ++tx) {
        const Vec2 xy(x0 + (tx + 0.5) / sx, y0 + (ty + 0.5) / sy);
        for (const auto& reg : head.annotation.regions) {
          // The z limit is the texel's alpha; region_contains tests x-y at the limit itself.
          const double z_limit = region_z_limit(reg);
          if (!region_contains(reg, Vec3(xy.x, xy.y, z_limit))) continue;
          const glm::vec3 c = skin_colour(reg.region);
          std::uint8_t* t = &texels[4 * (static_cast<std::size_t>(ty) * kTexels + tx)];
          t[0] = static_cast<std::uint8_t>(std::lround(c.r * 255)),
          t[1] = static_cast<std::uint8_t>(std::lround(c.g * 255));
          t[2] = static_cast<std::uint8_t>(std::lround(c.b * 255));
          t[3] = static_cast<std::uint8_t>(std::clamp(std::lround(z_limit + 128.0), 1L, 255L));
        }
      }
    out.paint_frame = {x0, y0, sx / kTexels, sy / kTexels};
    for (std::size_t k = 0; k < head.triangles.size(); ++k) {
      const auto& t = head.triangles[k];
      float lx = 1e30f, ly = 1e30f, hx = -1e30f, hy = -1e30f, hz = -1e30f;
      for (auto v : t) {
        const glm::vec3& p = head.positions[v];
        lx = std::min(lx, p.x), ly = std::min(ly, p.y), hx = std::max(hx, p.x), hy = std::max(hy, p.y),
        hz = std::max(hz, p.z);
      }
      const auto texel = [&](float v, float origin, float scale) {
        return std::clamp(static_cast<int>(std::floor((v - origin) * scale)), -1, kTexels);
      };
      const int tx0 = std::max(texel(lx, x0, sx) - 1, 0), tx1 = std::min(texel(hx, x0, sx) + 1, kTexels - 1);
      const int ty0 = std::max(texel(ly, y0, sy) - 1, 0), ty1 = std::min(texel(hy, y0, sy) + 1, kTexels - 1);
      for (int ty = ty0; ty <= ty1 && !under_paint[k]; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx) {
          const std::uint8_t a = texels[4 * (static_cast<std::size_t>(ty) * kTexels + tx) + 3];
          if (a > 0 && hz >= a - 128.0f - 1.0f) {
            under_paint[k] = true;
            break;
          }
        }
    }
  }
  out.triangles.reserve(head.triangles.size());
  for (auto part : kShadedParts) {
    out.part_first[static_cast<std::size_t>(part)] = out.triangles.size() * 3;
    for (std::size_t k = 0; k < head.triangles.size(); ++k)
      if (shaded_part(head.part[head.triangles[k][2]], under_paint[k]) == part)
        out.triangles.push_back(head.triangles[k]);
  }
  out.part_first.back() = out.triangles.size() * 3;
  const auto& eyes = head.annotation.eyes;
  for (int e = 0; e < 2; ++e) out.eye_centres[e] = glm::vec3(eyes[e].centre);
  out.iris_radius_mm = static_cast<float>(eyes[0].iris_radius_mm);
  out.pupil_radius_mm = static_cast<float>(eyes[0].pupil_radius_mm);
  out.mouth_front_z = static_cast<float>(head.annotation.feature_points[index(FeaturePointId::lip_upper_r)].z);
  return out;
}

namespace {
// Whether the segment from the camera (the origin) to p crosses the triangle (a, b, c) before
// p (Moeller-Trumbore), all in the camera frame.
bool occludes(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 e1 = b - a, e2 = c - a, h = glm::cross(p, e2);
  const double det = glm::dot(e1, h);
  if (std::abs(det) < 1e-12) return false;
  const Vec3 s = -a;
  const double u = glm::dot(s, h) / det;
  if (u < 0 || u > 1) return false;
  const Vec3 q = glm::cross(s, e1);
  const double v = glm::dot(p, q) / det;
  if (v < 0 || u + v > 1) return false;
  const double t = glm::dot(e2, q) / det;  // along the segment: 0 the camera, 1 p
  return t > 1e-6 && t < 1 - 1e-4;
}

// Eyeball the lids hide in the frame took the lids' colour; a gaze turns it into the opening,
// where the eye then looks narrower (cap13 with the eyes on: 3 false blinks of dlib's on the
// display, against none; cap12 7 against 1). So hidden eyeball takes the texture of the
// nearest eyeball the frame saw, of its eye: the speaker's sclera where the eye turns.
void extend_eyes_under_lids(const HeadModel& head, const HeadPose& pose, std::vector<glm::vec3>& uv_seen) {
  std::vector<std::array<Vec3, 3>> lids;  // skin triangles about the eyes, in the camera frame
  for (const auto& tri : head.triangles) {
    if (tri[0] >= head.skin_vertices || tri[1] >= head.skin_vertices || tri[2] >= head.skin_vertices) continue;
    const Vec3 a(head.positions[tri[0]]);
    bool near = false;
    for (const auto& eye : head.annotation.eyes)
      near |= std::abs(a.x - eye.centre.x) < 25 && std::abs(a.y - eye.centre.y) < 20 && a.z > eye.centre.z;
    if (!near) continue;
    lids.push_back({pose.head_to_camera.apply(a), pose.head_to_camera.apply(Vec3(head.positions[tri[1]])),
                    pose.head_to_camera.apply(Vec3(head.positions[tri[2]]))});
  }
  std::array<std::vector<std::uint32_t>, 2> seen, hidden;
  for (std::uint32_t v = 0; v < head.positions.size(); ++v) {
    const MeshPart part = head.part[v];
    if (part != MeshPart::eyeball_r && part != MeshPart::eyeball_l) continue;
    const int e = part == MeshPart::eyeball_r ? 0 : 1;
    const Vec3 pc = pose.head_to_camera.apply(Vec3(head.positions[v]));
    const bool covered =
        std::any_of(lids.begin(), lids.end(), [&](const auto& t) { return occludes(pc, t[0], t[1], t[2]); });
    (covered || uv_seen[v].z <= 0 ? hidden : seen)[e].push_back(v);
  }
  for (int e = 0; e < 2; ++e)
    for (const auto v : hidden[e]) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto w : seen[e]) {
        const double d = glm::length(head.positions[v] - head.positions[w]);
        if (d < best) best = d, uv_seen[v] = uv_seen[w];
      }
    }
}
}  // namespace

Result<FrameTexture> frame_texture(const HeadModel& head_, const PinholeCamera& cam, const HeadPose& pose,
                                   const PixelReader& pixel_rgb, bool eyes_turn) {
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
  std::vector<std::array<std::uint8_t, 3>> skin_pixels;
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
      skin_pixels.push_back(pixel_rgb(static_cast<int>(px->x), static_cast<int>(px->y)));
  }
  if (seen < head_.skin_vertices / 10)
    return make_error(ErrorCode::degenerate, "texture: the frame sees almost none of the head (wrong pose?)");
  // The median of each channel, or the painted skin tone if none was found.
  glm::vec3 tone = skin_colour(SkinRegion::skin);
  if (skin_pixels.size() >= 20) {
    for (int c = 0; c < 3; ++c) {
      std::vector<std::uint8_t> values;
      values.reserve(skin_pixels.size());
      for (const auto& q : skin_pixels) values.push_back(q[c]);
      std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
      tone[c] = values[values.size() / 2] / 255.0f;
    }
  }
  if (eyes_turn) extend_eyes_under_lids(head_, pose, uv_seen);
  FrameTexture out;
  out.uv_seen = std::move(uv_seen);
  out.tone = tone;
  return out;
}

glm::mat4 gl_model_view(const HeadPose& pose) {
  glm::mat4 model_view(1.0f);
  const Mat3& rot = pose.head_to_camera.rotation;
  const Vec3& t = pose.head_to_camera.translation;
  for (int c = 0; c < 3; ++c)
    for (int row = 0; row < 3; ++row) model_view[c][row] = static_cast<float>((row == 0 ? 1 : -1) * rot[c][row]);
  for (int row = 0; row < 3; ++row) model_view[3][row] = static_cast<float>((row == 0 ? 1 : -1) * t[row]);
  return model_view;
}

glm::mat4 gl_projection(const PinholeCamera& camera) {
  const int w = camera.width(), h = camera.height();
  const float n = 50.0f, f = 5000.0f;  // mm: nearer than any face, farther than any room
  glm::mat4 proj(0.0f);
  proj[0][0] = static_cast<float>(2 * camera.fx() / w);
  proj[2][0] = static_cast<float>(1 - 2 * (camera.cx() + 0.5) / w);
  proj[1][1] = static_cast<float>(2 * camera.fy() / h);
  proj[2][1] = static_cast<float>(2 * (camera.cy() + 0.5) / h - 1);
  proj[2][2] = -(f + n) / (f - n);
  proj[3][2] = -2 * f * n / (f - n);
  proj[2][3] = -1.0f;
  return proj;
}

}  // namespace mbasic::decoder
