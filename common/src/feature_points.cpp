#include "mbasic/common/feature_points.hpp"

#include <bit>
#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

namespace mbasic {
namespace {

using P = FeaturePointId;
using G = PointGroup;

constexpr std::array<FeaturePointInfo, kFeaturePointCount> kTable{{
    {P::brow_r_outer, "brow_r_outer", 'A', G::brows, "right eyebrow, outer end", {17, -1}, false, false},
    {P::brow_l_outer, "brow_l_outer", 'B', G::brows, "left eyebrow, outer end", {26, -1}, false, false},
    {P::brow_r_mid, "brow_r_mid", 'I', G::brows, "right eyebrow, middle (top of arch)", {19, -1}, false, false},
    {P::brow_l_mid, "brow_l_mid", 'J', G::brows, "left eyebrow, middle", {24, -1}, false, false},
    {P::brow_r_inner, "brow_r_inner", 'K', G::brows, "right eyebrow, inner end", {21, -1}, false, false},
    {P::brow_l_inner, "brow_l_inner", 'L', G::brows, "left eyebrow, inner end", {22, -1}, false, false},
    {P::eye_r_outer, "eye_r_outer", 'C', G::eyes, "right eye, outer corner", {36, -1}, false, true},
    {P::eye_l_outer, "eye_l_outer", 'D', G::eyes, "left eye, outer corner", {45, -1}, false, true},
    {P::eye_r_inner, "eye_r_inner", 'S', G::eyes, "right eye, inner corner", {39, -1}, false, true},
    {P::eye_l_inner, "eye_l_inner", 'T', G::eyes, "left eye, inner corner", {42, -1}, false, true},
    {P::lid_r_upper, "lid_r_upper", 'U', G::lids, "right upper eyelid, middle", {37, 38}, false, false},
    {P::lid_l_upper, "lid_l_upper", 'V', G::lids, "left upper eyelid, middle", {43, 44}, false, false},
    {P::lid_r_lower, "lid_r_lower", 'W', G::lids, "right lower eyelid, middle", {40, 41}, false, false},
    {P::lid_l_lower, "lid_l_lower", 'X', G::lids, "left lower eyelid, middle", {46, 47}, false, false},
    {P::nostril_r, "nostril_r", 'E', G::nostrils, "right nostril, centre", {32, -1}, false, true},
    {P::nostril_l, "nostril_l", 'F', G::nostrils, "left nostril, centre", {34, -1}, false, true},
    {P::mouth_r, "mouth_r", 'G', G::mouth, "right mouth corner (lip end point)", {48, -1}, false, false},
    {P::mouth_l, "mouth_l", 'H', G::mouth, "left mouth corner", {54, -1}, false, false},
    {P::lip_upper_r, "lip_upper_r", 'O', G::mouth, "upper lip outline, right of centre", {50, -1}, false, false},
    {P::lip_upper_l, "lip_upper_l", 'P', G::mouth, "upper lip outline, left of centre", {52, -1}, false, false},
    {P::lip_lower_r, "lip_lower_r", 'Q', G::mouth, "lower lip outline, right of centre", {58, -1}, false, false},
    {P::lip_lower_l, "lip_lower_l", 'R', G::mouth, "lower lip outline, left of centre", {56, -1}, false, false},
    {P::chin, "chin", 'Z', G::chin, "chin, lowest point (optional)", {8, -1}, true, false},
}};

// The lip contour's rows: names say the lip and the place, 1..8 from the right corner.
constexpr std::array<std::string_view, kLipContourCount> kContourNames = {
    "lip_contour_upper_1", "lip_contour_upper_2", "lip_contour_upper_3", "lip_contour_upper_4",
    "lip_contour_upper_5", "lip_contour_upper_6", "lip_contour_upper_7", "lip_contour_upper_8",
    "lip_contour_lower_1", "lip_contour_lower_2", "lip_contour_lower_3", "lip_contour_lower_4",
    "lip_contour_lower_5", "lip_contour_lower_6", "lip_contour_lower_7", "lip_contour_lower_8"};

constexpr std::array<FeaturePointInfo, kMaxPointCount> kAllTable = [] {
  std::array<FeaturePointInfo, kMaxPointCount> t{};
  for (std::size_t i = 0; i < kFeaturePointCount; ++i) t[i] = kTable[i];
  for (std::size_t k = 0; k < kLipContourCount; ++k)
    t[kFeaturePointCount + k] = {lip_contour_id(k),
                                 kContourNames[k],
                                 '-',
                                 G::lip_contour,
                                 k < kLipContourPerLip ? "outer upper lip contour" : "outer lower lip contour",
                                 {-1, -1},
                                 true,
                                 false};
  t[index(P::iris_r)] = {P::iris_r, "iris_r", '-',  G::irises, "right iris, centre (where the eye looks)",
                         {-1, -1},  true,     false};
  t[index(P::iris_l)] = {P::iris_l, "iris_l", '-', G::irises, "left iris, centre", {-1, -1}, true, false};
  return t;
}();

constexpr std::uint64_t kAllPointsMask = (std::uint64_t{1} << kMaxPointCount) - 1u;
constexpr std::uint64_t kCoreMask = (std::uint64_t{1} << kCorePointCount) - 1u;
constexpr std::uint64_t kContourMask = ((std::uint64_t{1} << kLipContourCount) - 1u) << kFeaturePointCount;
constexpr std::uint64_t kIrisMask = ((std::uint64_t{1} << kIrisCount) - 1u) << kShapePointCount;

bool finite(Vec2 p) { return std::isfinite(p.x) && std::isfinite(p.y); }

}  // namespace

const std::array<FeaturePointInfo, kFeaturePointCount>& feature_point_table() noexcept { return kTable; }

const std::array<FeaturePointInfo, kMaxPointCount>& all_points_table() noexcept { return kAllTable; }

const FeaturePointInfo& info(FeaturePointId id) noexcept { return kAllTable[index(id)]; }

std::optional<FeaturePointId> feature_point_from_name(std::string_view name) noexcept {
  for (const auto& row : kAllTable)
    if (row.name == name) return row.id;
  return std::nullopt;
}

std::string_view to_string(PointGroup group) noexcept {
  switch (group) {
    case G::brows:
      return "brows";
    case G::eyes:
      return "eyes";
    case G::lids:
      return "lids";
    case G::nostrils:
      return "nostrils";
    case G::mouth:
      return "mouth";
    case G::chin:
      return "chin";
    case G::lip_contour:
      return "lip_contour";
    case G::irises:
      return "irises";
  }
  return "unknown";
}

std::string_view to_string(PointProfile p) noexcept {
  switch (p) {
    case PointProfile::paper:
      return "paper";
    case PointProfile::lip_contour:
      return "lip_contour";
    case PointProfile::eyes:
      return "eyes";
    case PointProfile::lip_contour_eyes:
      return "lip_contour+eyes";
  }
  return "?";
}

Result<PointProfile> point_profile_from_name(std::string_view name) {
  if (name == "0" || name == "paper") return PointProfile::paper;
  if (name == "1" || name == "lip_contour") return PointProfile::lip_contour;
  if (name == "2" || name == "eyes") return PointProfile::eyes;
  if (name == "3" || name == "lip_contour+eyes") return PointProfile::lip_contour_eyes;
  return make_error(ErrorCode::invalid_argument,
                    "point profile \"" + std::string(name) +
                        "\" is not 0 (paper), 1 (lip_contour), 2 (eyes) or 3 (lip_contour+eyes)");
}

void FeaturePointSet::clear(FeaturePointId id) noexcept {
  position[index(id)] = Vec2(0.0);
  confidence[index(id)] = 0.0f;
  valid_mask &= ~(std::uint64_t{1} << index(id));
}

bool FeaturePointSet::lip_contour_complete() const noexcept { return (valid_mask & kContourMask) == kContourMask; }
bool FeaturePointSet::irises_complete() const noexcept { return (valid_mask & kIrisMask) == kIrisMask; }

FeaturePointSet FeaturePointSet::restricted_to(PointProfile p) const noexcept {
  FeaturePointSet out = *this;
  const std::uint64_t keep = profile_mask(p);
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if (!((keep >> i) & 1u)) out.clear(static_cast<FeaturePointId>(i));
  return out;
}

bool FeaturePointSet::core_complete() const noexcept { return (valid_mask & kCoreMask) == kCoreMask; }

std::size_t FeaturePointSet::valid_count() const noexcept {
  return static_cast<std::size_t>(std::popcount(valid_mask & kAllPointsMask));
}

std::optional<Vec2> FeaturePointSet::point_m() const noexcept {
  if (!valid(P::brow_r_outer) || !valid(P::brow_l_outer)) return std::nullopt;
  return 0.5 * (at(P::brow_r_outer) + at(P::brow_l_outer));
}

std::optional<Vec2> FeaturePointSet::point_n() const noexcept {
  if (!valid(P::nostril_r) || !valid(P::nostril_l)) return std::nullopt;
  return 0.5 * (at(P::nostril_r) + at(P::nostril_l));
}

Result<void> validate(const FeaturePointSet& points) {
  if (points.valid_mask & ~kAllPointsMask)
    return make_error(ErrorCode::invalid_argument, "feature points: validity mask has bits set past the irises");
  for (const auto& row : kAllTable) {
    if (!points.valid(row.id)) continue;
    const auto i = index(row.id);
    if (!finite(points.position[i]))
      return make_error(ErrorCode::invalid_argument,
                        "feature point " + std::string(row.name) + ": coordinate is not finite");
    const float c = points.confidence[i];
    if (!(c >= 0.0f && c <= 1.0f))
      return make_error(ErrorCode::invalid_argument,
                        "feature point " + std::string(row.name) + ": confidence outside [0, 1]");
  }
  return {};
}

nlohmann::json to_json(const FeaturePointSet& points, std::string_view image_name) {
  nlohmann::json j;
  j["image"] = std::string(image_name);
  j["ok"] = true;
  nlohmann::json pts = nlohmann::json::object();
  nlohmann::json conf = nlohmann::json::object();
  for (const auto& row : kAllTable) {
    if (!points.valid(row.id)) continue;
    const auto& p = points.at(row.id);
    pts[std::string(row.name)] = {p.x, p.y};
    conf[std::string(row.name)] = points.confidence[index(row.id)];
  }
  j["points"] = std::move(pts);
  j["confidence"] = std::move(conf);
  return j;
}

Result<FeaturePointSet> feature_points_from_json(const nlohmann::json& j) {
  auto fail = [](std::string msg) { return make_error(ErrorCode::parse_error, std::move(msg)); };
  if (!j.is_object()) return fail("feature points JSON: not an object");
  auto ok = j.find("ok");
  if (ok == j.end() || !ok->is_boolean()) return fail("feature points JSON: missing boolean \"ok\"");
  if (!ok->get<bool>()) {
    auto err = j.find("error");
    return make_error(ErrorCode::no_face, err != j.end() && err->is_string() ? err->get<std::string>() : "no face");
  }
  auto pts = j.find("points");
  if (pts == j.end() || !pts->is_object()) return fail("feature points JSON: missing \"points\" object");
  FeaturePointSet out;
  for (auto it = pts->begin(); it != pts->end(); ++it) {
    auto id = feature_point_from_name(it.key());
    if (!id) return fail("feature points JSON: unknown point name \"" + it.key() + "\"");
    const auto& v = it.value();
    if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number())
      return fail("feature points JSON: point \"" + it.key() + "\" is not [x, y]");
    out.set(*id, Vec2(v[0].get<double>(), v[1].get<double>()), 1.0f);
  }
  if (auto conf = j.find("confidence"); conf != j.end()) {
    if (!conf->is_object()) return fail("feature points JSON: \"confidence\" is not an object");
    for (auto it = conf->begin(); it != conf->end(); ++it) {
      auto id = feature_point_from_name(it.key());
      if (!id || !out.valid(*id)) return fail("feature points JSON: confidence for absent point \"" + it.key() + "\"");
      if (!it.value().is_number())
        return fail("feature points JSON: confidence of \"" + it.key() + "\" is not a number");
      out.confidence[index(*id)] = it.value().get<float>();
    }
  }
  if (auto v = validate(out); !v) return v.error();
  return out;
}

}  // namespace mbasic
