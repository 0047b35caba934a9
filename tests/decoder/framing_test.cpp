// The framed view: the face at its share of the frame, the head's rotation kept, its
// position's noise smoothed away and its slow drift followed.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "default_head.hpp"
#include "mbasic/decoder/framing.hpp"

namespace mbasic::decoder {
namespace {

const PinholeCamera kCamera = PinholeCamera::create(800.0, 640, 480).value();

// The projected height, crown to chin, of the head in a pose; and where its centre lands.
struct Seen {
  double face_px, centre_x, centre_y;
};
Seen seen(const HeadModel& head, const HeadPose& pose) {
  double top = 1e9, bottom = -1e9, crown_y = -1e9, front_z = -1e9, back_z = 1e9;
  for (std::size_t v = 0; v < head.skin_vertices; ++v) {
    crown_y = std::max(crown_y, double(head.positions[v].y));
    front_z = std::max(front_z, double(head.positions[v].z));
    back_z = std::min(back_z, double(head.positions[v].z));
  }
  const Vec3 chin = head.annotation.feature_points[index(FeaturePointId::chin)];
  for (std::size_t v = 0; v < head.skin_vertices; ++v) {
    const Vec3 p(head.positions[v].x, head.positions[v].y, head.positions[v].z);
    if (p.y < chin.y || p.z < 0.5 * (front_z + back_z)) continue;  // the face: the front half above the chin
    const auto q = kCamera.project(pose.head_to_camera.apply(p));
    if (!q) continue;
    top = std::min(top, q->y);
    bottom = std::max(bottom, q->y);
  }
  const auto c = kCamera.project(pose.head_to_camera.apply(Vec3(0, 0.5 * (crown_y + chin.y), 0)));
  return {bottom - top, c ? c->x : 0, c ? c->y : 0};
}

TEST(Framing, TheFaceFillsTwoThirdsOfTheFrameWhateverTheDistance) {
  const HeadModel& head = testing::default_head();
  for (double z : {400.0, 600.0, 1500.0}) {
    FramingCamera framing(head, kCamera);
    const HeadPose decoded = HeadPose::from_euler_deg(0, 0, 0, Vec3(60, -30, z));
    const HeadPose framed = framing.frame(decoded, -1);
    const Seen s = seen(head, framed);
    EXPECT_NEAR(s.face_px / kCamera.height(), 2.0 / 3.0, 0.03) << z;  // fitted facing at the middle; here off it
    // The rotation is the decoded one.
    EXPECT_LT(glm::length(framed.head_to_camera.rotation[0] - decoded.head_to_camera.rotation[0]), 1e-12);
  }
}

TEST(Framing, FollowsSlowDriftButNotFrameToFrameNoise) {
  const HeadModel& head = testing::default_head();
  FramingCamera framing(head, kCamera);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 4.0);  // mm of translation jitter a frame
  const double dt = 1.0 / 30;
  std::vector<double> xs;
  for (int i = 0; i < 300; ++i) {
    const HeadPose decoded =
        HeadPose::from_euler_deg(10 * std::sin(i * 0.05), 0, 0, Vec3(noise(rng), 20 + noise(rng), 600));
    xs.push_back(seen(head, framing.frame(decoded, dt)).centre_x);
  }
  // Jitter of the decoded centre is 4 mm, 5.3 px at 600 mm; framed, well under a pixel.
  double jitter = 0;
  for (std::size_t i = 100; i < xs.size(); ++i) jitter += std::abs(xs[i] - xs[i - 1]);
  jitter /= double(xs.size() - 100);
  EXPECT_LT(jitter, 0.8);
  // A steady drift 60 mm to the right: the framed head moves right, by less than the drift,
  // and within its reach.
  double before = xs.back(), after = 0;
  for (int i = 0; i < 150; ++i)
    after = seen(head, framing.frame(HeadPose::from_euler_deg(0, 0, 0, Vec3(60, 20, 600)), dt)).centre_x;
  EXPECT_GT(after - before, 20.0);
  EXPECT_LT(after - kCamera.width() / 2.0, 0.15 * kCamera.width() + 1.0);
  // A reset takes the next pose as it is.
  framing.reset();
  const double fresh = seen(head, framing.frame(HeadPose::from_euler_deg(0, 0, 0, Vec3(-60, 20, 600)), dt)).centre_x;
  EXPECT_LT(fresh, kCamera.width() / 2.0 - 20.0);
}

TEST(Framing, ViewNames) {
  EXPECT_EQ(*view_from_name("framed"), View::framed);
  EXPECT_EQ(*view_from_name("camera"), View::camera);
  EXPECT_FALSE(view_from_name("orbit").ok());
}

}  // namespace
}  // namespace mbasic::decoder
