// The browser viewer's WebAssembly interface (viewer.js calls it): a C API over WebViewer,
// each call on the handle mb_create returned. Pointers into the viewer's own buffers stay
// valid until its next call that changes them (a datagram, a key, the neutral pixels).
#include <emscripten/emscripten.h>

#include <cstdlib>
#include <memory>
#include <string>

#include "web_viewer.hpp"

namespace {

using mbasic::decoder::web::WebViewer;

struct Handle {
  std::unique_ptr<WebViewer> viewer;
  std::string error, text;
  std::array<float, 32> view{};  // model-view then projection, column-major
  std::array<float, 16> look{};
};

std::int64_t to_us(double ms) { return static_cast<std::int64_t>(ms * 1000.0); }

// viewer.js reads these two outcomes by number.
static_assert(static_cast<int>(WebViewer::Outcome::neutral_frame) == 8);
static_assert(static_cast<int>(WebViewer::Outcome::session) == 9);

}  // namespace

extern "C" {

EMSCRIPTEN_KEEPALIVE void* mb_alloc(int bytes) { return std::malloc(bytes > 0 ? static_cast<std::size_t>(bytes) : 1); }
EMSCRIPTEN_KEEPALIVE void mb_free(void* p) { std::free(p); }

EMSCRIPTEN_KEEPALIVE Handle* mb_create(const char* obj, int obj_bytes, const char* annotation, int annotation_bytes) {
  auto* h = new Handle;
  auto v = WebViewer::create(std::string_view(obj, static_cast<std::size_t>(obj_bytes)),
                             std::string_view(annotation, static_cast<std::size_t>(annotation_bytes)));
  if (v) h->viewer = std::move(*v);
  else h->error = v.error().message;
  return h;
}
EMSCRIPTEN_KEEPALIVE void mb_destroy(Handle* h) { delete h; }
EMSCRIPTEN_KEEPALIVE const char* mb_error(Handle* h) { return h->error.c_str(); }

// 64 hexadecimal digits (the encoder's key file), or "" for an unauthenticated stream. 0 ok.
EMSCRIPTEN_KEEPALIVE int mb_set_key(Handle* h, const char* hex) {
  const std::string text(hex);
  if (text.empty()) {
    h->viewer->set_key(std::nullopt);
    return 0;
  }
  auto key = mbasic::protocol::parse_key_file_text(text);
  if (!key) {
    h->error = key.error().message;
    return -1;
  }
  h->viewer->set_key(*key);
  return 0;
}

// now_ms: the page's clock (performance.now()). The outcome: StreamOutcome's number.
EMSCRIPTEN_KEEPALIVE int mb_datagram(Handle* h, const std::uint8_t* bytes, int n, double now_ms) {
  return static_cast<int>(
      h->viewer->on_datagram(std::span<const std::uint8_t>(bytes, static_cast<std::size_t>(n)), to_us(now_ms)));
}
EMSCRIPTEN_KEEPALIVE int mb_tick(Handle* h, double now_ms) {
  return static_cast<int>(h->viewer->on_tick(to_us(now_ms)));
}
EMSCRIPTEN_KEEPALIVE void mb_set_playout_delay(Handle* h, double ms) { h->viewer->set_playout_delay_us(to_us(ms)); }
// The frames the last call decoded, oldest first: their lines (kind, ts90k, state_hash, key,
// pose, params: WebViewer::last_frame_json's).
EMSCRIPTEN_KEEPALIVE int mb_frame_count(Handle* h) { return static_cast<int>(h->viewer->frame_lines().size()); }
EMSCRIPTEN_KEEPALIVE const char* mb_frame_line(Handle* h, int k) {
  return h->viewer->frame_lines().at(static_cast<std::size_t>(k)).c_str();
}

EMSCRIPTEN_KEEPALIVE int mb_vertex_count(Handle* h) { return static_cast<int>(h->viewer->head().positions.size()); }
EMSCRIPTEN_KEEPALIVE const float* mb_positions(Handle* h) { return &h->viewer->positions()[0].x; }
EMSCRIPTEN_KEEPALIVE const float* mb_normals(Handle* h) { return &h->viewer->normals()[0].x; }
EMSCRIPTEN_KEEPALIVE const float* mb_neutral_positions(Handle* h) { return &h->viewer->head().positions[0].x; }
EMSCRIPTEN_KEEPALIVE const float* mb_colours(Handle* h) { return &h->viewer->surface().colours[0].x; }
EMSCRIPTEN_KEEPALIVE const float* mb_parts(Handle* h) { return h->viewer->surface().parts.data(); }
EMSCRIPTEN_KEEPALIVE const std::uint32_t* mb_triangles(Handle* h) { return h->viewer->surface().triangles[0].data(); }
EMSCRIPTEN_KEEPALIVE int mb_part_first(Handle* h, int k) {
  return static_cast<int>(h->viewer->surface().part_first.at(static_cast<std::size_t>(k)));
}
EMSCRIPTEN_KEEPALIVE const std::uint32_t* mb_edges(Handle* h) { return h->viewer->edges().data(); }
EMSCRIPTEN_KEEPALIVE int mb_edge_index_count(Handle* h) { return static_cast<int>(h->viewer->edges().size()); }
EMSCRIPTEN_KEEPALIVE const std::uint8_t* mb_paint_texels(Handle* h) { return h->viewer->surface().paint_texels.data(); }
EMSCRIPTEN_KEEPALIVE int mb_paint_size() { return mbasic::decoder::HeadSurface::kPaintTexels; }

// The uniforms from the head: paint frame (4), eye centres (6), iris and pupil radii, the
// lips' front z, the skin tone (3: the speaker's once textured).
EMSCRIPTEN_KEEPALIVE const float* mb_look(Handle* h) {
  const auto& s = h->viewer->surface();
  const auto& t = h->viewer->texture();
  const glm::vec3 tone = t ? t->tone : mbasic::decoder::skin_colour(mbasic::SkinRegion::skin);
  h->look = {s.paint_frame.x,
             s.paint_frame.y,
             s.paint_frame.z,
             s.paint_frame.w,
             s.eye_centres[0].x,
             s.eye_centres[0].y,
             s.eye_centres[0].z,
             s.eye_centres[1].x,
             s.eye_centres[1].y,
             s.eye_centres[1].z,
             s.iris_radius_mm,
             s.pupil_radius_mm,
             s.mouth_front_z,
             tone.r,
             tone.g,
             tone.b};
  return h->look.data();
}

EMSCRIPTEN_KEEPALIVE int mb_camera_width(Handle* h) { return h->viewer->camera() ? h->viewer->camera()->width() : 0; }
EMSCRIPTEN_KEEPALIVE int mb_camera_height(Handle* h) { return h->viewer->camera() ? h->viewer->camera()->height() : 0; }
// The matrices to draw the latest frame with (null before a session); framed: the decoder's
// default view; dt_s: since the last call (negative: the first).
EMSCRIPTEN_KEEPALIVE const float* mb_view(Handle* h, int framed, double dt_s) {
  if (!h->viewer->camera()) return nullptr;
  const glm::mat4 mv = mbasic::decoder::gl_model_view(h->viewer->view_pose(framed != 0, dt_s));
  const glm::mat4 proj = mbasic::decoder::gl_projection(*h->viewer->camera());
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      h->view[static_cast<std::size_t>(4 * c + r)] = mv[c][r],
                                               h->view[static_cast<std::size_t>(16 + 4 * c + r)] = proj[c][r];
  return h->view.data();
}

EMSCRIPTEN_KEEPALIVE const char* mb_summary_json(Handle* h) { return (h->text = h->viewer->summary_json()).c_str(); }

EMSCRIPTEN_KEEPALIVE const std::uint8_t* mb_neutral_jpeg(Handle* h) { return h->viewer->neutral_jpeg().data(); }
EMSCRIPTEN_KEEPALIVE int mb_neutral_jpeg_bytes(Handle* h) { return static_cast<int>(h->viewer->neutral_jpeg().size()); }
// The decoded neutral frame, RGBA: 0 once the texture is set.
EMSCRIPTEN_KEEPALIVE int mb_set_neutral_pixels(Handle* h, const std::uint8_t* rgba, int w, int ht) {
  auto ok =
      h->viewer->set_neutral_pixels(std::span<const std::uint8_t>(rgba, static_cast<std::size_t>(w) * ht * 4), w, ht);
  if (!ok) {
    h->error = ok.error().message;
    return -1;
  }
  return 0;
}
EMSCRIPTEN_KEEPALIVE const float* mb_uv_seen(Handle* h) {
  return h->viewer->texture() ? &h->viewer->texture()->uv_seen[0].x : nullptr;
}

// A shader of the desktop renderer's for WebGL 2: GLSL ES 3.00, its mode and part defined.
EMSCRIPTEN_KEEPALIVE const char* mb_shader(Handle* h, int vertex, int mode, int part) {
  h->text = std::string("#version 300 es\nprecision highp float;\nprecision highp int;\n") +
            mbasic::decoder::shader_defines(mode, static_cast<mbasic::decoder::ShadedPart>(part)) +
            (vertex ? mbasic::decoder::kHeadVertexShader : mbasic::decoder::kHeadFragmentShader);
  return h->text.c_str();
}

}  // extern "C"
