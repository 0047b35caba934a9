// The built-in heads through the loader the daemons call (load_head_option), and what that
// loader refuses: scene parts that are not there, meshes without faces, unreadable files.
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>

#include <unistd.h>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic {
namespace {

const HeadModel& built_in(const std::string& name) {
  static std::map<std::string, HeadModel> heads;
  auto it = heads.find(name);
  if (it == heads.end()) {
    auto h = load_head_option(name, "");
    if (!h) {
      ADD_FAILURE() << name << ": " << h.error().message;
      std::abort();
    }
    it = heads.emplace(name, std::move(*h)).first;
  }
  return it->second;
}

class BuiltInHead : public ::testing::TestWithParam<const char*> {};

TEST_P(BuiltInHead, ImportsAsAHumanSizedHeadWithItsParts) {
  const HeadModel& h = built_in(GetParam());
  std::size_t cavity = 0, eyes = 0;
  for (auto p : h.part) {
    cavity += p == MeshPart::mouth_cavity || p == MeshPart::mouth_lining;
    eyes += p == MeshPart::eyeball_r || p == MeshPart::eyeball_l;
  }
  EXPECT_GT(cavity, 50u);  // a cavity behind the lips (and on MakeHuman's head its own lining)
  EXPECT_GT(eyes, 200u);
  const auto fp = h.feature_positions(h.positions);
  const double eye_span = glm::length(fp[index(FeaturePointId::eye_l_outer)] - fp[index(FeaturePointId::eye_r_outer)]);
  EXPECT_GT(eye_span, 75.0);
  EXPECT_LT(eye_span, 100.0);
  const double chin_drop = -fp[index(FeaturePointId::chin)].y;
  EXPECT_GT(chin_drop, 80.0);
  EXPECT_LT(chin_drop, 140.0);
  EXPECT_GT(fp[index(FeaturePointId::nostril_l)].z, fp[index(FeaturePointId::eye_l_outer)].z + 15.0);
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    EXPECT_LT(glm::length(fp[i] - h.annotation.feature_points[i]), 4.0) << feature_point_table()[i].name;
  // Each eyeball behind its eye's opening: centred between the corners within 4 mm.
  for (int e = 0; e < 2; ++e) {
    const Vec3 outer = fp[index(e == 0 ? FeaturePointId::eye_r_outer : FeaturePointId::eye_l_outer)];
    const Vec3 inner = fp[index(e == 0 ? FeaturePointId::eye_r_inner : FeaturePointId::eye_l_inner)];
    EXPECT_LT(std::abs(h.annotation.eyes[e].centre.x - 0.5 * (outer.x + inner.x)), 4.0) << e;
    EXPECT_LT(h.annotation.eyes[e].centre.z, std::min(outer.z, inner.z)) << e;
  }
}

TEST_P(BuiltInHead, MusclesAndJawMoveTheFaceTheWayTheirNamesSay) {
  const FaceModel fm(built_in(GetParam()));
  const auto n = fm.neutral_feature_points();
  auto moved_by = [&](Param param, double v) {
    SynthesisParams p;
    p[param] = v;
    return fm.feature_points(p);
  };
  using P = FeaturePointId;
  auto d = [&](const std::array<Vec3, kFeaturePointCount>& m, P id) { return m[index(id)] - n[index(id)]; };
  EXPECT_GT(d(moved_by(Param::frontalis_l, 1), P::brow_l_mid).y, 2.0);  // brow up
  const auto frown = moved_by(Param::corrugator_r, 1);
  EXPECT_GT(d(frown, P::brow_r_inner).x, 1.0);  // the right inner brow moves in (+X, the midline)
  EXPECT_LT(d(frown, P::brow_r_inner).y, 0.0);  // and down
  const auto smile = moved_by(Param::zygomaticus_major_l, 1);
  EXPECT_GT(d(smile, P::mouth_l).y, 2.0);                                         // corner up
  EXPECT_GT(d(smile, P::mouth_l).x, 1.0);                                         // and out
  EXPECT_LT(glm::length(d(smile, P::mouth_r)), 0.2);                              // each muscle moves only its own side
  EXPECT_LT(d(moved_by(Param::depressor_anguli_oris_r, 1), P::mouth_r).y, -1.5);  // corner down
  const auto jaw = moved_by(Param::jaw, 1);
  EXPECT_LT(d(jaw, P::chin).y, -15.0);                   // the chin drops
  EXPECT_LT(d(jaw, P::lip_lower_l).y, -8.0);             // the mouth opens
  EXPECT_LT(std::abs(d(jaw, P::lip_upper_l).y), 0.5);    // the upper lip stays
  EXPECT_LT(glm::length(d(jaw, P::eye_l_outer)), 1e-6);  // rigid points do not move
  // The upper lid closes: by its own parameter on a head with lids, by the sphincter's squeeze
  // on one without (CGAL's).
  const auto blink =
      moved_by(built_in(GetParam()).annotation.lids.enabled ? Param::lid_l : Param::orbicularis_oculi_l, 1);
  EXPECT_LT(d(blink, P::lid_l_upper).y, -3.0);
  EXPECT_LT(glm::length(d(blink, P::eye_l_outer)), 2.0);
}

TEST_P(BuiltInHead, FastPathMatchesTheReferenceOverRandomParameters) {
  const HeadModel& h = built_in(GetParam());
  const FaceModel fm(h);
  const unsigned seed = 77;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<glm::vec3> fast, ref;
  for (int trial = 0; trial < 20; ++trial) {
    SynthesisParams p;
    for (auto& v : p.value) v = u(rng);
    fm.deform(p, fast);
    deform_reference(h, p, ref);
    ASSERT_EQ(fast.size(), ref.size());
    for (std::size_t v = 0; v < fast.size(); ++v)
      ASSERT_LT(glm::length(fast[v] - ref[v]), 1e-3f) << "seed " << seed << " trial " << trial << " vertex " << v;
    // The feature points and the lip contour the fast evaluator gives are the mesh's.
    const auto fp = fm.all_points(p);
    const auto fp_mesh = h.feature_positions(ref);
    for (std::size_t i = 0; i < kShapePointCount; ++i)
      ASSERT_LT(glm::length(fp[i] - fp_mesh[i]), 1e-3) << all_points_table()[i].name;
    const auto first = fm.feature_points(p);
    for (std::size_t i = 0; i < kFeaturePointCount; ++i) ASSERT_EQ(first[i], fp[i]);
  }
}

TEST_P(BuiltInHead, JacobianMatchesFiniteDifferences) {
  const FaceModel fm(built_in(GetParam()));
  SynthesisParams p;
  for (std::size_t i = 0; i < kParamCount; ++i) p.value[i] = 0.2 + 0.03 * i;
  PointJacobian<kShapePointCount> jac;
  const auto base = fm.all_points(p, jac);
  for (std::size_t k = 0; k < kParamCount; ++k) {
    SynthesisParams q = p;
    q.value[k] += 1e-5;
    const auto moved = fm.all_points(q);
    for (std::size_t i = 0; i < kShapePointCount; ++i) {
      const Vec3 fd = (moved[i] - base[i]) / 1e-5;
      EXPECT_LT(glm::length(fd - jac[i][k]), 1e-3 + 1e-3 * glm::length(fd))
          << info(static_cast<Param>(k)).name << " on " << all_points_table()[i].name;
    }
  }
}

// Profile 1's lip contour on the head: 8 places across each lip, right corner to left, on the
// lips' front (in front of the corners), the upper above the lower; the jaw takes the lower
// lip's places down and leaves the upper's.
TEST_P(BuiltInHead, TheLipContourLiesAcrossTheLipsAndTheLowerFollowsTheJaw) {
  const HeadModel& h = built_in(GetParam());
  const FaceModel fm(h);
  const auto& n = fm.neutral_all_points();
  const Vec3 r = n[index(FeaturePointId::mouth_r)], l = n[index(FeaturePointId::mouth_l)];
  for (std::size_t lip = 0; lip < 2; ++lip) {
    double last_x = r.x;
    for (std::size_t k = 0; k < kLipContourPerLip; ++k) {
      const Vec3 p = n[index(lip_contour_id(lip * kLipContourPerLip + k))];
      EXPECT_NEAR(p.x, r.x + (l.x - r.x) * (k + 0.5) / kLipContourPerLip, 1.0) << lip << " " << k;
      EXPECT_GT(p.x, last_x);
      last_x = p.x;
      EXPECT_GT(p.z, std::min(r.z, l.z) - 1.0) << "a place behind the corners: " << lip << " " << k;
    }
  }
  for (std::size_t k = 0; k < kLipContourPerLip; ++k)
    EXPECT_GT(n[index(lip_contour_id(k))].y, n[index(lip_contour_id(k + kLipContourPerLip))].y) << k;
  SynthesisParams open;
  open[Param::jaw] = 0.8;
  const auto moved = fm.all_points(open);
  for (std::size_t k = 2; k < 6; ++k) {  // the middle places
    EXPECT_LT(moved[index(lip_contour_id(kLipContourPerLip + k))].y,
              n[index(lip_contour_id(kLipContourPerLip + k))].y - 3.0)
        << k;
    EXPECT_NEAR(moved[index(lip_contour_id(k))].y, n[index(lip_contour_id(k))].y, 1.0) << k;
  }
}

// The jaw opens the mouth as a real one opens: the corners, between the lips, drop part of the
// lower lip's way (the mesh tracker's corners on real clips: 0.23-0.28) and keep their width,
// and the opening is rounded, not a slot from corner to corner (the places next to the corners
// open much less than the middle's).
TEST_P(BuiltInHead, TheJawTakesTheCornersPartWayAndOpensTheMouthRound) {
  const FaceModel fm(built_in(GetParam()));
  const auto& n = fm.neutral_all_points();
  SynthesisParams open;
  open[Param::jaw] = 0.5;
  const auto m = fm.all_points(open);
  using P = FeaturePointId;
  const double lower_drop = n[index(P::lip_lower_r)].y - m[index(P::lip_lower_r)].y;
  ASSERT_GT(lower_drop, 5.0);
  for (P corner : {P::mouth_r, P::mouth_l}) {
    const double drop = n[index(corner)].y - m[index(corner)].y;
    EXPECT_GT(drop, 0.1 * lower_drop) << index(corner);
    EXPECT_LT(drop, 0.35 * lower_drop) << index(corner);
    EXPECT_NEAR(m[index(corner)].x, n[index(corner)].x, 0.1) << index(corner);
  }
  auto opened = [&](std::size_t k) {  // how much wider the lips are apart at contour place k
    const auto up = index(lip_contour_id(k)), lo = index(lip_contour_id(k + kLipContourPerLip));
    return (m[up].y - m[lo].y) - (n[up].y - n[lo].y);
  };
  const double middle = 0.5 * (opened(3) + opened(4));
  EXPECT_LT(opened(0), 0.7 * middle);
  EXPECT_LT(opened(kLipContourPerLip - 1), 0.7 * middle);
}

// The presets read apart: each one's 22 points differ from neutral's and from every other
// preset's by more than 1.5 mm RMS, 2 px at 600 mm through an 800 px lens (the decoder's
// framed view shows them larger).
TEST_P(BuiltInHead, EachPresetsPointsDifferFromNeutralAndFromEachOther) {
  constexpr double kApartMm = 1.5;
  const FaceModel fm(built_in(GetParam()));
  std::vector<std::array<Vec3, kFeaturePointCount>> points;
  for (auto e : kExpressions) points.push_back(fm.feature_points(expression_params(e)));
  for (std::size_t i = 0; i < points.size(); ++i)
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      double sum = 0;
      for (std::size_t k = 0; k < kCorePointCount; ++k) {
        const Vec3 d = points[i][k] - points[j][k];
        sum += glm::dot(d, d);
      }
      EXPECT_GT(std::sqrt(sum / kCorePointCount), kApartMm)
          << to_string(kExpressions[i]) << " vs " << to_string(kExpressions[j]);
    }
}

INSTANTIATE_TEST_SUITE_P(Heads, BuiltInHead, ::testing::Values("cgal", "makehuman"));

TEST(HeadImport, MakeHumanIsCutAtTheNeckAndKeepsItsEars) {
  const HeadModel& h = built_in("makehuman");
  EXPECT_GT(h.skin_vertices, 3500u);
  EXPECT_LT(h.skin_vertices, 6000u);
  EXPECT_GT(h.lip_cut_vertices, 20u);  // the seam and the band of its mouth's pocket
  double lowest = 0, widest = 0;
  for (std::size_t v = 0; v < h.skin_vertices; ++v) {
    lowest = std::min(lowest, double(h.positions[v].y));
    widest = std::max(widest, double(std::abs(h.positions[v].x)));
  }
  EXPECT_GE(lowest, h.annotation.keep_above_y_mm);
  EXPECT_GT(widest, 70.0);  // the ears stand out beyond the temples
  // A level cut: the triangles across it were clipped, so the surface's open edge at the neck
  // runs along the cut, none of it above (where whole triangles dropped would leave teeth).
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> uses;
  for (const auto& t : h.triangles)
    for (int i = 0; i < 3; ++i)
      if (t[i] < h.skin_vertices && t[(i + 1) % 3] < h.skin_vertices) ++uses[std::minmax(t[i], t[(i + 1) % 3])];
  int on_cut = 0, ragged = 0;
  for (const auto& [edge, n] : uses) {
    if (n != 1) continue;
    const double y0 = h.positions[edge.first].y, y1 = h.positions[edge.second].y;
    if (std::max(y0, y1) > h.annotation.keep_above_y_mm + 25.0) continue;  // not the neck's
    if (std::abs(y0 - h.annotation.keep_above_y_mm) < 1e-3 && std::abs(y1 - h.annotation.keep_above_y_mm) < 1e-3)
      ++on_cut;
    else ++ragged;
  }
  EXPECT_GT(on_cut, 30);
  EXPECT_EQ(ragged, 0);
  // The eyeballs were fitted to the mesh's eyes, not taken from the annotation's numbers.
  for (const auto& e : h.annotation.eyes) {
    EXPECT_GT(e.radius_mm, 10.0);
    EXPECT_LT(e.radius_mm, 16.0);
  }
}

TEST(HeadImport, MakeHumansLidsCloseOverTheEyeWithTheirOwnParameterAndASquintOnlyNarrowsIt) {
  const HeadModel& h = built_in("makehuman");
  const FaceModel fm(h);
  using P = FeaturePointId;
  auto aperture = [&](double lid, double squint, P upper, P lower) {
    SynthesisParams p;
    p[Param::lid_r] = p[Param::lid_l] = lid;
    p[Param::orbicularis_oculi_r] = p[Param::orbicularis_oculi_l] = squint;
    const auto fp = fm.feature_points(p);
    return fp[index(upper)].y - fp[index(lower)].y;
  };
  const double open = aperture(0, 0, P::lid_r_upper, P::lid_r_lower);
  EXPECT_GT(open, 6.0);
  EXPECT_NEAR(aperture(0.5, 0, P::lid_r_upper, P::lid_r_lower), 0.5 * open, 0.15 * open);  // half shut
  EXPECT_LT(std::abs(aperture(1, 0, P::lid_r_upper, P::lid_r_lower)), 1.0);                // a blink: closed
  EXPECT_LT(std::abs(aperture(1, 0, P::lid_l_upper, P::lid_l_lower)), 1.0);
  // Orbicularis oculi alone narrows the eye and leaves it open: a smile's 0.15 hardly, a full
  // squint by less than half; with the lid shut as well the margins overlap, still closed.
  EXPECT_GT(aperture(0, 0.15, P::lid_r_upper, P::lid_r_lower), 0.85 * open);
  EXPECT_GT(aperture(0, 1, P::lid_r_upper, P::lid_r_lower), 0.5 * open);
  EXPECT_LT(aperture(0, 1, P::lid_r_upper, P::lid_r_lower), 0.9 * open);
  EXPECT_LT(aperture(1, 1, P::lid_r_upper, P::lid_r_lower), 1.0);
  // The closed lid covers the eyeball: every lid vertex turns about the eyeball's centre.
  SynthesisParams shut;
  shut[Param::lid_r] = 1;
  std::vector<glm::vec3> at;
  fm.deform(shut, at);
  std::size_t lid_vertices = 0;
  for (std::size_t v = 0; v < h.skin_vertices; ++v) {
    if (h.lid_angle[v] == 0.0f || h.lid_eye[v] != 0) continue;
    ++lid_vertices;
    const Vec3 c = h.annotation.eyes[0].centre;
    const double before = glm::length(Vec3(h.positions[v].x, h.positions[v].y, h.positions[v].z) - c);
    const double after = glm::length(Vec3(at[v].x, at[v].y, at[v].z) - c);
    EXPECT_NEAR(after, before, 1e-3) << v;  // a rotation about the centre, nothing else
  }
  EXPECT_GT(lid_vertices, 30u);
  // CGAL's head has no lids block: no vertex turns.
  for (float a : built_in("cgal").lid_angle) ASSERT_EQ(a, 0.0f);
}

TEST(HeadImport, MakeHumansTeethStayBehindTheLipsAndTheLowerRowFollowsTheJaw) {
  const HeadModel& h = built_in("makehuman");
  const FaceModel fm(h);
  std::size_t teeth = 0, tongue = 0;
  for (auto p : h.part) {
    teeth += p == MeshPart::teeth;
    tongue += p == MeshPart::tongue;
  }
  EXPECT_EQ(teeth, 2u * 12u * 8u);  // two rows of a dozen boxes
  EXPECT_GT(tongue, 100u);
  SynthesisParams open;
  open[Param::jaw] = 1;
  std::vector<glm::vec3> at;
  fm.deform(open, at);
  double upper_moved = 0, lower_drop = 1e9;
  for (std::size_t v = 0; v < h.positions.size(); ++v) {
    if (h.part[v] != MeshPart::teeth && h.part[v] != MeshPart::tongue) continue;
    const double dy = at[v].y - h.positions[v].y;
    if (h.jaw_weight[v] == 0.0f)
      upper_moved = std::max(upper_moved, std::abs(dy) + glm::length(at[v] - h.positions[v]));
    else lower_drop = std::min(lower_drop, -dy);
  }
  EXPECT_EQ(upper_moved, 0.0);  // fixed to the skull
  EXPECT_GT(lower_drop, 1.0);   // every lower tooth and the tongue go down with the jaw
}

class HeadFiles : public ::testing::Test {
 protected:
  std::filesystem::path dir_ =
      std::filesystem::temp_directory_path() / ("mbasic_head_import_" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::create_directories(dir_); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const auto p = dir_ / name;
    std::ofstream(p) << text;
    return p.string();
  }
  std::string annotation_with(const std::function<void(nlohmann::json&)>& change) {
    std::ifstream in(built_in_head("makehuman")->annotation_path);
    auto j = nlohmann::json::parse(in);
    change(j);
    return write("head.annotation.json", j.dump());
  }
};

TEST_F(HeadFiles, ASceneWithoutTheNamedPartsIsRefusedNamingFileAndField) {
  const std::string mesh = built_in_head("makehuman")->mesh_path;
  auto r = load_head_option(mesh, annotation_with([](auto& j) { j["source"]["skin"] = "torso"; }));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::not_found);
  EXPECT_NE(r.error().message.find("source.skin"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find(mesh), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("human-baseObject"), std::string::npos) << r.error().message;  // what it has
  r = load_head_option(mesh, annotation_with([](auto& j) { j["source"]["eyes"] = "no-eyes"; }));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("source.eyes"), std::string::npos) << r.error().message;
  // The skin named as the eyes: no eye on one side of it is a clear refusal, not a model.
  r = load_head_option(mesh, annotation_with([](auto& j) { j["source"]["eyes"] = "human-baseObject"; }));
  EXPECT_FALSE(r.ok());
}

TEST_F(HeadFiles, AnnotationPointsOffTheMeshAndBadSourceFieldsAreRefused) {
  const std::string mesh = built_in_head("makehuman")->mesh_path;
  auto r = load_head_option(mesh, annotation_with([](auto& j) { j["feature_points"]["chin"] = {0, -200, 0}; }));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("chin"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("annotation"), std::string::npos) << r.error().message;
  for (auto change : std::vector<std::function<void(nlohmann::json&)>>{
           [](auto& j) { j["source"]["colour"] = "red"; }, [](auto& j) { j["source"]["skin"] = 3; },
           [](auto& j) { j["source"]["keep_above_y_mm"] = "low"; }, [](auto& j) { j["mouth"]["cut"] = "no"; },
           [](auto& j) { j["lids"]["meet"] = 1.5; },
           [](auto& j) {
             j["lids"] = {{"fold_mm", 0}, {"meet", 0.3}};
           },
           [](auto& j) { j["lids"] = "yes"; }, [](auto& j) { j["teeth"]["height_mm"] = 40; },
           [](auto& j) { j["teeth"].erase("front"); }, [](auto& j) { j["mouth"]["lining"] = 1; }}) {
    r = load_head_option(mesh, annotation_with(change));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::parse_error) << r.error().message;
  }
  // Teeth in front of the closed lips are refused.
  r = load_head_option(mesh, annotation_with([](auto& j) { j["teeth"]["front"] = {0, -66.6, 30}; }));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("in front of the skin"), std::string::npos) << r.error().message;
  // A cut above the whole head leaves nothing.
  r = load_head_option(mesh, annotation_with([](auto& j) { j["source"]["keep_above_y_mm"] = 500.0; }));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("keep_above_y_mm"), std::string::npos) << r.error().message;
}

TEST_F(HeadFiles, MeshesWithoutFacesAndUnreadableFilesAreRefused) {
  // PLY goes through assimp: vertices only.
  const std::string ply =
      write("points.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "end_header\n0 0 0\n1 0 0\n0 1 0\n");
  auto r = load_mesh(ply);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(ply), std::string::npos) << r.error().message;
  r = load_mesh(write("garbage.glb", "not a mesh at all"));
  EXPECT_FALSE(r.ok());
  r = load_mesh((dir_ / "missing.zae").string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::io_error);
  // A PLY with a face reads through the same path.
  const auto tri = load_mesh(
      write("tri.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"));
  ASSERT_TRUE(tri.ok()) << tri.error().message;
  EXPECT_EQ(tri->triangles.size(), 1u);
  EXPECT_EQ(tri->positions.size(), 3u);
}

TEST(HeadOption, BuiltInNamesStandAloneAndFilesNeedAnAnnotation) {
  EXPECT_TRUE(check_head_option("", "").ok());
  EXPECT_TRUE(check_head_option("makehuman", "").ok());
  EXPECT_TRUE(check_head_option("cgal", "").ok());
  EXPECT_TRUE(check_head_option("my_head.glb", "my_head.json").ok());
  EXPECT_FALSE(check_head_option("makehuman", "my_head.json").ok());
  EXPECT_FALSE(check_head_option("my_head.glb", "").ok());
  EXPECT_FALSE(check_head_option("", "my_head.json").ok());
  const auto unknown = built_in_head("mannequin");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("makehuman"), std::string::npos);
}

}  // namespace
}  // namespace mbasic
