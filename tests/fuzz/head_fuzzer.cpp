// Fuzz target: the head's files as the browser viewer and --head-model read them. The first
// byte chooses: even, an OBJ mesh (parse_obj: a mesh or an error, never a crash; a mesh
// written back with to_obj reads back the same); odd, an annotation (JSON, then
// parse_head_annotation: an annotation or an error, never a crash nor a thrown exception).
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include <nlohmann/json.hpp>

#include "mbasic/common/head_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  if (data[0] % 2 == 0) {
    mbasic::MeshLimits limits;
    limits.max_vertices = 10'000, limits.max_triangles = 20'000;  // the fuzzer's inputs are small
    auto mesh = mbasic::parse_obj(text, limits);
    if (!mesh) return 0;
    auto again = mbasic::parse_obj(mbasic::to_obj(*mesh), limits);
    if (!again || again->positions != mesh->positions || again->triangles != mesh->triangles) std::abort();
    return 0;
  }
  const auto j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) return 0;
  (void)mbasic::parse_head_annotation(j);
  return 0;
}
