#include "mbasic/common/feature_points.hpp"

#include <cmath>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace mbasic {
namespace {

TEST(FeaturePointTable, MatchesTheSharedContract) {
  const auto& t = feature_point_table();
  ASSERT_EQ(t.size(), 23u);
  // Names and letters in id order, exactly as ../shared/FEATURE-POINTS.md lists them.
  const char* names[] = {"brow_r_outer", "brow_l_outer", "brow_r_mid",  "brow_l_mid",  "brow_r_inner", "brow_l_inner",
                         "eye_r_outer",  "eye_l_outer",  "eye_r_inner", "eye_l_inner", "lid_r_upper",  "lid_l_upper",
                         "lid_r_lower",  "lid_l_lower",  "nostril_r",   "nostril_l",   "mouth_r",      "mouth_l",
                         "lip_upper_r",  "lip_upper_l",  "lip_lower_r", "lip_lower_l", "chin"};
  const std::string letters = "ABIJKLCDSTUVWXEFGHOPQRZ";
  const int ibug_first[] = {17, 26, 19, 24, 21, 22, 36, 45, 39, 42, 37, 43, 40, 46, 32, 34, 48, 54, 50, 52, 58, 56, 8};
  std::set<std::string_view> seen_names;
  std::set<char> seen_letters;
  for (std::size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(index(t[i].id), i);
    EXPECT_EQ(t[i].name, names[i]);
    EXPECT_EQ(t[i].letter, letters[i]) << t[i].name;
    EXPECT_EQ(t[i].ibug68[0], ibug_first[i]) << t[i].name;
    EXPECT_EQ(t[i].optional, i == 22) << t[i].name;
    seen_names.insert(t[i].name);
    seen_letters.insert(t[i].letter);
    EXPECT_EQ(feature_point_from_name(t[i].name), t[i].id);
  }
  EXPECT_EQ(seen_names.size(), 23u);
  EXPECT_EQ(seen_letters.size(), 23u);
  // The lids are means of two iBUG landmarks.
  EXPECT_EQ(info(FeaturePointId::lid_l_lower).ibug68[1], 47);
  EXPECT_EQ(info(FeaturePointId::nostril_r).ibug68[1], -1);
  EXPECT_FALSE(feature_point_from_name("nose_tip").has_value());
}

TEST(FeaturePointTable, TheLipContourFollowsTheTwentyThree) {
  const auto& all = all_points_table();
  ASSERT_EQ(all.size(), kMaxPointCount);
  for (std::size_t i = 0; i < kFeaturePointCount; ++i) EXPECT_EQ(all[i].name, feature_point_table()[i].name);
  std::set<std::string_view> names;
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const auto& row = all[kFeaturePointCount + k];
    EXPECT_EQ(row.id, lip_contour_id(k));
    EXPECT_EQ(row.group, PointGroup::lip_contour);
    EXPECT_TRUE(row.optional);
    EXPECT_FALSE(row.rigid);
    EXPECT_EQ(feature_point_from_name(row.name), row.id);
    names.insert(row.name);
  }
  EXPECT_EQ(names.size(), kLipContourCount);
  EXPECT_EQ(all[kFeaturePointCount].name, "lip_contour_upper_1");
  EXPECT_EQ(all[kShapePointCount - 1].name, "lip_contour_lower_8");
  EXPECT_EQ(all[index(FeaturePointId::iris_r)].name, "iris_r");
  EXPECT_EQ(all[kMaxPointCount - 1].name, "iris_l");
  EXPECT_EQ(all[kMaxPointCount - 1].group, PointGroup::irises);
  EXPECT_EQ(point_count(PointProfile::paper), 23u);
  EXPECT_EQ(point_count(PointProfile::lip_contour), 39u);
  EXPECT_EQ(point_count(PointProfile::eyes), 25u);
  EXPECT_EQ(point_count(PointProfile::lip_contour_eyes), 41u);
  // Each profile's points in its wire order, and the id mask they make.
  for (unsigned p = 0; p <= kMaxPointProfile; ++p) {
    const auto profile = static_cast<PointProfile>(p);
    std::uint64_t mask = 0;
    for (std::size_t k = 0; k < point_count(profile); ++k) mask |= std::uint64_t{1} << profile_point(profile, k);
    EXPECT_EQ(mask, profile_mask(profile)) << p;
  }
  EXPECT_EQ(profile_point(PointProfile::eyes, 23), index(FeaturePointId::iris_r));
  EXPECT_EQ(point_profile_from_name("1").value(), PointProfile::lip_contour);
  EXPECT_EQ(point_profile_from_name("paper").value(), PointProfile::paper);
  EXPECT_EQ(point_profile_from_name("2").value(), PointProfile::eyes);
  EXPECT_EQ(point_profile_from_name("lip_contour+eyes").value(), PointProfile::lip_contour_eyes);
  EXPECT_FALSE(point_profile_from_name("4").ok());
  EXPECT_FALSE(point_profile_from_name("").ok());
}

FeaturePointSet some_points() {
  FeaturePointSet s;
  for (const auto& row : feature_point_table())
    if (!row.optional) s.set(row.id, Vec2(100.0 + index(row.id) * 3.25, 200.0 - index(row.id)), 0.5f);
  return s;
}

TEST(FeaturePointSet, ValidityAndDerivedPoints) {
  FeaturePointSet s = some_points();
  EXPECT_TRUE(s.core_complete());
  EXPECT_EQ(s.valid_count(), 22u);
  EXPECT_FALSE(s.valid(FeaturePointId::chin));
  const auto m = s.point_m();
  ASSERT_TRUE(m.has_value());
  EXPECT_DOUBLE_EQ(m->x, 0.5 * (s.at(FeaturePointId::brow_r_outer).x + s.at(FeaturePointId::brow_l_outer).x));
  s.clear(FeaturePointId::nostril_l);
  EXPECT_FALSE(s.point_n().has_value());
  EXPECT_FALSE(s.core_complete());
  EXPECT_TRUE(validate(s).ok());
}

TEST(FeaturePointSet, RejectsNaNInfinityAndBadConfidence) {
  FeaturePointSet s = some_points();
  s.set(FeaturePointId::mouth_l, Vec2(std::nan(""), 3.0));
  auto r = validate(s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::invalid_argument);
  EXPECT_NE(r.error().message.find("mouth_l"), std::string::npos);

  s = some_points();
  s.set(FeaturePointId::eye_r_inner, Vec2(1.0, INFINITY));
  EXPECT_FALSE(validate(s).ok());

  s = some_points();
  s.confidence[index(FeaturePointId::brow_l_mid)] = 1.5f;
  r = validate(s);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("confidence"), std::string::npos);

  s = some_points();
  s.valid_mask |= std::uint64_t{1} << 30;  // a lip contour place: fine
  EXPECT_TRUE(validate(s).ok());
  s.valid_mask |= std::uint64_t{1} << kMaxPointCount;  // past the last point of any profile
  EXPECT_FALSE(validate(s).ok());

  // An invalid point may hold anything: it is not looked at.
  s = some_points();
  s.clear(FeaturePointId::chin);
  s.position[index(FeaturePointId::chin)] = Vec2(std::nan(""));
  EXPECT_TRUE(validate(s).ok());
}

TEST(FeaturePointSet, TheContourIsAllOrNoneAndAProfileRestrictsIt) {
  FeaturePointSet s = some_points();
  EXPECT_FALSE(s.lip_contour_complete());
  for (std::size_t k = 0; k < kLipContourCount; ++k) s.set(lip_contour_id(k), Vec2(10.0 * k, 5.0));
  EXPECT_TRUE(s.lip_contour_complete());
  EXPECT_EQ(s.valid_count(), 22u + 16u);
  const auto paper = s.restricted_to(PointProfile::paper);
  EXPECT_EQ(paper.valid_mask, s.valid_mask & ((std::uint64_t{1} << 23) - 1));
  EXPECT_EQ(paper.position[index(lip_contour_id(3))], Vec2(0.0));
  EXPECT_EQ(s.restricted_to(PointProfile::lip_contour).valid_mask, s.valid_mask);
  // The irises go with the eyes' extension only.
  s.set(FeaturePointId::iris_r, Vec2(1.0, 2.0));
  s.set(FeaturePointId::iris_l, Vec2(3.0, 4.0));
  EXPECT_TRUE(s.irises_complete());
  EXPECT_FALSE(s.restricted_to(PointProfile::lip_contour).irises_complete());
  EXPECT_EQ(s.restricted_to(PointProfile::eyes).valid_mask, paper.valid_mask | (std::uint64_t{3} << 39));
  EXPECT_EQ(s.restricted_to(PointProfile::lip_contour_eyes).valid_mask, s.valid_mask);
  // JSON carries the contour by name.
  auto back = feature_points_from_json(to_json(s, "x"));
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->valid_mask, s.valid_mask);
  EXPECT_EQ(back->at(lip_contour_id(7)), Vec2(70.0, 5.0));
}

TEST(FeaturePointJson, RoundTripsTheSharedForm) {
  FeaturePointSet s = some_points();
  s.set(FeaturePointId::chin, Vec2(150.125, 400.5), 0.25f);
  const nlohmann::json j = to_json(s, "frame_0001.png");
  EXPECT_EQ(j["image"], "frame_0001.png");
  EXPECT_EQ(j["ok"], true);
  EXPECT_EQ(j["points"]["chin"][0], 150.125);
  const auto back = feature_points_from_json(nlohmann::json::parse(j.dump()));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->valid_mask, s.valid_mask);
  for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
    EXPECT_EQ(back->position[i], s.position[i]);
    EXPECT_FLOAT_EQ(back->confidence[i], s.confidence[i]);
  }
}

struct BadJson {
  const char* text;
  ErrorCode code;
  const char* message_part;
};

class FeaturePointJsonRejects : public testing::TestWithParam<BadJson> {};

TEST_P(FeaturePointJsonRejects, WithAClearError) {
  const auto r = feature_points_from_json(nlohmann::json::parse(GetParam().text));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, GetParam().code);
  EXPECT_NE(r.error().message.find(GetParam().message_part), std::string::npos) << r.error().message;
}

INSTANTIATE_TEST_SUITE_P(
    BadInput, FeaturePointJsonRejects,
    testing::Values(BadJson{R"([1, 2])", ErrorCode::parse_error, "not an object"},
                    BadJson{R"({"points": {}})", ErrorCode::parse_error, "\"ok\""},
                    BadJson{R"({"ok": false, "error": "no face found"})", ErrorCode::no_face, "no face found"},
                    BadJson{R"({"ok": true})", ErrorCode::parse_error, "points"},
                    BadJson{R"({"ok": true, "points": {"nose": [1, 2]}})", ErrorCode::parse_error,
                            "unknown point name"},
                    BadJson{R"({"ok": true, "points": {"chin": [1]}})", ErrorCode::parse_error, "[x, y]"},
                    BadJson{R"({"ok": true, "points": {"chin": ["a", 2]}})", ErrorCode::parse_error, "[x, y]"},
                    BadJson{R"({"ok": true, "points": {"chin": [1, 2]}, "confidence": {"chin": 7}})",
                            ErrorCode::invalid_argument, "confidence"},
                    BadJson{R"({"ok": true, "points": {"chin": [1, 2]}, "confidence": {"mouth_l": 0.5}})",
                            ErrorCode::parse_error, "absent point"}));

}  // namespace
}  // namespace mbasic
