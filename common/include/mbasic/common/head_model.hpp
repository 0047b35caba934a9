#pragma once
// The 3D head: the data set the analyzer's synthetic camera and the synthesizer share.
// A generic mesh (OFF or OBJ) plus an annotation (JSON, docs/head-model.md) become a
// HeadModel in the head frame of docs/conventions.md: millimetres, X to the subject's left,
// Y up, Z out of the face. The import adds what the mesh lacks: the mouth cut open along
// the lip line, a mouth cavity, two eyeballs, and vertex normals.

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>
#include <nlohmann/json_fwd.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/geometry.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic {

// A triangle mesh as read from a file, before import.
struct RawMesh {
  std::vector<Vec3> positions;
  std::vector<std::array<std::uint32_t, 3>> triangles;
};

// Limits that protect the loaders from hostile files.
struct MeshLimits {
  std::size_t max_vertices = 1'000'000;
  std::size_t max_triangles = 2'000'000;
};

// OFF ("OFF" header, counts, vertices, faces; polygons are fanned into triangles) and
// Wavefront OBJ (v and f lines; texture and normal indices ignored; negative indices
// allowed). Errors name the line.
Result<RawMesh> parse_off(std::string_view text, const MeshLimits& limits = {});
Result<RawMesh> parse_obj(std::string_view text, const MeshLimits& limits = {});
// By extension: .off and .obj through the parsers above; any other format through assimp,
// all of the file's meshes in one.
Result<RawMesh> load_mesh(const std::string& path, const MeshLimits& limits = {});
// Wavefront OBJ text (v and f lines) that parse_obj reads back exactly (17 digits).
std::string to_obj(const RawMesh& mesh);

// One mesh of a scene file (COLLADA, glTF, FBX, PLY, ...; src/mesh_assimp.cpp), placed by its
// node's transform, its vertices welded by position.
struct NamedMesh {
  std::string name;  // the mesh's own name, or its node's when it has none
  std::string node;
  RawMesh mesh;
};
Result<std::vector<NamedMesh>> load_mesh_parts(const std::string& path, const MeshLimits& limits = {});

// ---- The annotation ------------------------------------------------------------------

struct LinearMuscle {
  Param id;
  Vec3 attachment;      // V1, on the bone (mm)
  Vec3 insertion;       // V2, in the skin
  double zone_rad;      // Omega: half-angle of the zone of influence around V1 -> V2
  double rs_mm, rf_mm;  // radial fall-off starts at Rs and ends at Rf (from V1), Rs < Rf
  double k, ca, cr;     // strength and the paper's angular and radial exponents, in [0.25, 4]
};

// Waters' sphincter: squeezes the skin inside an ellipse (in the X-Y plane of the head)
// toward its centre.
struct SphincterMuscle {
  Param id;
  Vec3 centre;
  double semi_axis_x_mm, semi_axis_y_mm;
  double k, ca, cr;                     // k in [0.25, 4]: at full contraction and weight 1 the skin moves k / 2
                                        // of the way to the centre (at most all of it)
  double squeeze_x = 1, squeeze_y = 1;  // per-axis share: the eyelids close vertically
};

struct JawSpec {
  Vec3 pivot;            // on the axis through both jaw joints
  Vec3 axis;             // unit; positive rotation opens the mouth
  double max_angle_rad;  // the opening at jaw = 1
  // The region the jaw moves: full weight below top_y - blend down to bottom_y + neck_blend,
  // fading to zero over the blends, and in front of front_z (fading over back_blend).
  double top_y, blend, bottom_y, neck_blend, front_z, back_blend;
};

struct EyeSpec {
  Vec3 centre;
  double radius_mm, iris_radius_mm, pupil_radius_mm;
};

// Eyelids that close over the eyeball: orbicularis oculi at 1 turns the upper lid down and
// the lower lid up about the eyeball's centre (an x axis) until their margins meet. The lid
// skin follows fully from the margin to fold_mm beyond it, fading out over another fold_mm,
// and tapers to nothing at the eye corners.
struct LidSpec {
  bool enabled = false;  // without a "lids" block the sphincter alone narrows the eye
  double fold_mm = 6.0;
  double meet = 0.3;  // where the margins meet, from the lower (0) to the upper (1)
};

// Regions a renderer paints on the skin (for the synthetic camera).
enum class SkinRegion : std::uint8_t { skin = 0, brow, lip, nostril };
// The shapes are tested in the X-Y plane of the neutral head, in front of the lowest point
// of the shape less 15 mm (so the back of the head is never painted). The renderer paints
// them per fragment from the neutral position (decoder/src/renderer.cpp mirrors
// region_contains in GLSL), so a painted edge is where the shape says, and it moves with
// the skin.
enum class RegionShape : std::uint8_t {
  band,       // within half_width of the polyline; round ends (as a brush would paint it)
  flat_band,  // the same, cut square at both ends (a brow's tips are its end points)
  polygon,    // inside the closed polygon (lips: the outline through their feature points)
  disc,       // within half_width of polyline[0]
};
struct RegionSpec {
  std::string name;
  SkinRegion region;
  RegionShape shape = RegionShape::band;
  std::vector<Vec3> polyline;  // the points of the band, polygon or disc centre
  double half_width_mm = 0;    // band half width, disc radius
};

// The depth behind which the region paints nothing: its lowest point's z less 15 mm.
double region_z_limit(const RegionSpec& region);
// Whether the neutral skin point p is inside the region (see RegionShape).
bool region_contains(const RegionSpec& region, const Vec3& p);

// Teeth and a tongue inside the mouth (optional): two rows of teeth on a horseshoe arch, the
// upper fixed to the skull, the lower and the tongue on the jaw. front is the arch's front at
// the midline, between the rows; at neutral every tooth must lie behind the skin.
struct TeethSpec {
  bool enabled = false;
  Vec3 front{0.0};
  double half_width_mm = 20, depth_mm = 30;  // the arch: x = w sin t, z = front - d (1 - cos t)
  double height_mm = 9, gap_mm = 1;          // each row's height; the rows' gap at the front
};

struct HeadAnnotation {
  // Mesh units to the head frame: head = scale * axes(mesh - origin_mesh).
  double scale_mm_per_unit = 1.0;
  std::array<int, 3> axis_source{0, 1, 2};  // head axis i comes from mesh axis axis_source[i]
  std::array<int, 3> axis_sign{1, 1, 1};
  Vec3 origin_mesh{0.0};
  // Which meshes of a scene file are the head ("source"; empty: the whole file is the skin).
  std::string skin_part;  // the skin's mesh (or node) name
  std::string eye_part;   // the eyes' mesh: when named, it places and sizes the eyeballs
  double keep_above_y_mm = -std::numeric_limits<double>::infinity();  // a body cut at the neck
  std::array<Vec3, kFeaturePointCount> feature_points{};
  std::vector<LinearMuscle> linear_muscles;  // the 16, in Param order
  std::vector<SphincterMuscle> sphincters;   // the 3, in Param order
  double full_contraction_mm = 7.0;          // a linear muscle's pull at weight 1, k = 1
  double lip_line_y_mm = 0, mouth_corner_x_mm = 0, cavity_depth_mm = 30;
  bool cut_mouth = true;      // false: the mesh's lips are apart already (a slit into a mouth)
  bool mouth_lining = false;  // the mesh has its own mouth behind the lips: no cavity is added
  JawSpec jaw{};
  std::array<EyeSpec, 2> eyes{};  // right, left
  LidSpec lids;
  TeethSpec teeth;
  std::vector<RegionSpec> regions;
};

// Validates everything: all 23 points, all 19 muscles once each with K, Ca, Cr in
// [0.25, 4], 0 < Rs < Rf, zone in (0, 90] degrees, a unit jaw axis, finite numbers.
Result<HeadAnnotation> parse_head_annotation(const nlohmann::json& j);
Result<HeadAnnotation> load_head_annotation(const std::string& path);

// ---- The imported model --------------------------------------------------------------

// mouth_lining: skin inside the mouth (a mesh's own), deformed with the skin, shaded as the
// cavity is but in the mucosa's colour.
enum class MeshPart : std::uint8_t { skin = 0, mouth_cavity, eyeball_r, eyeball_l, teeth, tongue, mouth_lining };

// A point fixed on the skin: a triangle and barycentric weights, so it moves with the mesh.
struct SurfacePoint {
  std::uint32_t triangle = 0;
  std::array<double, 3> weights{};
};

struct HeadModel {
  std::vector<glm::vec3> positions;  // neutral, head frame, mm
  std::vector<glm::vec3> normals;
  std::vector<std::array<std::uint32_t, 3>> triangles;
  std::vector<MeshPart> part;        // per vertex
  std::vector<SkinRegion> region;    // per vertex, for painting
  std::size_t skin_vertices = 0;     // vertices [0, skin_vertices) are skin
  std::size_t lip_cut_vertices = 0;  // how many vertices the mouth cut duplicated
  std::vector<float> jaw_weight;     // per vertex: the share of the jaw rotation it follows
  // Per vertex: the lid rotation (rad, about +x through its eye's centre) at orbicularis
  // oculi 1, positive closing an upper lid, negative a lower one; 0 off the lids.
  std::vector<float> lid_angle;
  std::vector<std::uint8_t> lid_eye;  // per vertex: 0 right, 1 left (where lid_angle != 0)
  // Each eyeball's semi-axes (x, y, z; mm) about its eye's centre: an ellipsoid, wider than
  // the eye is deep so the sclera reaches the corners. A gaze slides the eyeball's surface
  // over this shape (common/gaze.hpp), so a turned eye never pokes through the lids.
  std::array<Vec3, 2> eyeball_semi_axes{};
  // The 23 feature points, then the lip contour's 16 places (derived from the mouth's feature
  // points: common/src/head_model.cpp, bind_lip_contour).
  std::array<SurfacePoint, kShapePointCount> feature_points{};
  HeadAnnotation annotation;
  // The mesh as it came in, in the head frame, before the cut: the input of a re-import
  // (speaker adaptation warps it and builds again).
  RawMesh source_in_head_frame;

  // The 23 feature points and the lip contour on a (deformed) copy of positions.
  std::array<Vec3, kShapePointCount> feature_positions(const std::vector<glm::vec3>& at) const;
};

// A mesh point in the head frame (the annotation's mesh_to_head).
Vec3 mesh_to_head(const HeadAnnotation& annotation, const Vec3& p);

Result<HeadModel> build_head_model(const RawMesh& mesh, const HeadAnnotation& annotation);
// What build_head_model takes, read from a mesh file and its annotation: the skin's mesh (a
// scene file's named part, or the whole file) and the annotation, its eyeballs fitted to the
// eye part when one is named. (The browser viewer's head is this, written out: decoder/web.)
struct HeadSource {
  RawMesh skin;
  HeadAnnotation annotation;
};
Result<HeadSource> load_head_source(const std::string& mesh_path, const std::string& annotation_path);
// Reads the annotation, then the mesh: with a "source" block, the named parts of a scene
// file; the eye part, when named, fits each eyeball (centre and radius) to its half of it.
Result<HeadModel> load_head_model(const std::string& mesh_path, const std::string& annotation_path);

// The heads the build provides, each with its committed annotation: "makehuman" (the
// default: MakeHuman's head, from Debian's assimp-testmodels, with lids, teeth and ears) and
// "cgal" (CGAL's head.off, from libcgal-demo: the paper analyzer's tuning subject).
inline constexpr const char* kDefaultHead = "makehuman";
struct BuiltInHead {
  std::string mesh_path, annotation_path;
};
// Unknown names are not_found, listing the known ones.
Result<BuiltInHead> built_in_head(const std::string& name);
Result<HeadModel> load_built_in_head(const std::string& name);
Result<HeadModel> load_default_head_model();
// What a --head-model / --head-annotation pair names: empty, the default head; a built-in
// name alone; or a mesh file with its annotation.
Result<HeadModel> load_head_option(const std::string& model, const std::string& annotation);
// The pair's check, for a command line: a file needs an annotation, a built-in name none.
Result<void> check_head_option(const std::string& model, const std::string& annotation);
std::string default_head_mesh_path();
std::string default_head_annotation_path();

// Area-weighted vertex normals.
void compute_vertex_normals(const std::vector<glm::vec3>& positions,
                            const std::vector<std::array<std::uint32_t, 3>>& triangles,
                            std::vector<glm::vec3>& normals);

}  // namespace mbasic
