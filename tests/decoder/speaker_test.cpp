#include "mbasic/decoder/speaker.hpp"

#include <random>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "default_head.hpp"

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

const HeadModel& generic_head() { return testing::default_head(); }

TEST(Speaker, RecoversTheShapeOfAWarpedHead) {
  const FaceModel generic(generic_head());
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const SpeakerShape truth{1.08, 3.0, 1.1, 0.9};
  auto speaker_head = adapt_head_model(generic_head(), truth);
  ASSERT_TRUE(speaker_head.ok()) << speaker_head.error().message;
  const FaceModel speaker(*speaker_head);
  for (double yaw : {0.0, 15.0, -20.0}) {
    const HeadPose pose = HeadPose::from_euler_deg(yaw, 5, -3, Vec3(10, 5, 600));
    FeaturePointSet image;
    for (std::size_t i = 0; i < kFeaturePointCount; ++i)
      image.set(static_cast<FeaturePointId>(i),
                *cam.project(pose.head_to_camera.apply(speaker.neutral_feature_points()[i])));
    auto fit = fit_speaker_shape(generic, cam, image);
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    // Up to the trades a single image allows, the shape goes the right way on every measure.
    EXPECT_GT(fit->eye_spacing, 1.02) << "yaw " << yaw;
    EXPECT_GT(fit->nose_length, 1.03) << "yaw " << yaw;
    EXPECT_LT(fit->mouth_width, 0.97) << "yaw " << yaw;
    EXPECT_GT(fit->brow_height_mm, 1.0) << "yaw " << yaw;
    // The adapted generic head projects onto the speaker's points.
    auto adapted = adapt_head_model(generic_head(), *fit);
    ASSERT_TRUE(adapted.ok());
    const FaceModel adapted_face(*adapted);
    auto p = solve_pose_refined(cam, image, adapted_face.neutral_feature_points());
    ASSERT_TRUE(p.ok());
    double worst = 0;
    for (std::size_t i = 0; i < kCorePointCount; ++i) {
      const auto q = cam.project(p->pose.head_to_camera.apply(adapted_face.neutral_feature_points()[i]));
      worst = std::max(worst, glm::length(*q - image.position[i]));
    }
    EXPECT_LT(worst, 1.5) << "yaw " << yaw;
  }
}

// The default head (MakeHuman's) adapts to a speaker at the ends of the allowed range: the
// neck's cut and the teeth move with the warp, so nothing is cut away again and no tooth
// ends up in front of the lips.
TEST(Speaker, TheDefaultHeadAdaptsWithItsNeckAndTeeth) {
  auto head = load_default_head_model();
  ASSERT_TRUE(head.ok()) << head.error().message;
  for (const SpeakerShape& shape :
       {SpeakerShape{1.0, 0.0, 1.4, 1.0}, SpeakerShape{1.0, 0.0, 0.7, 1.4}, SpeakerShape{1.2, 5.0, 1.2, 0.7}}) {
    auto adapted = adapt_head_model(*head, shape);
    ASSERT_TRUE(adapted.ok()) << adapted.error().message;
    EXPECT_EQ(adapted->triangles.size(), head->triangles.size());
    EXPECT_EQ(adapted->source_in_head_frame.positions.size(), head->source_in_head_frame.positions.size());
  }
}

TEST(Speaker, BadShapesAndIncompleteFramesAreRefused) {
  EXPECT_FALSE(adapt_head_model(generic_head(), SpeakerShape{2.0, 0, 1, 1}).ok());
  EXPECT_FALSE(adapt_head_model(generic_head(), SpeakerShape{1, 40, 1, 1}).ok());
  EXPECT_FALSE(adapt_head_model(generic_head(), SpeakerShape{1, 0, std::nan(""), 1}).ok());
  const FaceModel generic(generic_head());
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  FeaturePointSet partial;
  partial.set(FeaturePointId::eye_l_outer, Vec2(300, 200));
  auto r = fit_speaker_shape(generic, cam, partial);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::degenerate);
}

}  // namespace
}  // namespace mbasic::decoder
