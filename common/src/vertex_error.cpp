#include "mbasic/common/vertex_error.hpp"

#include <glm/geometric.hpp>

namespace mbasic {

std::vector<std::uint32_t> moving_skin_vertices(const FaceModel& face) {
  const std::size_t skin = face.head().skin_vertices;
  std::vector<glm::vec3> neutral, moved;
  face.deform(SynthesisParams::neutral(), neutral);
  std::vector<bool> moves(skin, false);
  for (std::size_t p = 0; p < kParamCount; ++p) {
    SynthesisParams one = SynthesisParams::neutral();
    one.value[p] = 1.0;
    face.deform(one, moved);
    for (std::size_t v = 0; v < skin; ++v)
      if (glm::length(moved[v] - neutral[v]) > kMovingSkinMm) moves[v] = true;
  }
  std::vector<std::uint32_t> out;
  for (std::size_t v = 0; v < skin; ++v)
    if (moves[v]) out.push_back(static_cast<std::uint32_t>(v));
  return out;
}

void append_vertex_errors(const FaceModel& face, const std::vector<std::uint32_t>& vertices,
                          const SynthesisParams& estimate, const SynthesisParams& truth, std::vector<double>& out) {
  std::vector<glm::vec3> a, b;
  face.deform(estimate, a);
  face.deform(truth, b);
  for (auto v : vertices) out.push_back(glm::length(a[v] - b[v]));
}

}  // namespace mbasic
