// The 22 feature points + chin, and the lip contour of profile 1, from MediaPipe's 468 mesh vertices: docs/conventions.md, "From
// the face mesh" (../shared/FEATURE-POINTS.md's starting table, chosen against dlib's points on
// dlib's example photographs; where two vertices are listed, their mean).
#include "mbasic/encoder/mesh.hpp"

#include <optional>

#include <glm/geometric.hpp>

namespace mbasic::encoder {

const std::array<MeshVertices, kFeaturePointCount>& mesh_vertex_table() {
  // In FeaturePointId order; subject's right, then left.
  static const std::array<MeshVertices, kFeaturePointCount> table{{
      {46, 156},  {276, 383},  // brow outer
      {105, 52},  {334, 282},  // brow middle
      {107, 55},  {336, 285},  // brow inner
      {33, 163},  {263, 390},  // eye outer corner
      {155, -1},  {382, -1},   // eye inner corner
      {161, 157}, {384, 388},  // upper lid
      {145, -1},  {374, -1},   // lower lid
      {97, -1},   {326, -1},   // nostril
      {61, -1},   {291, -1},   // mouth corner
      {37, 38},   {267, 268},  // upper lip
      {84, -1},   {314, -1},   // lower lip (right of centre, left of centre)
      {152, -1},               // chin
  }};
  return table;
}

namespace {

// The mesh's outer lip contour, right corner to left (MediaPipe's lips topology).
constexpr std::array<int, 11> kUpperOuter = {61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291};
constexpr std::array<int, 11> kLowerOuter = {61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291};

// Where the chain crosses fraction f of the way from its first point to its last (measured
// along the corner-to-corner line): the first crossing, interpolated on its segment.
std::optional<Vec2> at_fraction(std::span<const cv::Point3f> mesh, const std::array<int, 11>& chain, double f) {
  const auto pt = [&](int v) { return Vec2{mesh[static_cast<std::size_t>(v)].x, mesh[static_cast<std::size_t>(v)].y}; };
  const Vec2 r = pt(chain.front()), axis = pt(chain.back()) - r;
  const double len2 = glm::dot(axis, axis);
  if (len2 < 1e-6) return std::nullopt;
  const auto u = [&](Vec2 p) { return glm::dot(p - r, axis) / len2; };
  for (std::size_t s = 0; s + 1 < chain.size(); ++s) {
    const Vec2 a = pt(chain[s]), b = pt(chain[s + 1]);
    const double ua = u(a), ub = u(b);
    if ((ua - f) * (ub - f) > 0 || ua == ub) continue;
    return a + (b - a) * ((f - ua) / (ub - ua));
  }
  return std::nullopt;
}

}  // namespace

void add_lip_contour_from_mesh468(std::span<const cv::Point3f> mesh, float confidence, FeaturePointSet& out) {
  if (mesh.size() < static_cast<std::size_t>(kMeshPointCount)) return;
  std::array<Vec2, kLipContourCount> places;
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const auto p = at_fraction(mesh, k < kLipContourPerLip ? kUpperOuter : kLowerOuter,
                               (k % kLipContourPerLip + 0.5) / kLipContourPerLip);
    if (!p) return;  // all or none
    places[k] = *p;
  }
  for (std::size_t k = 0; k < kLipContourCount; ++k) out.set(lip_contour_id(k), places[k], confidence);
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
  add_lip_contour_from_mesh468(mesh, confidence, out);
  return out;
}

}  // namespace mbasic::encoder
