// Meshes in any format assimp reads (COLLADA and its zipped .zae, glTF, PLY, FBX, ...): each
// mesh of the scene, placed by its node's transform, welded by position and range-checked.
#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include "mbasic/common/head_model.hpp"

namespace mbasic {
namespace {

struct Walk {
  const aiScene& scene;
  const MeshLimits& limits;
  std::vector<NamedMesh> out;
  std::size_t vertices = 0, triangles = 0;

  Result<void> node(const aiNode& n, const aiMatrix4x4& parent) {
    const aiMatrix4x4 at = parent * n.mTransformation;
    for (unsigned k = 0; k < n.mNumMeshes; ++k) {
      if (n.mMeshes[k] >= scene.mNumMeshes)
        return make_error(ErrorCode::parse_error, "a node names a mesh the file lacks");
      if (auto ok = mesh(*scene.mMeshes[n.mMeshes[k]], n.mName.C_Str(), at); !ok) return ok;
    }
    for (unsigned c = 0; c < n.mNumChildren; ++c)
      if (auto ok = node(*n.mChildren[c], at); !ok) return ok;
    return {};
  }

  // Triangles only (points and lines are dropped); vertices at the same position become one,
  // as a file splits them at every UV or normal seam and the import needs the surface's
  // topology (the mouth's cut follows edges).
  Result<void> mesh(const aiMesh& m, const std::string& node_name, const aiMatrix4x4& at) {
    NamedMesh part;
    part.name = m.mName.length > 0 ? m.mName.C_Str() : node_name;
    part.node = node_name;
    std::map<std::array<double, 3>, std::uint32_t> welded;
    std::vector<std::uint32_t> remap(m.mNumVertices);
    for (unsigned v = 0; v < m.mNumVertices; ++v) {
      const aiVector3D p = at * m.mVertices[v];
      const std::array<double, 3> key{p.x, p.y, p.z};
      if (!std::isfinite(key[0]) || !std::isfinite(key[1]) || !std::isfinite(key[2]))
        return make_error(ErrorCode::parse_error, "mesh \"" + part.name + "\": a vertex is not finite");
      auto [it, fresh] = welded.emplace(key, static_cast<std::uint32_t>(part.mesh.positions.size()));
      if (fresh) {
        if (++vertices > limits.max_vertices) return make_error(ErrorCode::parse_error, "more vertices than the limit");
        part.mesh.positions.emplace_back(key[0], key[1], key[2]);
      }
      remap[v] = it->second;
    }
    for (unsigned f = 0; f < m.mNumFaces; ++f) {
      const aiFace& face = m.mFaces[f];
      if (face.mNumIndices != 3) continue;
      std::array<std::uint32_t, 3> t{};
      for (int i = 0; i < 3; ++i) {
        if (face.mIndices[i] >= m.mNumVertices)
          return make_error(ErrorCode::parse_error, "mesh \"" + part.name + "\": face index out of range");
        t[i] = remap[face.mIndices[i]];
      }
      if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;  // collapsed by the weld
      if (++triangles > limits.max_triangles)
        return make_error(ErrorCode::parse_error, "more triangles than the limit");
      part.mesh.triangles.push_back(t);
    }
    if (!part.mesh.triangles.empty()) out.push_back(std::move(part));
    return {};
  }
};

}  // namespace

Result<std::vector<NamedMesh>> load_mesh_parts(const std::string& path, const MeshLimits& limits) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    return make_error(ErrorCode::io_error, "mesh " + path + ": cannot be read");
  Assimp::Importer importer;
  // No normals, UVs or materials are read, so none are generated.
  const aiScene* scene = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_ValidateDataStructure);
  if (scene == nullptr || scene->mRootNode == nullptr)
    return make_error(ErrorCode::parse_error, "mesh " + path + ": " + importer.GetErrorString());
  Walk walk{*scene, limits, {}};
  if (auto ok = walk.node(*scene->mRootNode, aiMatrix4x4()); !ok)
    return make_error(ok.error().code, "mesh " + path + ": " + ok.error().message);
  if (walk.out.empty()) return make_error(ErrorCode::parse_error, "mesh " + path + ": no triangles");
  return std::move(walk.out);
}

}  // namespace mbasic
