#include <cmath>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "default_head.hpp"

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic {
namespace {

using testing::default_head;

// This file's subject is CGAL's head (default_head.hpp); head_import_test.cpp has the others.
std::string cgal_mesh_path() { return built_in_head("cgal")->mesh_path; }
std::string cgal_annotation_path() { return built_in_head("cgal")->annotation_path; }

TEST(MeshIo, OffAndObjAgreeOnASquare) {
  const auto off = parse_off("OFF\n# a square\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
  ASSERT_TRUE(off.ok()) << off.error().message;
  EXPECT_EQ(off->triangles.size(), 2u);
  const auto obj = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nf -4 -3 -2\n");
  ASSERT_TRUE(obj.ok()) << obj.error().message;
  EXPECT_EQ(obj->triangles.size(), 3u);
  EXPECT_EQ(obj->triangles[2][0], 0u);
}

struct BadMesh {
  const char* text;
  bool obj;
  const char* message_part;
};

class MeshRejects : public ::testing::TestWithParam<BadMesh> {};

TEST_P(MeshRejects, WithTheLineAndTheReason) {
  const auto& c = GetParam();
  const auto r = c.obj ? parse_obj(c.text) : parse_off(c.text);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::parse_error);
  EXPECT_NE(r.error().message.find(c.message_part), std::string::npos) << r.error().message;
}

INSTANTIATE_TEST_SUITE_P(
    BadInput, MeshRejects,
    ::testing::Values(BadMesh{"PLY\n", false, "does not start"}, BadMesh{"OFF\n3\n", false, "counts"},
                      BadMesh{"OFF\n3 1 0\n0 0 0\n1 0 0\n", false, "ends inside the vertex list"},
                      BadMesh{"OFF\n3 1 0\n0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n", false, "finite"},
                      BadMesh{"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", false, "out of range"},
                      BadMesh{"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", false, "vertex count >= 3"},
                      BadMesh{"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", false, "ends inside the face list"},
                      BadMesh{"v 0 0 0\nv 1 0 0\nf 1 2 3\n", true, "out of range"},
                      BadMesh{"v 0 0\n", true, "three finite numbers"},
                      BadMesh{"v 0 0 0\nf 1 x 1\n", true, "bad face index"},
                      BadMesh{"# nothing\n", true, "no vertices"}));

TEST(MeshIo, MissingFilesAndUnknownExtensions) {
  auto r = load_mesh("/nonexistent/head.off");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::io_error);
  r = load_mesh(cgal_annotation_path());  // a .json, not a mesh (assimp's turn)
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::parse_error);
  EXPECT_NE(r.error().message.find(cgal_annotation_path()), std::string::npos) << r.error().message;
}

TEST(HeadModel, DefaultHeadImportsInMillimetresWithItsAdditions) {
  const HeadModel& h = default_head();
  EXPECT_EQ(h.skin_vertices, 1487u + h.lip_cut_vertices);
  EXPECT_GT(h.lip_cut_vertices, 8u);               // the seam along the lips has many vertices
  EXPECT_GT(h.positions.size(), h.skin_vertices);  // the cavity and the eyeballs
  std::size_t cavity = 0, eyes = 0;
  for (auto p : h.part) {
    cavity += p == MeshPart::mouth_cavity;
    eyes += p == MeshPart::eyeball_r || p == MeshPart::eyeball_l;
  }
  EXPECT_GT(cavity, 50u);
  EXPECT_GT(eyes, 200u);
  // (A real head's size on each built-in head: head_import_test.cpp.)
  const auto fp = h.feature_positions(h.positions);
  // The frame: left is +X, up is +Y, the nose points to +Z.
  EXPECT_GT(fp[index(FeaturePointId::eye_l_outer)].x, 0.0);
  EXPECT_GT(fp[index(FeaturePointId::brow_l_mid)].y, fp[index(FeaturePointId::eye_l_outer)].y);
  EXPECT_GT(fp[index(FeaturePointId::nostril_l)].z, fp[index(FeaturePointId::eye_l_outer)].z + 20.0);
  // Origin between the outer eye corners, within a millimetre.
  const Vec3 mid = 0.5 * (fp[index(FeaturePointId::eye_l_outer)] + fp[index(FeaturePointId::eye_r_outer)]);
  EXPECT_LT(glm::length(mid), 1.0);
  // Bound points sit where the annotation put them.
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    EXPECT_LT(glm::length(fp[i] - h.annotation.feature_points[i]), 4.0) << feature_point_table()[i].name;
  // Unit normals, painted regions.
  for (const auto& n : h.normals) ASSERT_NEAR(glm::length(n), 1.0f, 1e-4f);
  std::size_t brow = 0, lip = 0, nostril = 0;
  for (auto r : h.region) {
    brow += r == SkinRegion::brow;
    lip += r == SkinRegion::lip;
    nostril += r == SkinRegion::nostril;
  }
  EXPECT_GT(brow, 10u);
  EXPECT_GT(lip, 30u);
  EXPECT_GT(nostril, 0u);
}

nlohmann::json default_annotation_json() {
  std::ifstream in(cgal_annotation_path());
  return nlohmann::json::parse(in);
}

TEST(HeadAnnotation, RejectsEachBrokenField) {
  ASSERT_TRUE(parse_head_annotation(default_annotation_json()).ok());
  struct Case {
    std::function<void(nlohmann::json&)> breakit;
    const char* message_part;
  };
  const std::vector<Case> cases = {
      {[](auto& j) { j["format"] = "something"; }, "format"},
      {[](auto& j) { j["version"] = 2; }, "version"},
      {[](auto& j) { j["feature_points"].erase("chin"); }, "chin"},
      {[](auto& j) {
         j["feature_points"]["nose_tip"] = {0, 0, 0};
       },
       "unknown point"},
      {[](auto& j) {
         j["feature_points"]["mouth_l"] = {0, "a", 0};
       },
       "mouth_l"},
      {[](auto& j) { j["muscles"].erase(0); }, "all 19"},
      {[](auto& j) { j["muscles"][1] = j["muscles"][0]; }, "twice"},
      {[](auto& j) { j["muscles"][0]["k"] = 5.0; }, "[0.25, 4]"},
      {[](auto& j) { j["muscles"][0]["ca"] = 0.1; }, "[0.25, 4]"},
      {[](auto& j) { j["muscles"][0]["rf_mm"] = 1.0; }, "rs_mm < rf_mm"},
      {[](auto& j) { j["muscles"][0]["zone_deg"] = 120; }, "zone_deg"},
      {[](auto& j) { j["muscles"][0]["name"] = "risorius_r"; }, "not one of the 19"},
      {[](auto& j) {
         j["muscles"][16]["semi_axes_mm"] = {-1, 2};
       },
       "semi axes"},
      {[](auto& j) {
         j["jaw"]["axis"] = {1, 1, 0};
       },
       "unit"},
      {[](auto& j) { j["jaw"]["max_angle_deg"] = 90; }, "max_angle_deg"},
      {[](auto& j) { j["eyes"][0]["iris_radius_mm"] = 1.0; }, "radius > iris > pupil"},
      {[](auto& j) {
         j["mesh_to_head"]["axes"] = {"x", "x", "z"};
       },
       "once each"},
      {[](auto& j) {
         j["mesh_to_head"]["axes"] = {"-x", "y", "z"};
       },
       "mirror"},
      {[](auto& j) {
         j["regions"]["cheek"] = {{"kind", "disc"}, {"centre", {0, 0, 0}}, {"radius_mm", 3}};
       },
       "brow, lip or nostril"},
      {[](auto& j) { j["regions"]["brow_r"]["ends"] = "square"; }, "ends must be"},
      {[](auto& j) {
         j["regions"]["lips"]["points"] = {{0, 0, 0}, {1, 0, 0}};
       },
       "three or more"},
      {[](auto& j) { j["regions"]["lips"]["kind"] = "blob"; }, "kind must be"},
  };
  for (const auto& c : cases) {
    auto j = default_annotation_json();
    c.breakit(j);
    const auto r = parse_head_annotation(j);
    ASSERT_FALSE(r.ok()) << c.message_part;
    EXPECT_NE(r.error().message.find(c.message_part), std::string::npos) << r.error().message;
  }
}

TEST(HeadModel, RegionShapesContainWhatTheySay) {
  RegionSpec band{"brow_x", SkinRegion::brow, RegionShape::band, {Vec3(0, 0, 0), Vec3(10, 0, 0)}, 2.0};
  EXPECT_TRUE(region_contains(band, Vec3(5, 1.9, 0)));
  EXPECT_FALSE(region_contains(band, Vec3(5, 2.1, 0)));
  EXPECT_TRUE(region_contains(band, Vec3(11, 0, 0)));  // round end
  RegionSpec flat = band;
  flat.shape = RegionShape::flat_band;
  EXPECT_FALSE(region_contains(flat, Vec3(11, 0, 0)));  // cut square at the end point
  EXPECT_FALSE(region_contains(flat, Vec3(-0.5, 0, 0)));
  EXPECT_TRUE(region_contains(flat, Vec3(9.5, 1, 0)));
  RegionSpec hexagon{"lips",
                     SkinRegion::lip,
                     RegionShape::polygon,
                     {Vec3(-10, 0, 0), Vec3(-3, 5, 0), Vec3(3, 5, 0), Vec3(10, 0, 0), Vec3(3, -5, 0), Vec3(-3, -5, 0)},
                     0.0};
  EXPECT_TRUE(region_contains(hexagon, Vec3(0, 0, 0)));
  EXPECT_TRUE(region_contains(hexagon, Vec3(-9, 0, 0)));
  EXPECT_FALSE(region_contains(hexagon, Vec3(-10.5, 0, 0)));
  EXPECT_FALSE(region_contains(hexagon, Vec3(0, 5.5, 0)));
  EXPECT_FALSE(region_contains(hexagon, Vec3(0, 0, -20)));  // behind the face: never painted
  RegionSpec disc{"nostril_x", SkinRegion::nostril, RegionShape::disc, {Vec3(1, 1, 0)}, 1.0};
  EXPECT_TRUE(region_contains(disc, Vec3(1.5, 1.5, 0)));
  EXPECT_FALSE(region_contains(disc, Vec3(2.1, 1, 0)));
}

TEST(HeadModel, AnAnnotationThatDoesNotFitTheMeshIsRefused) {
  auto j = default_annotation_json();
  j["feature_points"]["chin"] = {0, -300, 40};  // 20 cm below the chin
  auto ann = parse_head_annotation(j);
  ASSERT_TRUE(ann.ok());
  auto mesh = load_mesh(cgal_mesh_path());
  ASSERT_TRUE(mesh.ok());
  auto h = build_head_model(*mesh, *ann);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.error().message.find("chin"), std::string::npos);
  EXPECT_FALSE(load_head_model("/nonexistent.off", cgal_annotation_path()).ok());
  EXPECT_FALSE(load_head_model(cgal_mesh_path(), "/nonexistent.json").ok());
}

// The fast path against the reference, and the Jacobian, on each built-in head:
// head_import_test.cpp.

// The muscles' directions on each built-in head: head_import_test.cpp.

TEST(Expressions, NamesAndValidParameters) {
  for (auto e : kExpressions) {
    auto back = expression_from_name(to_string(e));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, e);
    EXPECT_TRUE(validate(expression_params(e)).ok());
  }
  auto bad = expression_from_name("grimace");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, ErrorCode::not_found);
  EXPECT_NE(bad.error().message.find("smile"), std::string::npos);  // lists the known ones
  EXPECT_EQ(rmse(expression_params(Expression::neutral), SynthesisParams{}), 0.0);
}

}  // namespace
}  // namespace mbasic
