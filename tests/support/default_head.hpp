#pragma once
// The default head and its forward model, loaded once per test binary.
#include <cstdio>
#include <cstdlib>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic::testing {

inline const HeadModel& default_head() {
  static const HeadModel head = [] {
    auto h = load_default_head_model();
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
