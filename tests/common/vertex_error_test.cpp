#include "mbasic/common/vertex_error.hpp"

#include <algorithm>

#include <gtest/gtest.h>

#include "default_head.hpp"

namespace mbasic {
namespace {

// The moving skin is the face (what muscles and jaw move), not the back of the head or the
// neck's base; the error is zero for the truth and grows with a wrong parameter.
TEST(VertexError, TheMovingSkinIsTheFaceAndTheErrorMeasuresTheDifference) {
  const FaceModel& face = testing::default_face();
  const auto moving = moving_skin_vertices(face);
  const HeadModel& head = face.head();
  ASSERT_GT(moving.size(), head.skin_vertices / 10);
  ASSERT_LT(moving.size(), head.skin_vertices * 3 / 4);
  const double lip_z = head.annotation.feature_points[index(FeaturePointId::lip_upper_r)].z;
  for (auto v : moving) {
    ASSERT_LT(v, head.skin_vertices);
    EXPECT_GT(head.positions[v].z, lip_z - 90.0) << "vertex " << v << " is on the back of the head";
  }
  SynthesisParams truth;
  truth[Param::zygomaticus_major_r] = 0.6;
  truth[Param::jaw] = 0.3;
  std::vector<double> same, off;
  append_vertex_errors(face, moving, truth, truth, same);
  ASSERT_EQ(same.size(), moving.size());
  EXPECT_EQ(*std::max_element(same.begin(), same.end()), 0.0);
  SynthesisParams wrong = truth;
  wrong[Param::jaw] = 0.6;
  append_vertex_errors(face, moving, wrong, truth, off);
  EXPECT_EQ(off.size(), moving.size());
  EXPECT_GT(*std::max_element(off.begin(), off.end()), 2.0) << "a wrong jaw moves the chin by millimetres";
}

}  // namespace
}  // namespace mbasic
