#include "web_head.hpp"

namespace mbasic::decoder::web {

Result<WebHeadFiles> export_web_head(const HeadSource& source, const nlohmann::json& annotation) {
  if (!annotation.is_object() || !annotation.contains("eyes") || !annotation["eyes"].is_array() ||
      annotation["eyes"].size() != 2)
    return make_error(ErrorCode::parse_error, "web head: the annotation has no two eyes");
  nlohmann::json out = annotation;
  // The skin is the whole OBJ now; the eye mesh's fit is in the eyes.
  if (out.contains("source")) {
    out["source"].erase("skin");
    out["source"].erase("eyes");
    if (out["source"].empty()) out.erase("source");
  }
  for (auto& e : out["eyes"]) {
    const std::string side = e.value("side", "");
    if (side != "r" && side != "l") return make_error(ErrorCode::parse_error, "web head: an eye's side is not r or l");
    const EyeSpec& fitted = source.annotation.eyes[side == "r" ? 0 : 1];
    e["centre"] = {fitted.centre.x, fitted.centre.y, fitted.centre.z};
    e["radius_mm"] = fitted.radius_mm;
  }
  return WebHeadFiles{to_obj(source.skin), out.dump(1)};
}

Result<HeadModel> load_web_head(std::string_view obj, std::string_view annotation_json) {
  auto mesh = parse_obj(obj);
  if (!mesh) return make_error(mesh.error().code, "web head mesh: " + mesh.error().message);
  const auto j = nlohmann::json::parse(annotation_json, nullptr, false);
  if (j.is_discarded()) return make_error(ErrorCode::parse_error, "web head annotation: not JSON");
  auto annotation = parse_head_annotation(j);
  if (!annotation) return make_error(annotation.error().code, "web head annotation: " + annotation.error().message);
  return build_head_model(*mesh, *annotation);
}

}  // namespace mbasic::decoder::web
