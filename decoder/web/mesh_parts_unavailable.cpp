// The browser build reads its head as OBJ (web_head.hpp): scene files need assimp, which it
// does not have.
#include "mbasic/common/head_model.hpp"

namespace mbasic {

Result<std::vector<NamedMesh>> load_mesh_parts(const std::string& path, const MeshLimits&) {
  return make_error(ErrorCode::unavailable, "this build reads OFF and OBJ meshes only, not " + path);
}

}  // namespace mbasic
