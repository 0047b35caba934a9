// mbasic-web-head: writes the browser viewer's head (web_head.hpp) into a folder: head.obj and
// head.annotation.json, from a built-in head (makehuman, the default, or cgal) or a mesh file
// with its annotation. The build runs it for the web viewer's files.
#include <cstdio>
#include <fstream>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "mbasic/common/head_model.hpp"
#include "web_head.hpp"

int main(int argc, char** argv) {
  CLI::App app{"mbasic-web-head: the browser viewer's head files"};
  std::string out_dir, model = mbasic::kDefaultHead, annotation;
  app.add_option("out", out_dir, "folder to write head.obj and head.annotation.json into")->required();
  app.add_option("--head-model", model, "a built-in head (makehuman, cgal) or a mesh file");
  app.add_option("--head-annotation", annotation, "the mesh file's annotation");
  CLI11_PARSE(app, argc, argv);
  std::string mesh_path = model, annotation_path = annotation;
  if (annotation.empty()) {
    auto built_in = mbasic::built_in_head(model);
    if (!built_in) return std::fprintf(stderr, "mbasic-web-head: %s\n", built_in.error().message.c_str()), 2;
    mesh_path = built_in->mesh_path, annotation_path = built_in->annotation_path;
  }
  auto source = mbasic::load_head_source(mesh_path, annotation_path);
  if (!source) return std::fprintf(stderr, "mbasic-web-head: %s\n", source.error().message.c_str()), 4;
  std::ifstream in(annotation_path);
  const auto json = nlohmann::json::parse(in, nullptr, false);
  auto files = mbasic::decoder::web::export_web_head(*source, json);
  if (!files) return std::fprintf(stderr, "mbasic-web-head: %s\n", files.error().message.c_str()), 4;
  for (const auto& [name, text] : {std::pair{std::string("/head.obj"), files->obj},
                                   std::pair{std::string("/head.annotation.json"), files->annotation_json}}) {
    std::ofstream out(out_dir + name, std::ios::binary);
    out << text;
    if (!out) return std::fprintf(stderr, "mbasic-web-head: cannot write %s%s\n", out_dir.c_str(), name.c_str()), 6;
  }
  return 0;
}
