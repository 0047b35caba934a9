#pragma once
// What the head renderer draws, without GL: the shaders' sources, each vertex's colour and
// part, the triangles in one range per kind of surface, the skin's paint as a texture, the
// speaker's frame as texture coordinates, and the matrices. The desktop renderer
// (renderer.cpp) and the browser viewer (decoder/web) both draw from these, so the head
// looks the same in both.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

// What a fragment shader does by the mesh part under it. Most of the skin (the head's back
// and sides, the cheeks, the forehead) lies under no paint and skips the lookup.
enum class ShadedPart : int { painted_skin = 0, plain_skin, mouth_cavity, eyeball };
inline constexpr std::array<ShadedPart, 4> kShadedParts = {ShadedPart::painted_skin, ShadedPart::plain_skin,
                                                           ShadedPart::mouth_cavity, ShadedPart::eyeball};

// GLSL 3.30 core and GLSL ES 3.00 alike: the version line (and ES's precision) first, then
// shader_defines, then the source.
extern const char* const kHeadVertexShader;
extern const char* const kHeadFragmentShader;
// MODE (a RenderMode's value), PART and PAINT for one program.
std::string shader_defines(int mode, ShadedPart part);

// The unlit colour of a painted region (skin: the default skin tone).
glm::vec3 skin_colour(SkinRegion region);

struct HeadSurface {
  std::vector<glm::vec3> colours;  // per vertex (attribute 2)
  std::vector<float>
      parts;  // per vertex: 0 skin, 1 mouth (cavity, lining, teeth, tongue), 2 and 3 the eyes (attribute 3)
  // The triangles by ShadedPart (of the provoking, last, vertex: the part is flat): part k's
  // are indices [part_first[k], part_first[k + 1]).
  std::vector<std::array<std::uint32_t, 3>> triangles;
  std::array<std::size_t, 5> part_first{};
  // The skin's paint (head_model.hpp, region_contains) over the neutral head's x-y: RGBA,
  // rgb the colour, alpha the region's z limit + 128 (0: no paint); paint_frame is the x-y
  // origin (mm) and texture units per mm.
  static constexpr int kPaintTexels = 512;  // about 0.2 mm a texel over a face
  std::vector<std::uint8_t> paint_texels;
  glm::vec4 paint_frame{0.0f};
  // Uniforms that come from the head.
  std::array<glm::vec3, 2> eye_centres{};
  float iris_radius_mm = 0, pupil_radius_mm = 0, mouth_front_z = 0;
};
HeadSurface head_surface(const HeadModel& head);

// The speaker's frame as the skin's texture: per vertex (u, v, 1) times how far the frame is
// trusted there (0 where it did not see it), and the speaker's skin tone (RGB in [0, 1]).
struct FrameTexture {
  std::vector<glm::vec3> uv_seen;
  glm::vec3 tone{0.87f, 0.68f, 0.56f};
};
// pixel_rgb(x, y): the frame's colour at a pixel inside it.
using PixelReader = std::function<std::array<std::uint8_t, 3>(int x, int y)>;
// eyes_turn: the stream carries the eyes (a gaze will turn eyeball the lids hid in the frame
// into view): hidden eyeball takes the nearest seen eyeball's texture. Without it the frame is
// taken as it is (a hidden vertex still shades the visible part of its triangles).
Result<FrameTexture> frame_texture(const HeadModel& head, const PinholeCamera& frame_camera, const HeadPose& frame_pose,
                                   const PixelReader& pixel_rgb, bool eyes_turn = false);

// Head frame -> GL eye space (OpenCV's camera with y and z flipped), and the pinhole
// projection into clip space (pixel centres at integers, as in OpenCV).
glm::mat4 gl_model_view(const HeadPose& pose);
glm::mat4 gl_projection(const PinholeCamera& camera);

}  // namespace mbasic::decoder
