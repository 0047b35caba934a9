#pragma once
// The browser viewer's head: what load_head_source reads (assimp, natively) written out as
// files the page can fetch and the WebAssembly can read without assimp: the skin mesh as OBJ
// and the annotation as JSON, its source block down to the neck cut and its eyeballs as fitted
// to the scene's eye mesh. load_web_head builds the same HeadModel as the desktop decoder's.

#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "mbasic/common/head_model.hpp"

namespace mbasic::decoder::web {

struct WebHeadFiles {
  std::string obj, annotation_json;
};
// annotation: the annotation file's own JSON (its comments and layout kept).
Result<WebHeadFiles> export_web_head(const HeadSource& source, const nlohmann::json& annotation);
Result<HeadModel> load_web_head(std::string_view obj, std::string_view annotation_json);

}  // namespace mbasic::decoder::web
