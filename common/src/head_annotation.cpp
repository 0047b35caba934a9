// The head annotation file: parsing and validation (format in docs/head-model.md).
#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>
#include <nlohmann/json.hpp>

#include "mbasic/common/head_model.hpp"
#include "mbasic/common/json_file.hpp"

namespace mbasic {
namespace {

using nlohmann::json;

struct Fail {
  std::string where;
  Error operator()(const std::string& what) const {
    return make_error(ErrorCode::parse_error, "head annotation: " + where + ": " + what);
  }
};

bool read_number(const json& j, const char* key, double& out) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number()) return false;
  out = it->get<double>();
  return std::isfinite(out);
}

bool read_vec3(const json& v, Vec3& out) {
  if (!v.is_array() || v.size() != 3) return false;
  for (int i = 0; i < 3; ++i) {
    if (!v[i].is_number()) return false;
    out[i] = v[i].get<double>();
    if (!std::isfinite(out[i])) return false;
  }
  return true;
}

bool read_vec3(const json& j, const char* key, Vec3& out) {
  auto it = j.find(key);
  return it != j.end() && read_vec3(*it, out);
}

bool in_paper_range(double v) { return v >= 0.25 && v <= 4.0; }

}  // namespace

namespace {
Result<HeadAnnotation> parse_annotation_fields(const json& j);
}  // namespace

// The fields' checks test types before they read; a value of another type where one is read
// unchecked is refused here too, never thrown to the caller.
Result<HeadAnnotation> parse_head_annotation(const json& j) {
  try {
    return parse_annotation_fields(j);
  } catch (const json::exception& e) {
    return make_error(ErrorCode::parse_error,
                      std::string("head annotation: a field of the wrong type (") + e.what() + ")");
  }
}

namespace {
// Long on purpose: one check per field of the format, in docs/head-model.md's order; split, the
// rules would scatter.
Result<HeadAnnotation> parse_annotation_fields(const json& j) {
  HeadAnnotation a;
  if (!j.is_object()) return Fail{"top level"}("not a JSON object");
  if (j.value("format", "") != "mbasic-head-annotation") return Fail{"format"}("not \"mbasic-head-annotation\"");
  if (j.value("version", 0) != 1) return Fail{"version"}("only version 1 is known");

  // mesh_to_head
  {
    const Fail fail{"mesh_to_head"};
    auto it = j.find("mesh_to_head");
    if (it == j.end() || !it->is_object()) return fail("missing");
    if (!read_number(*it, "scale_mm_per_unit", a.scale_mm_per_unit) || a.scale_mm_per_unit <= 0)
      return fail("scale_mm_per_unit must be a positive number");
    if (!read_vec3(*it, "origin_mesh", a.origin_mesh)) return fail("origin_mesh must be [x, y, z]");
    auto axes = it->find("axes");
    if (axes == it->end() || !axes->is_array() || axes->size() != 3)
      return fail("axes must list three of x, y, z, -x, -y, -z");
    std::set<int> used;
    for (int i = 0; i < 3; ++i) {
      if (!(*axes)[i].is_string()) return fail("axes must be strings");
      std::string s = (*axes)[i].get<std::string>();
      int sign = 1;
      if (!s.empty() && s[0] == '-') {
        sign = -1;
        s = s.substr(1);
      }
      if (s != "x" && s != "y" && s != "z") return fail("unknown axis \"" + s + "\"");
      a.axis_source[i] = s[0] - 'x';
      a.axis_sign[i] = sign;
      used.insert(a.axis_source[i]);
    }
    if (used.size() != 3) return fail("axes must use x, y and z once each");
    // The mapping must keep the frame right-handed.
    Mat3 m(0.0);
    for (int i = 0; i < 3; ++i) m[a.axis_source[i]][i] = a.axis_sign[i];
    if (glm::determinant(m) < 0) return fail("axes mirror the mesh (a left-handed mapping)");
  }

  // source (optional): which meshes of a scene file, and a cut at the neck
  if (auto it = j.find("source"); it != j.end()) {
    const Fail fail{"source"};
    if (!it->is_object()) return fail("must be an object");
    for (auto f = it->begin(); f != it->end(); ++f)
      if (f.key() != "skin" && f.key() != "eyes" && f.key() != "keep_above_y_mm")
        return fail("unknown field \"" + f.key() + "\"");
    auto name = [&](const char* key, std::string& out) {
      auto f = it->find(key);
      if (f == it->end()) return true;
      if (!f->is_string() || f->get<std::string>().empty()) return false;
      out = f->get<std::string>();
      return true;
    };
    if (!name("skin", a.skin_part)) return fail("skin must name a mesh or node");
    if (!name("eyes", a.eye_part)) return fail("eyes must name a mesh or node");
    if (it->contains("keep_above_y_mm") && !read_number(*it, "keep_above_y_mm", a.keep_above_y_mm))
      return fail("keep_above_y_mm must be a number");
    if (a.skin_part.empty() && !a.eye_part.empty()) return fail("eyes needs skin named too");
  }

  // feature_points: all 23
  {
    auto it = j.find("feature_points");
    if (it == j.end() || !it->is_object()) return Fail{"feature_points"}("missing");
    for (const auto& row : feature_point_table()) {
      auto p = it->find(std::string(row.name));
      if (p == it->end() || !read_vec3(*p, a.feature_points[index(row.id)]))
        return Fail{"feature_points"}(std::string(row.name) + " missing or not [x, y, z]");
    }
    for (auto p = it->begin(); p != it->end(); ++p)
      if (!feature_point_from_name(p.key())) return Fail{"feature_points"}("unknown point \"" + p.key() + "\"");
  }

  // muscles: the 19, each once
  {
    auto it = j.find("muscles");
    if (it == j.end() || !it->is_array()) return Fail{"muscles"}("missing");
    std::set<Param> seen;
    for (const auto& m : *it) {
      const std::string name = m.is_object() ? m.value("name", "") : "";
      const Fail fail{"muscle \"" + name + "\""};
      auto id = param_from_name(name);
      if (!id || *id == Param::jaw) return fail("not one of the 19 muscles");
      if (!seen.insert(*id).second) return fail("listed twice");
      const std::string kind = m.value("kind", "");
      double k = 0, ca = 0, cr = 0;
      if (!read_number(m, "k", k) || !read_number(m, "ca", ca) || !read_number(m, "cr", cr) || !in_paper_range(k) ||
          !in_paper_range(ca) || !in_paper_range(cr))
        return fail("k, ca and cr must be numbers in [0.25, 4]");
      if (info(*id).kind == MuscleKind::linear) {
        if (kind != "linear") return fail("must be kind \"linear\"");
        LinearMuscle lm{*id, {}, {}, 0, 0, 0, k, ca, cr};
        double zone_deg = 0;
        if (!read_vec3(m, "attachment", lm.attachment) || !read_vec3(m, "insertion", lm.insertion))
          return fail("attachment and insertion must be [x, y, z]");
        if (glm::length(lm.insertion - lm.attachment) < 1e-3) return fail("attachment and insertion coincide");
        if (!read_number(m, "zone_deg", zone_deg) || zone_deg <= 0 || zone_deg > 90)
          return fail("zone_deg must be in (0, 90]");
        lm.zone_rad = deg_to_rad(zone_deg);
        if (!read_number(m, "rs_mm", lm.rs_mm) || !read_number(m, "rf_mm", lm.rf_mm) || lm.rs_mm <= 0 ||
            lm.rf_mm <= lm.rs_mm)
          return fail("need 0 < rs_mm < rf_mm");
        a.linear_muscles.push_back(lm);
      } else {
        if (kind != "sphincter") return fail("must be kind \"sphincter\"");
        SphincterMuscle sm{*id, {}, 0, 0, k, ca, cr};
        auto axes = m.find("semi_axes_mm");
        if (!read_vec3(m, "centre", sm.centre)) return fail("centre must be [x, y, z]");
        if (axes == m.end() || !axes->is_array() || axes->size() != 2 || !(*axes)[0].is_number() ||
            !(*axes)[1].is_number())
          return fail("semi_axes_mm must be [a, b]");
        sm.semi_axis_x_mm = (*axes)[0].get<double>();
        sm.semi_axis_y_mm = (*axes)[1].get<double>();
        if (!(sm.semi_axis_x_mm > 0) || !(sm.semi_axis_y_mm > 0)) return fail("semi axes must be positive");
        if (auto sq = m.find("squeeze_xy"); sq != m.end()) {
          if (!sq->is_array() || sq->size() != 2 || !(*sq)[0].is_number() || !(*sq)[1].is_number())
            return fail("squeeze_xy must be [sx, sy]");
          sm.squeeze_x = (*sq)[0].get<double>();
          sm.squeeze_y = (*sq)[1].get<double>();
          if (!(sm.squeeze_x >= 0 && sm.squeeze_x <= 1 && sm.squeeze_y >= 0 && sm.squeeze_y <= 1))
            return fail("squeeze_xy values must be in [0, 1]");
        }
        a.sphincters.push_back(sm);
      }
    }
    if (seen.size() != kMuscleCount) return Fail{"muscles"}("all 19 muscles must be listed");
    std::sort(a.linear_muscles.begin(), a.linear_muscles.end(), [](auto& x, auto& y) { return x.id < y.id; });
    std::sort(a.sphincters.begin(), a.sphincters.end(), [](auto& x, auto& y) { return x.id < y.id; });
  }
  if (!read_number(j, "full_contraction_mm", a.full_contraction_mm) || a.full_contraction_mm <= 0 ||
      a.full_contraction_mm > 50)
    return Fail{"full_contraction_mm"}("must be in (0, 50]");

  {
    const Fail fail{"mouth"};
    auto it = j.find("mouth");
    if (it == j.end() || !it->is_object() || !read_number(*it, "lip_line_y_mm", a.lip_line_y_mm) ||
        !read_number(*it, "corner_x_mm", a.mouth_corner_x_mm) ||
        !read_number(*it, "cavity_depth_mm", a.cavity_depth_mm) || a.mouth_corner_x_mm <= 0 || a.cavity_depth_mm <= 0)
      return fail("needs lip_line_y_mm, corner_x_mm > 0 and cavity_depth_mm > 0");
    if (auto cut = it->find("cut"); cut != it->end()) {
      if (!cut->is_boolean()) return fail("cut must be true or false");
      a.cut_mouth = cut->get<bool>();
    }
    if (auto lining = it->find("lining"); lining != it->end()) {
      if (!lining->is_boolean()) return fail("lining must be true or false");
      a.mouth_lining = lining->get<bool>();
    }
  }
  {
    const Fail fail{"jaw"};
    auto it = j.find("jaw");
    double max_deg = 0;
    if (it == j.end() || !it->is_object() || !read_vec3(*it, "pivot", a.jaw.pivot) ||
        !read_vec3(*it, "axis", a.jaw.axis) || !read_number(*it, "max_angle_deg", max_deg))
      return fail("needs pivot, axis and max_angle_deg");
    if (std::abs(glm::length(a.jaw.axis) - 1.0) > 1e-6) return fail("axis must be a unit vector");
    if (max_deg <= 0 || max_deg > 45) return fail("max_angle_deg must be in (0, 45]");
    a.jaw.max_angle_rad = deg_to_rad(max_deg);
    auto r = it->find("region");
    if (r == it->end() || !read_number(*r, "top_y_mm", a.jaw.top_y) || !read_number(*r, "blend_mm", a.jaw.blend) ||
        !read_number(*r, "bottom_y_mm", a.jaw.bottom_y) || !read_number(*r, "neck_blend_mm", a.jaw.neck_blend) ||
        !read_number(*r, "front_z_mm", a.jaw.front_z) || !read_number(*r, "back_blend_mm", a.jaw.back_blend) ||
        a.jaw.blend <= 0 || a.jaw.neck_blend <= 0 || a.jaw.back_blend <= 0 || a.jaw.bottom_y >= a.jaw.top_y)
      return fail("region needs top_y_mm > bottom_y_mm, front_z_mm and positive blends");
  }
  {
    const Fail fail{"eyes"};
    auto it = j.find("eyes");
    if (it == j.end() || !it->is_array() || it->size() != 2) return fail("must list the right and the left eye");
    for (const auto& e : *it) {
      const std::string side = e.value("side", "");
      if (side != "r" && side != "l") return fail("side must be \"r\" or \"l\"");
      EyeSpec& s = a.eyes[side == "r" ? 0 : 1];
      if (!read_vec3(e, "centre", s.centre) || !read_number(e, "radius_mm", s.radius_mm) ||
          !read_number(e, "iris_radius_mm", s.iris_radius_mm) ||
          !read_number(e, "pupil_radius_mm", s.pupil_radius_mm) || !(s.radius_mm > 0) ||
          !(s.iris_radius_mm > s.pupil_radius_mm) || !(s.pupil_radius_mm > 0) || !(s.iris_radius_mm < s.radius_mm))
        return fail("each eye needs centre and radius > iris > pupil > 0");
    }
    if ((*it)[0].value("side", "") == (*it)[1].value("side", "")) return fail("one right and one left eye");
  }
  if (auto it = j.find("lids"); it != j.end()) {
    const Fail fail{"lids"};
    if (!it->is_object() || !read_number(*it, "fold_mm", a.lids.fold_mm) || !read_number(*it, "meet", a.lids.meet) ||
        !(a.lids.fold_mm > 0 && a.lids.fold_mm <= 20) || !(a.lids.meet >= 0 && a.lids.meet <= 1))
      return fail("needs fold_mm in (0, 20] and meet in [0, 1]");
    a.lids.enabled = true;
  }
  if (auto it = j.find("teeth"); it != j.end()) {
    const Fail fail{"teeth"};
    TeethSpec& t = a.teeth;
    if (!it->is_object() || !read_vec3(*it, "front", t.front) || !read_number(*it, "half_width_mm", t.half_width_mm) ||
        !read_number(*it, "depth_mm", t.depth_mm) || !read_number(*it, "height_mm", t.height_mm) ||
        !read_number(*it, "gap_mm", t.gap_mm) || !(t.half_width_mm > 5 && t.half_width_mm < 60) ||
        !(t.depth_mm > 5 && t.depth_mm < 80) || !(t.height_mm > 2 && t.height_mm < 20) ||
        !(t.gap_mm >= 0 && t.gap_mm < 10))
      return fail(
          "needs front [x, y, z], half_width_mm in (5, 60), depth_mm in (5, 80), height_mm in (2, 20), gap_mm in [0, 10)");
    t.enabled = true;
  }
  {
    auto it = j.find("regions");
    if (it == j.end() || !it->is_object()) return Fail{"regions"}("missing");
    for (auto r = it->begin(); r != it->end(); ++r) {
      const Fail fail{"region \"" + r.key() + "\""};
      RegionSpec spec;
      spec.name = r.key();
      const std::string& n = spec.name;
      spec.region = n.rfind("brow", 0) == 0      ? SkinRegion::brow
                    : n.rfind("lip", 0) == 0     ? SkinRegion::lip
                    : n.rfind("nostril", 0) == 0 ? SkinRegion::nostril
                                                 : SkinRegion::skin;
      if (spec.region == SkinRegion::skin) return fail("name must start with brow, lip or nostril");
      const std::string kind = r->value("kind", "");
      auto read_points = [&](std::size_t at_least) {
        auto pts = r->find("points");
        if (pts == r->end() || !pts->is_array() || pts->size() < at_least) return false;
        for (const auto& p : *pts) {
          Vec3 v;
          if (!read_vec3(p, v)) return false;
          spec.polyline.push_back(v);
        }
        return true;
      };
      if (kind == "polyline") {
        if (!read_points(2)) return fail("polyline needs two or more points [x, y, z]");
        if (!read_number(*r, "half_width_mm", spec.half_width_mm) || spec.half_width_mm <= 0)
          return fail("half_width_mm must be positive");
        const std::string ends = r->value("ends", "round");
        if (ends != "round" && ends != "flat") return fail("ends must be \"round\" or \"flat\"");
        spec.shape = ends == "flat" ? RegionShape::flat_band : RegionShape::band;
      } else if (kind == "polygon") {
        if (!read_points(3)) return fail("polygon needs three or more points [x, y, z]");
        spec.shape = RegionShape::polygon;
      } else if (kind == "disc") {
        Vec3 c;
        if (!read_vec3(*r, "centre", c) || !read_number(*r, "radius_mm", spec.half_width_mm) || spec.half_width_mm <= 0)
          return fail("disc needs centre and radius_mm > 0");
        spec.polyline = {c};
        spec.shape = RegionShape::disc;
      } else {
        return fail("kind must be \"polyline\", \"polygon\" or \"disc\"");
      }
      a.regions.push_back(spec);
    }
  }
  return a;
}

}  // namespace

Result<HeadAnnotation> load_head_annotation(const std::string& path) {
  auto j = read_json_file(path, "head annotation");
  if (!j) return j.error();
  auto a = parse_head_annotation(*j);
  if (!a) return make_error(a.error().code, path + ": " + a.error().message);
  return a;
}

}  // namespace mbasic
