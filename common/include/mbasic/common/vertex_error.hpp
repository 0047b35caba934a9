#pragma once
// The vertex error: how far a reconstructed face is from the true one where a viewer looks,
// in millimetres over the face's moving skin. Two mixes of muscles that move the face alike
// are a small vertex error and a large parameter error; the viewer sees the first.
#include <cstdint>
#include <vector>

#include "mbasic/common/face_model.hpp"
#include "mbasic/common/params.hpp"

namespace mbasic {

// The skin vertices some parameter moves: each parameter at full contraction alone moves
// them by more than kMovingSkinMm (the lids' skin included; the back of the head, the ears
// and the neck's base not).
inline constexpr double kMovingSkinMm = 0.05;
std::vector<std::uint32_t> moving_skin_vertices(const FaceModel& face);

// Per vertex of `vertices`, the distance (mm, head frame) between the head deformed by
// `estimate` and by `truth`; appended to `out`.
void append_vertex_errors(const FaceModel& face, const std::vector<std::uint32_t>& vertices,
                          const SynthesisParams& estimate, const SynthesisParams& truth, std::vector<double>& out);

}  // namespace mbasic
