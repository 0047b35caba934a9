#pragma once
// The tests' fixed subject, CGAL's head (their thresholds were set on it), and its forward
// model, loaded once per test binary. head_import_test.cpp runs each built-in head, the
// default (MakeHuman's) among them.
#include <cstdio>
#include <cstdlib>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic::testing {

inline const HeadModel& default_head() {
  static const HeadModel head = [] {
    auto h = load_built_in_head("cgal");
    if (!h) {
      std::fprintf(stderr, "the default head does not load: %s\n", h.error().message.c_str());
      std::abort();
    }
    return std::move(*h);
  }();
  return head;
}

inline const FaceModel& default_face() {
  static const FaceModel face(default_head());
  return face;
}

}  // namespace mbasic::testing
