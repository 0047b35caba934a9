#include "mbasic/common/camera.hpp"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

namespace mbasic {
namespace {

TEST(Camera, ProjectionRoundTripsThroughBackProjection) {
  const auto cam = PinholeCamera::create(800.0, 810.0, 321.0, 238.5, 640, 480);
  ASSERT_TRUE(cam.ok());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-150.0, 150.0), z(300.0, 1200.0);
  for (int i = 0; i < 1000; ++i) {
    const Vec3 p(xy(rng), xy(rng), z(rng));
    const auto px = cam->project(p);
    ASSERT_TRUE(px.has_value());
    const auto back = cam->back_project(*px, p.z);
    ASSERT_TRUE(back.ok());
    EXPECT_NEAR(glm::length(*back - p), 0.0, 1e-9);
  }
}

TEST(Camera, PrincipalPointIsTheImageOfTheOpticalAxis) {
  const auto cam = PinholeCamera::create(800.0, 640, 480);
  ASSERT_TRUE(cam.ok());
  const auto px = cam->project(Vec3(0, 0, 500));
  ASSERT_TRUE(px.has_value());
  EXPECT_DOUBLE_EQ(px->x, 319.5);
  EXPECT_DOUBLE_EQ(px->y, 239.5);
  // Camera y points down: a point below the axis lands lower in the image.
  EXPECT_GT(cam->project(Vec3(0, 10, 500))->y, px->y);
  EXPECT_TRUE(cam->in_image(*px));
  EXPECT_FALSE(cam->in_image(Vec2(-1.0, 10.0)));
  EXPECT_FALSE(cam->in_image(Vec2(639.6, 10.0)));
}

TEST(Camera, PointsBehindOrOnTheCameraDoNotProject) {
  const auto cam = PinholeCamera::create(800.0, 640, 480);
  ASSERT_TRUE(cam.ok());
  EXPECT_FALSE(cam->project(Vec3(0, 0, 0)).has_value());
  EXPECT_FALSE(cam->project(Vec3(1, 2, -100)).has_value());
  EXPECT_FALSE(cam->project(Vec3(std::nan(""), 0, 100)).has_value());
}

struct BadCamera {
  double fx, fy, cx, cy;
  int w, h;
  const char* expected_message_part;
};

class CameraRejects : public testing::TestWithParam<BadCamera> {};

TEST_P(CameraRejects, WithAClearError) {
  const auto& c = GetParam();
  const auto cam = PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, c.w, c.h);
  ASSERT_FALSE(cam.ok());
  EXPECT_EQ(cam.error().code, ErrorCode::invalid_argument);
  EXPECT_NE(cam.error().message.find(c.expected_message_part), std::string::npos) << cam.error().message;
}

constexpr double kInf = std::numeric_limits<double>::infinity();
INSTANTIATE_TEST_SUITE_P(BadInput, CameraRejects,
                         testing::Values(BadCamera{0.0, 800, 320, 240, 640, 480, "focal length"},
                                         BadCamera{800, -1.0, 320, 240, 640, 480, "focal length"},
                                         BadCamera{std::nan(""), 800, 320, 240, 640, 480, "focal length"},
                                         BadCamera{kInf, 800, 320, 240, 640, 480, "focal length"},
                                         BadCamera{800, 800, std::nan(""), 240, 640, 480, "principal point"},
                                         BadCamera{800, 800, 320, 240, 0, 480, "image size"},
                                         BadCamera{800, 800, 320, 240, 640, -5, "image size"},
                                         BadCamera{800, 800, 320, 240, 100000, 480, "image size"}));

TEST(Camera, BackProjectRejectsBadDepthAndPixels) {
  const auto cam = PinholeCamera::create(800.0, 640, 480);
  ASSERT_TRUE(cam.ok());
  EXPECT_FALSE(cam->back_project(Vec2(10, 10), 0.0).ok());
  EXPECT_FALSE(cam->back_project(Vec2(10, 10), -3.0).ok());
  EXPECT_FALSE(cam->back_project(Vec2(10, 10), std::nan("")).ok());
  const auto bad_pixel = cam->back_project(Vec2(std::nan(""), 10), 500.0);
  ASSERT_FALSE(bad_pixel.ok());
  EXPECT_EQ(bad_pixel.error().code, ErrorCode::invalid_argument);
}

}  // namespace
}  // namespace mbasic
