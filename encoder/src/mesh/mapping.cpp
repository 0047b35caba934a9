// The 22 feature points + chin from MediaPipe's 468 mesh vertices: docs/conventions.md, "From
// the face mesh" (../shared/FEATURE-POINTS.md's starting table, chosen against dlib's points on
// dlib's example photographs; where two vertices are listed, their mean).
#include "mbasic/encoder/mesh.hpp"

namespace mbasic::encoder {

const std::array<MeshVertices, kFeaturePointCount>& mesh_vertex_table() {
  // In FeaturePointId order; subject's right, then left.
  static const std::array<MeshVertices, kFeaturePointCount> table{{
      {46, 156}, {276, 383},  // brow outer
      {105, 52}, {334, 282},  // brow middle
      {107, 55}, {336, 285},  // brow inner
      {33, 163}, {263, 390},  // eye outer corner
      {155, -1}, {382, -1},   // eye inner corner
      {161, 157}, {384, 388}, // upper lid
      {145, -1}, {374, -1},   // lower lid
      {97, -1}, {326, -1},    // nostril
      {61, -1}, {291, -1},    // mouth corner
      {37, 38}, {267, 268},   // upper lip
      {84, -1}, {314, -1},    // lower lip (right of centre, left of centre)
      {152, -1},              // chin
  }};
  return table;
}

FeaturePointSet points_from_mesh468(std::span<const cv::Point3f> mesh, float confidence) {
  FeaturePointSet out;
  if (mesh.size() < static_cast<std::size_t>(kMeshPointCount)) return out;
  const auto& table = mesh_vertex_table();
  for (std::size_t i = 0; i < table.size(); ++i) {
    const auto& v = table[i];
    const cv::Point3f& a = mesh[static_cast<std::size_t>(v.a)];
    Vec2 p{a.x, a.y};
    if (v.b >= 0) {
      const cv::Point3f& b = mesh[static_cast<std::size_t>(v.b)];
      p = 0.5 * (p + Vec2{b.x, b.y});
    }
    out.set(static_cast<FeaturePointId>(i), p, confidence);
  }
  return out;
}

}  // namespace mbasic::encoder
