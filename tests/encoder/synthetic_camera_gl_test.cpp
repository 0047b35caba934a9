// The synthetic camera (label gl: it renders through headless EGL).
#include "mbasic/encoder/synthetic_camera.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace mbasic::encoder {
namespace {

int brightness(const cv::Mat& img, const Vec2& p) {
  const cv::Vec3b c = img.at<cv::Vec3b>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x)));
  return c[0] + c[1] + c[2];
}

// The darkest pixel within r of p (features are small; the points sit on their edges).
int darkest_near(const cv::Mat& img, const Vec2& p, int r) {
  int best = 1000;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) best = std::min(best, brightness(img, p + Vec2(dx, dy)));
  return best;
}

TEST(SyntheticCameraGLTest, TruthPointsLandOnThePaintedFeatures) {
  SyntheticCameraOptions o;
  o.script = "head-turn";  // frame 0: neutral, facing the camera
  auto cam = SyntheticCamera::create(o);
  ASSERT_TRUE(cam.ok()) << cam.error().message;
  auto f = (*cam)->next();
  ASSERT_TRUE(f.ok()) << f.error().message;
  ASSERT_EQ(f->bgr.cols, 640);
  ASSERT_EQ(f->bgr.rows, 480);
  const auto& pts = f->truth.points;
  EXPECT_TRUE(pts.core_complete());  // a frontal face shows all 22
  using P = FeaturePointId;
  const int forehead = brightness(f->bgr, 0.5 * (pts.at(P::brow_r_mid) + pts.at(P::brow_l_mid)) + Vec2(0, -25));
  // The pupil sits between the lids: dark. The brows are dark. The nostrils darker than skin.
  for (auto [upper, lower] : {std::pair{P::lid_r_upper, P::lid_r_lower}, std::pair{P::lid_l_upper, P::lid_l_lower}})
    EXPECT_LT(darkest_near(f->bgr, 0.5 * (pts.at(upper) + pts.at(lower)), 2), 150);
  for (auto brow : {P::brow_r_mid, P::brow_l_mid}) EXPECT_LT(darkest_near(f->bgr, pts.at(brow), 3), forehead / 2);
  for (auto nostril : {P::nostril_r, P::nostril_l}) EXPECT_LT(darkest_near(f->bgr, pts.at(nostril), 3), forehead - 60);
  // The mouth corners at the lip ends: red near them.
  for (auto corner : {P::mouth_r, P::mouth_l}) {
    bool red = false;
    for (int dy = -4; dy <= 4; ++dy)
      for (int dx = -4; dx <= 4; ++dx) {
        const cv::Vec3b c =
            f->bgr.at<cv::Vec3b>(static_cast<int>(pts.at(corner).y) + dy, static_cast<int>(pts.at(corner).x) + dx);
        red |= c[2] > c[1] + 40;
      }
    EXPECT_TRUE(red) << info(corner).name;
  }
}

// The gaze script films the eyes turning: the truth's irises lie on the painted pupils (dark),
// move from between the corners toward the side the gaze says, and the truth says the gaze.
TEST(SyntheticCameraGLTest, TheGazeScriptTurnsTheEyesAndTheIrisesAreOnThePupils) {
  SyntheticCameraOptions o;
  o.script = "gaze";
  auto cam = SyntheticCamera::create(o);
  ASSERT_TRUE(cam.ok()) << cam.error().message;
  using P = FeaturePointId;
  double ahead_x = 0;
  for (int i = 0; i <= 26; ++i) {
    auto f = (*cam)->next();
    ASSERT_TRUE(f.ok());
    const auto& pts = f->truth.points;
    ASSERT_TRUE(pts.irises_complete()) << i;
    for (P iris : {P::iris_r, P::iris_l}) EXPECT_LT(darkest_near(f->bgr, pts.at(iris), 1), 60) << i;
    const double mid_r = 0.5 * (pts.at(P::eye_r_outer).x + pts.at(P::eye_r_inner).x);
    if (i == 0) {
      EXPECT_EQ(f->truth.gaze.yaw_deg, 0.0);
      ahead_x = pts.at(P::iris_r).x - mid_r;
    }
    if (i == 26) {  // 0.87 s: looking 20 degrees to the subject's left (image right)
      EXPECT_NEAR(f->truth.gaze.yaw_deg, 20.0, 1e-6);
      EXPECT_GT(pts.at(P::iris_r).x - mid_r, ahead_x + 2.5);
    }
  }
  const char* bad[] = {
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "gaze": {"yaw": 40}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "gaze": {"pitch": -30}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "gaze": {"roll": 1}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "gaze": 3}]})",
  };
  for (const char* text : bad) EXPECT_FALSE(parse_script(nlohmann::json::parse(text)).ok()) << text;
}

TEST(SyntheticCameraGLTest, ScriptsMoveTheTruthAndRunsAreRepeatable) {
  for (const char* script : {"talk", "expressions", "head-turn", "gaze", "mixed"}) {
    SyntheticCameraOptions o;
    o.script = script;
    o.seed = 4;
    o.noise_sigma = 3;
    o.cluttered_background = true;
    o.exposure_variation = 0.2;
    auto a = SyntheticCamera::create(o);
    auto b = SyntheticCamera::create(o);
    ASSERT_TRUE(a.ok() && b.ok()) << script;
    double moved = 0;
    SynthesisParams first;
    for (int i = 0; i < 20; ++i) {
      auto fa = (*a)->next();
      auto fb = (*b)->next();
      ASSERT_TRUE(fa.ok() && fb.ok());
      EXPECT_EQ(cv::norm(fa->bgr, fb->bgr, cv::NORM_INF), 0.0) << script << " frame " << i;  // same seed, same frame
      EXPECT_NEAR(fa->time_s, i / 30.0, 1e-12);
      EXPECT_TRUE(validate(fa->truth.params).ok());
      EXPECT_TRUE(validate(fa->truth.pose).ok());
      if (i == 0) first = fa->truth.params;
      moved =
          std::max(moved, rmse(first, fa->truth.params) +
                              rotation_angle_between(fa->truth.pose.head_to_camera.rotation,
                                                     HeadPose::from_euler_deg(0, 0, 0, {}).head_to_camera.rotation) +
                              deg_to_rad(std::abs(fa->truth.gaze.yaw_deg)));
    }
    EXPECT_GT(moved, 0.01) << script << " does not move";
  }
}

TEST(SyntheticCameraGLTest, BadOptionsAndScriptsAreRefused) {
  SyntheticCameraOptions o;
  o.script = "dance";
  EXPECT_EQ(SyntheticCamera::create(o).error().code, ErrorCode::not_found);
  o = {};
  o.fps = 0;
  EXPECT_FALSE(SyntheticCamera::create(o).ok());
  o = {};
  o.width = 0;
  EXPECT_FALSE(SyntheticCamera::create(o).ok());
  o = {};
  o.script = "/nonexistent/script.json";
  EXPECT_EQ(SyntheticCamera::create(o).error().code, ErrorCode::io_error);
  const char* bad[] = {
      R"({"format": "other", "version": 1, "keys": [{"t": 0}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": []})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 1}, {"t": 0.5}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "params": {"smirk": 1}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "params": {"jaw": 2}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "pose": {"yaw": 200}}]})",
      R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "pose": {"spin": 1}}]})",
  };
  for (const char* text : bad) EXPECT_FALSE(parse_script(nlohmann::json::parse(text)).ok()) << text;
}

}  // namespace
}  // namespace mbasic::encoder
