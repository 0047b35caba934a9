// Importing a head: mesh + annotation -> HeadModel (docs/head-model.md).
//
// One file for one job, long because the job is: the steps that turn a mesh and its annotation
// into a HeadModel (the lip contour, the mouth cut, the jaw weights, lids, teeth, the mouth's
// lining, the regions), which share the half-built model and run in this order only.
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/data_dir.hpp"
#include "mbasic/common/face_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <queue>
#include <string>
#include <unordered_map>

#include <glm/geometric.hpp>

namespace mbasic {
namespace {

// Closest point on triangle (a, b, c) to p, as barycentric weights (Ericson, Real-Time
// Collision Detection, 5.1.5).
std::array<double, 3> closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const Vec3 bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  const Vec3 cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return {0, 0, 1};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {1 - w, 0, w};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - w, w};
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  return {1 - v - w, v, w};
}

Vec3 to_vec3(const glm::vec3& v) { return Vec3(v.x, v.y, v.z); }

// Where the line x = x0, y = y0 enters the surface from the front: the hit on a triangle
// (barycentric in x-y) with the largest z, over triangles [0, count) facing forward.
std::optional<SurfacePoint> front_hit(const HeadModel& m, std::size_t count, double x0, double y0) {
  const auto& pos = m.positions;
  std::optional<SurfacePoint> best;
  double best_z = -std::numeric_limits<double>::infinity();
  for (std::size_t t = 0; t < count; ++t) {
    const auto& tri = m.triangles[t];
    if (m.part[tri[0]] != MeshPart::skin || m.part[tri[1]] != MeshPart::skin || m.part[tri[2]] != MeshPart::skin)
      continue;
    const Vec3 a = to_vec3(pos[tri[0]]), b = to_vec3(pos[tri[1]]), c = to_vec3(pos[tri[2]]);
    const double det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
    if (std::abs(det) < 1e-12) continue;
    const double u = ((x0 - a.x) * (c.y - a.y) - (c.x - a.x) * (y0 - a.y)) / det;
    const double v = ((b.x - a.x) * (y0 - a.y) - (x0 - a.x) * (b.y - a.y)) / det;
    if (u < 0 || v < 0 || u + v > 1) continue;
    const double z = a.z + u * (b.z - a.z) + v * (c.z - a.z);
    if (z > best_z) best_z = z, best = SurfacePoint{static_cast<std::uint32_t>(t), {1 - u - v, u, v}};
  }
  return best;
}

// The lip contour's 16 places (common/feature_points.hpp): on each lip, the chain corner,
// lip point right, lip point left, corner in the front view, sampled at (k - 0.5) / 8 of the
// way across from the right corner to the left, where the skin is front-most there.
Result<void> bind_lip_contour(HeadModel& m, std::size_t skin_triangles) {
  using P = FeaturePointId;
  const auto& fp = m.annotation.feature_points;
  const auto at = [&](P id) { return fp[index(id)]; };
  const std::array<std::array<P, 4>, 2> chains = {{{P::mouth_r, P::lip_upper_r, P::lip_upper_l, P::mouth_l},
                                                   {P::mouth_r, P::lip_lower_r, P::lip_lower_l, P::mouth_l}}};
  const double x_r = at(P::mouth_r).x, x_l = at(P::mouth_l).x;
  for (std::size_t lip = 0; lip < 2; ++lip) {
    for (std::size_t k = 0; k < kLipContourPerLip; ++k) {
      const double x = x_r + (x_l - x_r) * (k + 0.5) / kLipContourPerLip;
      double y = at(chains[lip][0]).y;
      for (std::size_t s = 0; s + 1 < 4; ++s) {
        const Vec3 a = at(chains[lip][s]), b = at(chains[lip][s + 1]);
        if ((x - a.x) * (x - b.x) > 0 || a.x == b.x) continue;
        y = a.y + (b.y - a.y) * (x - a.x) / (b.x - a.x);
        break;
      }
      const auto hit = front_hit(m, skin_triangles, x, y);
      const std::size_t i = index(lip_contour_id(lip * kLipContourPerLip + k));
      if (!hit)
        return make_error(ErrorCode::invalid_argument, "head model: no skin in front at lip contour place " +
                                                           std::string(all_points_table()[i].name));
      m.feature_points[i] = *hit;
    }
  }
  return {};
}

// The mouth cut: the shortest edge path between the two mouth corner vertices that stays
// near the lip line becomes a seam; its inner vertices are duplicated and every triangle
// below the seam takes the duplicates, so the jaw can open the mouth.
struct MouthCut {
  std::vector<Vec3> seam;  // right corner to left corner
  std::size_t duplicated = 0;
  double front_z = 0;
  // Vertices the band split (split_mouth_band) put on the jaw's side (1) or the skull's (0);
  // -1 elsewhere.
  std::vector<int> band_side;
  // The seam's height (axis 1) or depth (axis 2) at x, flat beyond the corners.
  double seam_at(double x, int axis) const {
    if (x <= seam.front().x) return seam.front()[axis];
    if (x >= seam.back().x) return seam.back()[axis];
    for (std::size_t i = 0; i + 1 < seam.size(); ++i) {
      const Vec3& p = seam[i];
      const Vec3& q = seam[i + 1];
      const double lo = std::min(p.x, q.x), hi = std::max(p.x, q.x);
      if (x >= lo && x <= hi && hi > lo) return p[axis] + (q[axis] - p[axis]) * (x - p.x) / (q.x - p.x);
    }
    return seam.back()[axis];
  }
  double seam_y_at(double x) const { return seam_at(x, 1); }
  double seam_z_at(double x) const { return seam_at(x, 2); }
};

Result<MouthCut> cut_mouth(std::vector<glm::vec3>& pos, std::vector<std::array<std::uint32_t, 3>>& tris,
                           const HeadAnnotation& a) {
  const Vec3 corner_r = a.feature_points[index(FeaturePointId::mouth_r)];
  const Vec3 corner_l = a.feature_points[index(FeaturePointId::mouth_l)];
  if (!a.cut_mouth) {
    // Lips apart already: the seam is the lip line through the corners, nothing duplicated.
    MouthCut cut;
    cut.front_z = std::min(corner_r.z, corner_l.z) - 8.0;
    cut.seam = {corner_r, Vec3(0.0, a.lip_line_y_mm, std::max(corner_r.z, corner_l.z)), corner_l};
    return cut;
  }
  auto nearest = [&](const Vec3& p) {
    std::size_t best = 0;
    double best_d = std::numeric_limits<double>::max();
    for (std::size_t i = 0; i < pos.size(); ++i) {
      const double d = glm::length(to_vec3(pos[i]) - p);
      if (d < best_d) {
        best_d = d;
        best = i;
      }
    }
    return std::pair{best, best_d};
  };
  const auto [start, d_start] = nearest(corner_r);
  const auto [goal, d_goal] = nearest(corner_l);
  if (d_start > 6.0 || d_goal > 6.0)
    return make_error(ErrorCode::invalid_argument, "head model: no mesh vertex within 6 mm of a mouth corner");

  // Adjacency, then Dijkstra with a cost that keeps the path on the lip line.
  std::vector<std::vector<std::uint32_t>> adj(pos.size());
  for (const auto& t : tris)
    for (int e = 0; e < 3; ++e) {
      adj[t[e]].push_back(t[(e + 1) % 3]);
      adj[t[(e + 1) % 3]].push_back(t[e]);
    }
  const double front_z = std::min(corner_r.z, corner_l.z) - 8.0;
  auto allowed = [&](std::size_t v) {
    const auto& p = pos[v];
    return p.z > front_z && std::abs(p.x) <= a.mouth_corner_x_mm + 4.0 && std::abs(p.y - a.lip_line_y_mm) < 8.0;
  };
  std::vector<double> dist(pos.size(), std::numeric_limits<double>::max());
  std::vector<std::uint32_t> prev(pos.size(), UINT32_MAX);
  using Item = std::pair<double, std::uint32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  dist[start] = 0;
  queue.push({0.0, static_cast<std::uint32_t>(start)});
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > dist[v]) continue;
    if (v == goal) break;
    for (std::uint32_t w : adj[v]) {
      if (!allowed(w) && w != goal) continue;
      const double off_line = std::abs(0.5 * (pos[v].y + pos[w].y) - a.lip_line_y_mm);
      const double cost = glm::length(pos[w] - pos[v]) * (1.0 + off_line * off_line);
      if (dist[v] + cost < dist[w]) {
        dist[w] = dist[v] + cost;
        prev[w] = v;
        queue.push({dist[w], w});
      }
    }
  }
  if (prev[goal] == UINT32_MAX)
    return make_error(ErrorCode::invalid_argument, "head model: no edge path along the lip line");
  std::vector<std::uint32_t> seam;
  for (std::uint32_t v = static_cast<std::uint32_t>(goal); v != UINT32_MAX; v = prev[v]) seam.push_back(v);
  std::reverse(seam.begin(), seam.end());  // right corner to left corner

  MouthCut cut;
  cut.front_z = front_z;
  for (auto v : seam) cut.seam.push_back(to_vec3(pos[v]));
  std::unordered_map<std::uint32_t, std::uint32_t> duplicate;
  for (std::size_t i = 1; i + 1 < seam.size(); ++i) {
    duplicate[seam[i]] = static_cast<std::uint32_t>(pos.size());
    pos.push_back(pos[seam[i]]);
  }
  for (auto& t : tris) {
    bool touches = false;
    for (auto v : t) touches |= duplicate.count(v) > 0;
    if (!touches) continue;
    const glm::vec3 c = (pos[t[0]] + pos[t[1]] + pos[t[2]]) / 3.0f;
    if (c.z < front_z || c.y >= cut.seam_y_at(c.x)) continue;  // above the seam: keeps the originals
    for (auto& v : t)
      if (auto it = duplicate.find(v); it != duplicate.end()) v = it->second;
  }
  cut.duplicated = duplicate.size();
  return cut;
}

// A mesh with its own mouth lining is a closed pocket behind the lips, its walls crowded about
// the lip line: a seam along the front leaves the pocket's back joining the upper lip's side
// to the lower's, and weights by height tear its triangles when the jaw opens. Between the
// corners and within kBand of the seam, each vertex takes a side (below the seam: the jaw's),
// each triangle the side of its centre, and a triangle's vertex on the other side is replaced
// by its duplicate on the triangle's side: every triangle moves whole, and the mouth opens
// along a zig-zag of edges.
void split_mouth_band(std::vector<glm::vec3>& pos, std::vector<std::array<std::uint32_t, 3>>& tris,
                      const HeadAnnotation& a, MouthCut& cut) {
  constexpr double kBand = 4.0;  // mm about the seam: the pocket's crowded walls
  const std::size_t n = pos.size();
  cut.band_side.assign(n, -1);
  auto side_of = [&](const glm::vec3& p) { return p.y < cut.seam_y_at(p.x) ? 1 : 0; };
  for (std::size_t v = 0; v < n; ++v) {
    const glm::vec3& p = pos[v];
    if (std::abs(p.x) < a.mouth_corner_x_mm - 1.0 && std::abs(p.y - cut.seam_y_at(p.x)) < kBand &&
        p.z > cut.front_z - a.cavity_depth_mm)
      cut.band_side[v] = side_of(p);
  }
  std::unordered_map<std::uint32_t, std::uint32_t> duplicate;  // a band vertex's twin on the other side
  for (auto& t : tris) {
    const int side = side_of((pos[t[0]] + pos[t[1]] + pos[t[2]]) / 3.0f);
    for (auto& v : t) {
      if (v >= n || cut.band_side[v] < 0 || cut.band_side[v] == side) continue;
      auto [it, fresh] = duplicate.emplace(v, static_cast<std::uint32_t>(pos.size()));
      if (fresh) {
        pos.push_back(pos[v]);
        cut.band_side.push_back(side);
      }
      v = it->second;
    }
  }
  cut.duplicated += duplicate.size();
}

double smoothstep01(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// The share of the jaw rotation each skin vertex follows. At the seam the lips' edges follow
// so that the mouth opens as an ellipse over the middle of the lips, and the corners themselves
// follow by kCornerJawShare (the mesh tracker's corners on cap12_edit and cap13_edit2 drop
// 0.23-0.28 of the lower lip's drop from the upper lip): corners held still made the
// reconstruction pull them down with the depressor anguli oris, which widens the mouth. Away
// from the seam the weight goes to the skull's 0 above and the jaw's 1 below over the blend;
// over the cheeks the corners' share fades out, and everything fades toward the neck and the
// back.
void compute_jaw_weights(HeadModel& m, const MouthCut& cut, std::size_t first_duplicate) {
  constexpr double kCornerJawShare = 0.25;
  constexpr double kCornerFade = 15.0;  // mm beyond the corner over which its share fades out
  // The lips part over this share of the way from the middle to each corner and stay joined
  // beyond it, as a person's do at the commissures: parted to the corners, the display's open
  // mouth read wider than its corners to dlib (width r camera against display, cap13_edit2
  // 0.13 -> 0.30, cap12_edit 0.49 -> 0.54; 0.7 gave 0.33 and 0.51 and a smaller opening).
  constexpr double kPartedWidth = 0.8;
  const auto& a = m.annotation;
  const auto& jaw = a.jaw;
  const double corner_x = a.mouth_corner_x_mm;
  m.jaw_weight.assign(m.positions.size(), 0.0f);
  for (std::size_t v = 0; v < m.skin_vertices; ++v) {
    const Vec3 p = to_vec3(m.positions[v]);
    const double below = cut.seam_y_at(p.x) - p.y;  // mm below the seam
    // The jaw's side: split_mouth_band's choice, a duplicate (below a seam that was cut), or
    // below the seam (lips apart already, or away from the lips).
    const bool banded = v < cut.band_side.size() && cut.band_side[v] >= 0;
    const bool lower = banded ? cut.band_side[v] == 1 : (v >= first_duplicate || below > 0.0);
    const double ax = std::abs(p.x);
    double upper_edge = 0.0, lower_edge = 0.0;
    if (ax < corner_x) {
      const double u = std::min(1.0, ax / (kPartedWidth * corner_x));
      const double open = std::sqrt(1.0 - u * u);  // the ellipse's height, 0-1
      upper_edge = kCornerJawShare * (1.0 - open);
      lower_edge = kCornerJawShare + (1.0 - kCornerJawShare) * open;
    } else {
      upper_edge = lower_edge = kCornerJawShare * (1.0 - smoothstep01((ax - corner_x) / kCornerFade));
    }
    const double vertical = lower ? lower_edge + (1.0 - lower_edge) * smoothstep01(below / jaw.blend)
                                  : upper_edge * (1.0 - smoothstep01(-below / jaw.blend));
    const double neck = smoothstep01((p.y - jaw.bottom_y) / jaw.neck_blend);
    const double front = smoothstep01((p.z - jaw.front_z) / jaw.back_blend);
    m.jaw_weight[v] = static_cast<float>(vertical * neck * front);
  }
}

// Appends an ellipsoid (semi-axes r) at centre: the whole surface, or only its back half
// seen from inside (the mouth cavity). Returns nothing; fills part.
void add_ellipsoid(std::vector<glm::vec3>& pos, std::vector<std::array<std::uint32_t, 3>>& tris,
                   std::vector<MeshPart>& part, MeshPart which, const Vec3& centre, const Vec3& r,
                   bool back_half_inside) {
  constexpr int kRings = 12, kSegments = 20;
  const auto base = static_cast<std::uint32_t>(pos.size());
  const int rings = back_half_inside ? kRings / 2 : kRings;
  for (int i = 0; i <= rings; ++i) {
    // theta from the +Z pole (front) to the -Z pole; the back half starts at the equator.
    const double theta = back_half_inside ? kPi / 2 + kPi / 2 * i / rings : kPi * i / rings;
    for (int j = 0; j < kSegments; ++j) {
      const double phi = 2 * kPi * j / kSegments;
      const Vec3 d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
      const Vec3 p = centre + d * r;
      pos.emplace_back(p.x, p.y, p.z);
      part.push_back(which);
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < kSegments; ++j) {
      const std::uint32_t a = base + i * kSegments + j, b = base + i * kSegments + (j + 1) % kSegments;
      const std::uint32_t c = a + kSegments, d = b + kSegments;
      // Outward winding for eyeballs; inward (seen from the front, inside) for the cavity.
      if (back_half_inside) {
        tris.push_back({a, b, c});
        tris.push_back({b, d, c});
      } else {
        tris.push_back({a, c, b});
        tris.push_back({b, c, d});
      }
    }
}

// X-Y distance from p to the polyline; with flat ends, points beyond either end (along the
// end segment) are at infinity.
double distance_to_polyline_xy(const Vec3& p, const std::vector<Vec3>& line, bool flat_ends) {
  double best = std::numeric_limits<double>::max();
  const Vec2 q(p.x, p.y);
  if (line.size() == 1) return glm::length(q - Vec2(line[0].x, line[0].y));
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const Vec2 a(line[i].x, line[i].y), b(line[i + 1].x, line[i + 1].y);
    const Vec2 ab = b - a;
    const double t_raw = glm::dot(q - a, ab) / std::max(1e-12, glm::dot(ab, ab));
    if (flat_ends && ((i == 0 && t_raw < 0) || (i + 2 == line.size() && t_raw > 1))) continue;
    const double t = std::clamp(t_raw, 0.0, 1.0);
    best = std::min(best, glm::length(q - (a + t * ab)));
  }
  return best;
}

// Whether the ray from p toward +z (out of the face) passes through the triangle, beyond a
// millimetre (Moller-Trumbore with the direction fixed).
bool covered_toward_front(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 dir(0, 0, 1), e1 = b - a, e2 = c - a;
  const Vec3 h = glm::cross(dir, e2);
  const double det = glm::dot(e1, h);
  if (std::abs(det) < 1e-12) return false;
  const Vec3 s = p - a;
  const double u = glm::dot(s, h) / det;
  if (u < 0 || u > 1) return false;
  const Vec3 q = glm::cross(s, e1);
  const double v = glm::dot(dir, q) / det;
  if (v < 0 || u + v > 1) return false;
  return glm::dot(e2, q) / det > 1.0;
}

// The lids (LidSpec): each skin vertex in front of an eyeball's centre, between its eye's
// corners, above the corners' line (upper lid) or below it (lower lid), gets the rotation
// that brings its lid's margin to the meeting line, fully near the margin and fading out
// beyond it, tapered toward the corners.
void compute_lid_angles(HeadModel& m) {
  const auto& a = m.annotation;
  m.lid_angle.assign(m.positions.size(), 0.0f);
  m.lid_eye.assign(m.positions.size(), 0);
  if (!a.lids.enabled) return;
  using P = FeaturePointId;
  for (int e = 0; e < 2; ++e) {
    const Vec3 c = a.eyes[e].centre;
    const Vec3 outer = a.feature_points[index(e == 0 ? P::eye_r_outer : P::eye_l_outer)];
    const Vec3 inner = a.feature_points[index(e == 0 ? P::eye_r_inner : P::eye_l_inner)];
    const Vec3 upper = a.feature_points[index(e == 0 ? P::lid_r_upper : P::lid_l_upper)];
    const Vec3 lower = a.feature_points[index(e == 0 ? P::lid_r_lower : P::lid_l_lower)];
    // Angles seen from the centre in the y-z plane, from the front (+z) toward up (+y); a
    // rotation by +t about +x takes an angle phi to phi - t. A blink is the lids' own
    // parameters without orbicularis oculi (face_model.cpp), so the angles are the resting
    // points': shut, the margins meet; squeezed as well, they overlap behind the skin.
    const double phi_upper = std::atan2(upper.y - c.y, upper.z - c.z);
    const double phi_lower = std::atan2(lower.y - c.y, lower.z - c.z);
    const double phi_meet = phi_lower + a.lids.meet * (phi_upper - phi_lower);
    const double lo_x = std::min(outer.x, inner.x), hi_x = std::max(outer.x, inner.x);
    const double reach = glm::length(upper - c) + 2.0 * a.lids.fold_mm;
    for (std::size_t v = 0; v < m.skin_vertices; ++v) {
      const Vec3 p = to_vec3(m.positions[v]);
      if (p.x <= lo_x || p.x >= hi_x || p.z < c.z || glm::length(p - c) > reach) continue;
      const double t = (p.x - lo_x) / (hi_x - lo_x);
      const double taper = std::pow(std::sin(kPi * t), 0.25);  // full over most of the width
      // The corners' line, and each margin as an arch over it through its lid point.
      const double line_y = outer.y + (inner.y - outer.y) * (p.x - outer.x) / (inner.x - outer.x);
      const double mid_line_y = outer.y + (inner.y - outer.y) * (upper.x - outer.x) / (inner.x - outer.x);
      const double arch = std::sin(kPi * t);
      const bool is_upper = p.y >= line_y;
      const double margin_y = line_y + ((is_upper ? upper.y : lower.y) - mid_line_y) * arch;
      const double beyond = is_upper ? p.y - margin_y : margin_y - p.y;  // mm past the margin, away from the eye
      const double follow = 1.0 - smoothstep01((beyond - a.lids.fold_mm) / a.lids.fold_mm);
      const double angle = is_upper ? phi_upper - phi_meet : phi_lower - phi_meet;
      const double w = follow * taper;
      if (w <= 0.0) continue;
      m.lid_angle[v] = static_cast<float>(angle * w);
      m.lid_eye[v] = static_cast<std::uint8_t>(e);
    }
  }
}

// The teeth (TeethSpec): each row a dozen boxes along the arch with a little gap between them,
// the lower row on the jaw; then the tongue, an ellipsoid on the floor of the mouth. Refused
// where a tooth would show in front of the closed lips.
Result<void> add_teeth(HeadModel& m) {
  const TeethSpec& t = m.annotation.teeth;
  if (!t.enabled) return {};
  const std::size_t skin_triangles = m.triangles.size();
  constexpr int kTeethPerRow = 12;
  constexpr double kSpan = 0.47 * kPi;  // the arch's half angle: the last molars at the cheeks
  constexpr double kThickness = 4.0;    // mm, front to back
  constexpr double kGap = 0.012;        // rad between neighbours
  auto arch = [&](double a, double y, double inset) {
    const Vec3 n = glm::normalize(Vec3(t.depth_mm * std::sin(a), 0.0, t.half_width_mm * std::cos(a)));
    const Vec3 p(t.front.x + t.half_width_mm * std::sin(a), y, t.front.z - t.depth_mm * (1 - std::cos(a)));
    return p - inset * n;
  };
  for (int row = 0; row < 2; ++row) {
    const bool upper = row == 0;
    const double y_near = t.front.y + (upper ? 0.5 : -0.5) * t.gap_mm;
    const double y_far = y_near + (upper ? t.height_mm : -t.height_mm);
    for (int k = 0; k < kTeethPerRow; ++k) {
      const double a0 = -kSpan + 2 * kSpan * k / kTeethPerRow + kGap,
                   a1 = -kSpan + 2 * kSpan * (k + 1) / kTeethPerRow - kGap;
      const auto base = static_cast<std::uint32_t>(m.positions.size());
      Vec3 centre(0.0);
      for (int c = 0; c < 8; ++c) {  // bit 0: a1, bit 1: far edge, bit 2: back face
        const Vec3 p = arch(c & 1 ? a1 : a0, c & 2 ? y_far : y_near, c & 4 ? kThickness : 0.0);
        m.positions.emplace_back(p.x, p.y, p.z);
        m.part.push_back(MeshPart::teeth);
        m.jaw_weight.push_back(upper ? 0.0f : 1.0f);
        centre += p / 8.0;
      }
      constexpr std::array<std::array<int, 4>, 6> kFaces = {
          {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1}, {2, 3, 7, 6}}};
      for (const auto& f : kFaces)
        for (const auto& tri : {std::array<int, 3>{f[0], f[1], f[2]}, std::array<int, 3>{f[0], f[2], f[3]}}) {
          std::array<std::uint32_t, 3> out{base + tri[0], base + tri[1], base + tri[2]};
          const Vec3 p0 = to_vec3(m.positions[out[0]]), p1 = to_vec3(m.positions[out[1]]),
                     p2 = to_vec3(m.positions[out[2]]);
          if (glm::dot(glm::cross(p1 - p0, p2 - p0), (p0 + p1 + p2) / 3.0 - centre) < 0) std::swap(out[1], out[2]);
          m.triangles.push_back(out);
        }
      // The front face's corners must be behind the skin (the closed lips) at neutral.
      for (int c = 0; c < 4; ++c) {
        const Vec3 p = to_vec3(m.positions[base + c]);
        bool covered = false;
        for (std::size_t s = 0; s < skin_triangles && !covered; ++s) {
          const auto& tri = m.triangles[s];
          if (tri[0] >= m.skin_vertices) continue;  // the eyeballs and the cavity hide nothing
          covered = covered_toward_front(p, to_vec3(m.positions[tri[0]]), to_vec3(m.positions[tri[1]]),
                                         to_vec3(m.positions[tri[2]]));
        }
        if (!covered)
          return make_error(ErrorCode::invalid_argument,
                            "head model: teeth: a tooth corner at (" + std::to_string(p.x) + ", " +
                                std::to_string(p.y) + ", " + std::to_string(p.z) +
                                ") shows in front of the skin (teeth.front too far forward, or too wide)");
      }
    }
  }
  const std::size_t first_tongue = m.positions.size();
  add_ellipsoid(m.positions, m.triangles, m.part, MeshPart::tongue,
                Vec3(t.front.x, t.front.y - 0.5 * t.gap_mm - 0.6 * t.height_mm, t.front.z - 0.55 * t.depth_mm),
                Vec3(0.75 * t.half_width_mm, 5.0, 0.5 * t.depth_mm), false);
  m.jaw_weight.resize(first_tongue, 0.0f);
  m.jaw_weight.resize(m.positions.size(), 1.0f);
  return {};
}

// A mesh with its own mouth (mouth.lining) has a pocket behind the lips: the skin vertices
// near the lip line, within cavity_depth behind the lips, with skin in front of them or 3 mm
// behind the seam, become mouth_lining (shaded in the mucosa's colour, unpainted), and keep
// deforming with the skin.
void mark_mouth_lining(HeadModel& m, double lips_z, const MouthCut& cut) {
  const auto& a = m.annotation;
  constexpr double kReachY = 20.0;  // the lining's reach about the lip line (the nostrils are beyond)
  for (std::size_t v = 0; v < m.skin_vertices; ++v) {
    const Vec3 p = to_vec3(m.positions[v]);
    if (std::abs(p.x) > a.mouth_corner_x_mm + 3.0 || std::abs(p.y - a.lip_line_y_mm) > kReachY || p.z > lips_z ||
        p.z < lips_z - a.cavity_depth_mm)
      continue;
    // The lips' inner faces, crowded about the lip line behind their front: the band the
    // split turned (the front half of the lips' thickness stays lip).
    const double from_seam = std::abs(p.y - cut.seam_y_at(p.x));
    if ((std::abs(p.x) < a.mouth_corner_x_mm - 1.0 && from_seam < 7.0 && p.z < cut.seam_z_at(p.x) - 3.0) ||
        (std::abs(p.x) < a.mouth_corner_x_mm + 2.0 && from_seam < 4.0 && p.z < cut.seam_z_at(p.x) - 3.0)) {
      m.part[v] = MeshPart::mouth_lining;
      continue;
    }
    for (const auto& t : m.triangles)
      if (covered_toward_front(p, to_vec3(m.positions[t[0]]), to_vec3(m.positions[t[1]]), to_vec3(m.positions[t[2]]))) {
        m.part[v] = MeshPart::mouth_lining;
        break;
      }
  }
  // Then the mouth's own inside, however deep a mesh makes it (MakeHuman's reaches 100 mm
  // behind the lips): skin joined to the lining by an edge and covered toward the front,
  // spreading; the lips' outer face is not covered, so the spread stays inside.
  std::vector<std::vector<std::uint32_t>> next_to(m.skin_vertices);
  for (const auto& t : m.triangles)
    for (int i = 0; i < 3; ++i)
      if (t[i] < m.skin_vertices && t[(i + 1) % 3] < m.skin_vertices) {
        next_to[t[i]].push_back(t[(i + 1) % 3]);
        next_to[t[(i + 1) % 3]].push_back(t[i]);
      }
  std::vector<std::uint32_t> spread;
  for (std::uint32_t v = 0; v < m.skin_vertices; ++v)
    if (m.part[v] == MeshPart::mouth_lining) spread.push_back(v);
  constexpr double kInsideReachMm = 60.0;  // about the lip line, in x and y: the mouth's inside, not the neck
  while (!spread.empty()) {
    const std::uint32_t from = spread.back();
    spread.pop_back();
    for (std::uint32_t v : next_to[from]) {
      const Vec3 p = to_vec3(m.positions[v]);
      if (m.part[v] != MeshPart::skin || std::abs(p.x) > kInsideReachMm ||
          std::abs(p.y - a.lip_line_y_mm) > kInsideReachMm)
        continue;
      for (const auto& t : m.triangles)
        if (covered_toward_front(p, to_vec3(m.positions[t[0]]), to_vec3(m.positions[t[1]]),
                                 to_vec3(m.positions[t[2]]))) {
          m.part[v] = MeshPart::mouth_lining;
          spread.push_back(v);
          break;
        }
    }
  }
  // A renderer shades a triangle by its last (provoking) vertex: a triangle that touches the
  // lining is the lining's, so the lips' inner faces stay dark when the jaw opens.
  for (auto& t : m.triangles)
    for (int turn = 0; turn < 2 && m.part[t[2]] != MeshPart::mouth_lining; ++turn) t = {t[2], t[0], t[1]};
}

}  // namespace

double region_z_limit(const RegionSpec& r) {
  double z_min = std::numeric_limits<double>::max();
  for (const auto& q : r.polyline) z_min = std::min(z_min, q.z);
  return z_min - 15.0;
}

bool region_contains(const RegionSpec& r, const Vec3& p) {
  if (p.z < region_z_limit(r)) return false;  // only the front of the face
  switch (r.shape) {
    case RegionShape::band:
      return distance_to_polyline_xy(p, r.polyline, false) <= r.half_width_mm;
    case RegionShape::flat_band:
      return distance_to_polyline_xy(p, r.polyline, true) <= r.half_width_mm;
    case RegionShape::disc:
      return distance_to_polyline_xy(p, r.polyline, false) <= r.half_width_mm;
    case RegionShape::polygon: {
      // Even-odd crossings of a ray toward +x.
      bool in = false;
      for (std::size_t i = 0, j = r.polyline.size() - 1; i < r.polyline.size(); j = i++) {
        const Vec3& a = r.polyline[i];
        const Vec3& b = r.polyline[j];
        if ((a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x) in = !in;
      }
      return in;
    }
  }
  return false;
}

void compute_vertex_normals(const std::vector<glm::vec3>& positions,
                            const std::vector<std::array<std::uint32_t, 3>>& triangles,
                            std::vector<glm::vec3>& normals) {
  normals.assign(positions.size(), glm::vec3(0.0f));
  for (const auto& t : triangles) {
    // The cross product's length is twice the area: area weighting for free.
    const glm::vec3 n = glm::cross(positions[t[1]] - positions[t[0]], positions[t[2]] - positions[t[0]]);
    for (auto v : t) normals[v] += n;
  }
  for (auto& n : normals) {
    const float len = glm::length(n);
    n = len > 0 ? n / len : glm::vec3(0, 0, 1);
  }
}

Vec3 mesh_to_head(const HeadAnnotation& a, const Vec3& p) {
  Vec3 h;
  for (int i = 0; i < 3; ++i)
    h[i] = a.scale_mm_per_unit * a.axis_sign[i] * (p[a.axis_source[i]] - a.origin_mesh[a.axis_source[i]]);
  return h;
}

std::array<Vec3, kShapePointCount> HeadModel::feature_positions(const std::vector<glm::vec3>& at) const {
  std::array<Vec3, kShapePointCount> out{};
  for (std::size_t i = 0; i < kShapePointCount; ++i) {
    const auto& sp = feature_points[i];
    const auto& t = triangles[sp.triangle];
    out[i] = sp.weights[0] * to_vec3(at[t[0]]) + sp.weights[1] * to_vec3(at[t[1]]) + sp.weights[2] * to_vec3(at[t[2]]);
  }
  return out;
}

// The triangles' part at or above y = cut, into out_positions / out_triangles (renumbered,
// unused vertices dropped). An edge across the cut gets one new vertex on it, whichever
// triangle asks first, so the clipped surface stays welded; winding is kept.
static void clip_below(const std::vector<Vec3>& positions, const std::vector<std::array<std::uint32_t, 3>>& triangles,
                       double cut, std::vector<glm::vec3>& out_positions,
                       std::vector<std::array<std::uint32_t, 3>>& out_triangles) {
  std::vector<std::uint32_t> renumber(positions.size(), UINT32_MAX);
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> on_edge;
  const auto kept = [&](std::uint32_t v) {
    if (renumber[v] == UINT32_MAX) {
      renumber[v] = static_cast<std::uint32_t>(out_positions.size());
      out_positions.emplace_back(positions[v].x, positions[v].y, positions[v].z);
    }
    return renumber[v];
  };
  const auto crossing = [&](std::uint32_t a, std::uint32_t b) {
    const auto key = std::minmax(a, b);
    auto [it, fresh] = on_edge.try_emplace({key.first, key.second}, 0);
    if (fresh) {
      const Vec3 &p = positions[key.first], &q = positions[key.second];
      const double t = (cut - p.y) / (q.y - p.y);
      Vec3 x = p + t * (q - p);
      x.y = cut;
      it->second = static_cast<std::uint32_t>(out_positions.size());
      out_positions.emplace_back(x.x, x.y, x.z);
    }
    return it->second;
  };
  for (const auto& t : triangles) {
    std::array<std::uint32_t, 4> poly{};
    int n = 0;
    for (int i = 0; i < 3; ++i) {
      const std::uint32_t a = t[i], b = t[(i + 1) % 3];
      const bool a_in = positions[a].y >= cut, b_in = positions[b].y >= cut;
      if (a_in) poly[n++] = kept(a);
      if (a_in != b_in) poly[n++] = crossing(a, b);
    }
    for (int k = 2; k < n; ++k) out_triangles.push_back({poly[0], poly[k - 1], poly[k]});
  }
}

// Long on purpose: the model's parts built in dependency order (vertices, regions, muscles, jaw,
// eyes), each refusing bad data where it is read.
Result<HeadModel> build_head_model(const RawMesh& mesh, const HeadAnnotation& a) {
  if (mesh.positions.size() < 3 || mesh.triangles.empty())
    return make_error(ErrorCode::invalid_argument, "head model: the mesh is empty");
  for (const auto& t : mesh.triangles)
    for (auto v : t)
      if (v >= mesh.positions.size())
        return make_error(ErrorCode::invalid_argument, "head model: triangle index out of range");
  HeadModel m;
  m.annotation = a;
  m.positions.reserve(mesh.positions.size() + 600);
  // The head frame, and the level cut at the neck: triangles wholly below keep_above_y_mm go,
  // those across it are clipped at it (a new vertex where an edge crosses, shared by the two
  // triangles of that edge), then the vertices no triangle uses go.
  std::vector<Vec3> head_frame;
  head_frame.reserve(mesh.positions.size());
  for (const auto& p : mesh.positions) head_frame.push_back(mesh_to_head(a, p));
  clip_below(head_frame, mesh.triangles, a.keep_above_y_mm, m.positions, m.triangles);
  if (m.triangles.empty())
    return make_error(ErrorCode::invalid_argument, "head model: no triangle above source.keep_above_y_mm");
  // Outward winding: if the triangles' normals point inward on average, flip them all, so
  // normals and back-face culling mean the same thing for every mesh.
  {
    Vec3 centroid(0.0);
    for (const auto& p : m.positions) centroid += to_vec3(p);
    centroid /= double(m.positions.size());
    double outward = 0;
    for (const auto& t : m.triangles) {
      const Vec3 p0 = to_vec3(m.positions[t[0]]), p1 = to_vec3(m.positions[t[1]]), p2 = to_vec3(m.positions[t[2]]);
      outward += glm::dot(glm::cross(p1 - p0, p2 - p0), (p0 + p1 + p2) / 3.0 - centroid);
    }
    if (outward < 0)
      for (auto& t : m.triangles) std::swap(t[1], t[2]);
  }
  m.source_in_head_frame.triangles = m.triangles;
  for (const auto& p : m.positions) m.source_in_head_frame.positions.push_back(to_vec3(p));

  const std::size_t first_duplicate = m.positions.size();
  auto cut = cut_mouth(m.positions, m.triangles, a);
  if (!cut) return cut.error();
  if (a.mouth_lining) split_mouth_band(m.positions, m.triangles, a, *cut);
  m.lip_cut_vertices = cut->duplicated;
  m.skin_vertices = m.positions.size();
  m.part.assign(m.skin_vertices, MeshPart::skin);
  compute_jaw_weights(m, *cut, first_duplicate);
  compute_lid_angles(m);
  const double lips_z = a.feature_points[index(FeaturePointId::lip_upper_r)].z;
  if (a.mouth_lining) mark_mouth_lining(m, lips_z, *cut);  // it reorders triangles' corners: before any binding

  // Bind the feature points to the skin (before the extra parts are added).
  const std::size_t skin_triangles = m.triangles.size();
  for (const auto& row : feature_point_table()) {
    const Vec3 target = a.feature_points[index(row.id)];
    double best = std::numeric_limits<double>::max();
    for (std::size_t t = 0; t < skin_triangles; ++t) {
      const auto& tri = m.triangles[t];
      const Vec3 p0 = to_vec3(m.positions[tri[0]]), p1 = to_vec3(m.positions[tri[1]]),
                 p2 = to_vec3(m.positions[tri[2]]);
      const auto w = closest_on_triangle(target, p0, p1, p2);
      const double d = glm::length(w[0] * p0 + w[1] * p1 + w[2] * p2 - target);
      if (d < best) {
        best = d;
        m.feature_points[index(row.id)] = SurfacePoint{static_cast<std::uint32_t>(t), w};
      }
    }
    if (best > 4.0)
      return make_error(ErrorCode::invalid_argument, "head model: feature point " + std::string(row.name) + " is " +
                                                         std::to_string(best) +
                                                         " mm off the mesh (annotation and mesh disagree)");
  }
  if (auto c = bind_lip_contour(m, skin_triangles); !c) return c.error();

  if (a.mouth_lining) {
    // Behind the mesh's own lining, opened at the lip line: a dark cavity just behind the
    // pocket's back, short enough in y that its rim stays inside the chin.
    double back_z = lips_z;
    for (std::size_t v = 0; v < m.skin_vertices; ++v)
      if (m.part[v] == MeshPart::mouth_lining && std::abs(m.positions[v].x) < 3.0f)
        back_z = std::min(back_z, double(m.positions[v].z));
    add_ellipsoid(m.positions, m.triangles, m.part, MeshPart::mouth_cavity,
                  Vec3(0.0, a.lip_line_y_mm - 4.0, back_z - 1.0),
                  Vec3(a.mouth_corner_x_mm * 0.95, 10.0, a.cavity_depth_mm * 0.65), true);
  } else {
    // The mouth cavity: the back half of an ellipsoid behind the lips, seen from inside.
    // Its rim stays behind the mouth corners' skin, or it shows through the cheeks beside them.
    const double corner_z = std::min(a.feature_points[index(FeaturePointId::mouth_r)].z,
                                     a.feature_points[index(FeaturePointId::mouth_l)].z);
    const Vec3 cavity_centre(0.0, a.lip_line_y_mm - 4.0, std::min(lips_z - a.cavity_depth_mm * 0.35, corner_z - 2.0));
    add_ellipsoid(m.positions, m.triangles, m.part, MeshPart::mouth_cavity, cavity_centre,
                  Vec3(a.mouth_corner_x_mm * 0.95, 20.0, a.cavity_depth_mm * 0.65), true);
  }
  // The eyeballs reach sideways to the eye corners (an ellipsoid where a sphere would
  // leave the opening's tips empty), so the sclera shows to where the corner points are.
  for (int e = 0; e < 2; ++e) {
    const auto& eye = a.eyes[e];
    const Vec3 outer = a.feature_points[index(e == 0 ? FeaturePointId::eye_r_outer : FeaturePointId::eye_l_outer)];
    const Vec3 inner = a.feature_points[index(e == 0 ? FeaturePointId::eye_r_inner : FeaturePointId::eye_l_inner)];
    const double half_span = std::max(std::abs(outer.x - eye.centre.x), std::abs(inner.x - eye.centre.x));
    m.eyeball_semi_axes[e] = Vec3(std::max(eye.radius_mm, half_span + 1.0), eye.radius_mm, eye.radius_mm);
    add_ellipsoid(m.positions, m.triangles, m.part, e == 0 ? MeshPart::eyeball_r : MeshPart::eyeball_l, eye.centre,
                  m.eyeball_semi_axes[e], false);
  }

  m.jaw_weight.resize(m.positions.size(), 0.0f);  // cavity and eyeballs stay
  if (auto ok = add_teeth(m); !ok) return ok.error();
  m.lid_angle.resize(m.positions.size(), 0.0f);
  m.lid_eye.resize(m.positions.size(), 0);
  m.region.assign(m.positions.size(), SkinRegion::skin);
  for (std::size_t v = 0; v < m.skin_vertices; ++v) {
    const Vec3 p = to_vec3(m.positions[v]);
    for (const auto& r : a.regions)
      if (region_contains(r, p)) m.region[v] = r.region;
  }
  compute_vertex_normals(m.positions, m.triangles, m.normals);
  return m;
}

namespace {

std::string part_names(const std::vector<NamedMesh>& parts) {
  std::string out;
  for (const auto& p : parts)
    out += (out.empty() ? "" : ", ") + p.name + (p.node != p.name ? " (node " + p.node + ")" : "");
  return out;
}

const NamedMesh* find_part(const std::vector<NamedMesh>& parts, const std::string& name) {
  for (const auto& p : parts)
    if (p.name == name || p.node == name) return &p;
  return nullptr;
}

// Each eyeball from its half of the eye mesh (x < 0 is the right eye): the centre of the
// half's bounding box, the radius half its height (an eye mesh's cornea bulges forward, so
// its depth is not a diameter).
Result<void> fit_eyes(const RawMesh& eyes, HeadAnnotation& a, const std::string& where) {
  for (int e = 0; e < 2; ++e) {
    Vec3 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
    std::size_t n = 0;
    for (const auto& p : eyes.positions) {
      const Vec3 h = mesh_to_head(a, p);
      if ((e == 0) != (h.x < 0)) continue;
      lo = glm::min(lo, h);
      hi = glm::max(hi, h);
      ++n;
    }
    if (n < 4)
      return make_error(ErrorCode::invalid_argument, where + ": the eye mesh has no " + (e == 0 ? "right" : "left") +
                                                         " eye (x " + (e == 0 ? "<" : ">=") + " 0)");
    auto& eye = a.eyes[e];
    eye.centre = Vec3(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), hi.z - 0.5 * (hi.y - lo.y));
    // The annotation's radius is the expected size: a part that is not an eye is refused.
    const double expected = eye.radius_mm;
    eye.radius_mm = 0.5 * (hi.y - lo.y);
    if (!(eye.radius_mm > eye.iris_radius_mm) || eye.radius_mm > 2.0 * expected || eye.radius_mm < 0.5 * expected)
      return make_error(ErrorCode::invalid_argument,
                        where + ": the eye mesh's " + (e == 0 ? "right" : "left") + " eyeball is " +
                            std::to_string(eye.radius_mm) + " mm in radius, not near the annotation's " +
                            std::to_string(expected) + " mm (is source.eyes an eye mesh?)");
  }
  return {};
}

}  // namespace

Result<HeadSource> load_head_source(const std::string& mesh_path, const std::string& annotation_path) {
  auto ann = load_head_annotation(annotation_path);
  if (!ann) return ann.error();
  if (ann->skin_part.empty() && ann->eye_part.empty()) {
    auto mesh = load_mesh(mesh_path);
    if (!mesh) return mesh.error();
    return HeadSource{std::move(*mesh), std::move(*ann)};
  }
  auto parts = load_mesh_parts(mesh_path);
  if (!parts) return parts.error();
  const NamedMesh* skin = find_part(*parts, ann->skin_part);
  if (skin == nullptr)
    return make_error(ErrorCode::not_found, "mesh " + mesh_path + " has no mesh or node \"" + ann->skin_part +
                                                "\" (source.skin of " + annotation_path +
                                                "); it has: " + part_names(*parts));
  if (!ann->eye_part.empty()) {
    const NamedMesh* eyes = find_part(*parts, ann->eye_part);
    if (eyes == nullptr)
      return make_error(ErrorCode::not_found, "mesh " + mesh_path + " has no mesh or node \"" + ann->eye_part +
                                                  "\" (source.eyes of " + annotation_path +
                                                  "); it has: " + part_names(*parts));
    if (auto ok = fit_eyes(eyes->mesh, *ann, "mesh " + mesh_path); !ok) return ok.error();
  }
  return HeadSource{skin->mesh, std::move(*ann)};
}

Result<HeadModel> load_head_model(const std::string& mesh_path, const std::string& annotation_path) {
  auto source = load_head_source(mesh_path, annotation_path);
  if (!source) return source.error();
  auto head = build_head_model(source->skin, source->annotation);
  if (!head)
    return make_error(head.error().code,
                      head.error().message + " (mesh " + mesh_path + ", annotation " + annotation_path + ")");
  return head;
}

Result<BuiltInHead> built_in_head(const std::string& name) {
  if (name == "makehuman")
    return BuiltInHead{(data_dir() / "makehuman_head.zae").string(),
                       (data_dir() / "makehuman_head.annotation.json").string()};
  if (name == "cgal")
    return BuiltInHead{(data_dir() / "head.off").string(), (data_dir() / "cgal_head.annotation.json").string()};
  return make_error(ErrorCode::not_found, "no built-in head \"" + name + "\" (known: makehuman, cgal)");
}

Result<HeadModel> load_built_in_head(const std::string& name) {
  auto paths = built_in_head(name);
  if (!paths) return paths.error();
  auto head = load_head_model(paths->mesh_path, paths->annotation_path);
  if (!head) return make_error(head.error().code, head.error().message + data_dir_hint());
  return head;
}

Result<void> check_head_option(const std::string& model, const std::string& annotation) {
  const bool built_in = !model.empty() && built_in_head(model).ok();
  if (built_in && !annotation.empty())
    return make_error(ErrorCode::parse_error,
                      "--head-model " + model + " is a built-in head: it takes no --head-annotation");
  if (!built_in && model.empty() != annotation.empty())
    return make_error(ErrorCode::parse_error,
                      "--head-model FILE and --head-annotation FILE go together (or --head-model makehuman | cgal)");
  return {};
}

Result<HeadModel> load_head_option(const std::string& model, const std::string& annotation) {
  if (auto ok = check_head_option(model, annotation); !ok) return ok.error();
  if (model.empty()) return load_default_head_model();
  if (annotation.empty()) return load_built_in_head(model);
  return load_head_model(model, annotation);
}

std::string default_head_mesh_path() { return built_in_head(kDefaultHead)->mesh_path; }
std::string default_head_annotation_path() { return built_in_head(kDefaultHead)->annotation_path; }
Result<HeadModel> load_default_head_model() { return load_built_in_head(kDefaultHead); }

}  // namespace mbasic
