#pragma once
// Renders the (deformed) head as the camera of a PinholeCamera would see it, into an
// offscreen framebuffer, in the paper's modes: wireframe, flat, Gouraud; with the muscles
// as thin lines (the paper's Fig. 7c) and the feature points on top when asked.
// Needs a current GlContext (gl_context.hpp).

#include <cstddef>
#include <memory>
#include <vector>

#include <glm/vec3.hpp>
#include <opencv2/core/mat.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

// The paper's modes (wireframe, flat, Gouraud: lit at the vertices), the speaker's texture,
// and phong: lit per fragment, with highlights.
enum class RenderMode { wireframe, flat, gouraud, textured, phong };
inline constexpr std::size_t kRenderModes = 5;
inline constexpr RenderMode kAllRenderModes[kRenderModes] = {
    RenderMode::wireframe, RenderMode::flat, RenderMode::gouraud, RenderMode::textured, RenderMode::phong};
Result<RenderMode> render_mode_from_name(std::string_view name);
std::string_view to_string(RenderMode mode) noexcept;

struct RenderOptions {
  RenderMode mode = RenderMode::gouraud;
  bool muscles = false;         // the 19 muscles as lines
  bool feature_points = false;  // the 23 points as dots
  glm::vec3 background{0.12f, 0.13f, 0.15f};
  // false: draw and wait for the GPU (glFinish) but do not read the pixels back; render()
  // then returns an empty image (for a window blit, or when only the time counts).
  bool read_back = true;
};

class HeadRenderer {
 public:
  // Uploads the model's topology and colours. The camera fixes the image size; samples > 1
  // multisamples each pixel (antialiased edges; 0 none).
  static constexpr int kMaxSamples = 16;
  static Result<std::unique_ptr<HeadRenderer>> create(const HeadModel& head, const PinholeCamera& camera,
                                                      int samples = 0);
  ~HeadRenderer();
  HeadRenderer(const HeadRenderer&) = delete;
  HeadRenderer& operator=(const HeadRenderer&) = delete;

  // Draws positions (as many as the model has vertices, e.g. from FaceModel::deform) seen
  // through the camera at pose; returns the image as 8-bit BGR, top row first.
  Result<cv::Mat> render(const std::vector<glm::vec3>& positions, const HeadPose& pose, const RenderOptions& options);
  // Texture mapping from the speaker: one neutral camera frame (BGR), the camera that took
  // it and the head pose in it (solved from its feature points). Each skin vertex takes the
  // frame's pixel where its neutral position projects; vertices the frame cannot see
  // (turned away, outside the image) keep the skin tone. Then RenderMode::textured shows
  // the speaker's face with any expression and pose.
  // eyes_turn: the stream carries the eyes (frame_texture).
  Result<void> set_texture(const cv::Mat& frame_bgr, const PinholeCamera& frame_camera, const HeadPose& frame_pose,
                           bool eyes_turn = false);
  bool has_texture() const noexcept { return has_texture_; }
  // Another camera of the same image size (the framebuffer's): new intrinsics, the rest kept,
  // so a session's renderer can be made before the session's camera is known.
  Result<void> set_camera(const PinholeCamera& camera);
  // Draws the neutral head once, unseen: llvmpipe builds a mode's shader variants at its first
  // draw (15-20 ms), which would otherwise fall on the first frame that counts. Textured mode
  // needs set_texture() first.
  Result<void> warm_up(RenderMode mode);
  // The vertex normals of the last render (the synthetic camera's visibility test reuses them).
  const std::vector<glm::vec3>& last_normals() const noexcept { return normals_; }

  // Copies the last render to the current default framebuffer (a window) of the given
  // size, scaled to fit and centred.
  void blit_to_window(int window_width, int window_height) const;

 private:
  HeadRenderer(const HeadModel& head, const PinholeCamera& camera);
  struct Gl;
  const HeadModel& head_;
  PinholeCamera camera_;
  std::unique_ptr<Gl> gl_;
  std::vector<glm::vec3> normals_;
  bool has_texture_ = false;
};

}  // namespace mbasic::decoder
