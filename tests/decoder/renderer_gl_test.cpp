// Needs an OpenGL context: headless EGL on Mesa (label gl).
#include "mbasic/decoder/renderer.hpp"

#include <cstdlib>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "default_head.hpp"
#include "mbasic/decoder/framing.hpp"
#include "mbasic/decoder/gl_context.hpp"

namespace mbasic::decoder {
namespace {

class RendererGLTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto c = create_headless_context();
    ASSERT_TRUE(c.ok()) << c.error().message;
    context_ = std::move(*c);
    auto r = HeadRenderer::create(testing::default_head(), camera());
    ASSERT_TRUE(r.ok()) << r.error().message;
    renderer_ = std::move(*r);
  }
  static void TearDownTestSuite() {
    renderer_.reset();
    context_.reset();
  }
  static PinholeCamera camera() { return PinholeCamera::create(400.0, 320, 240).value(); }
  static cv::Vec3b pixel(const cv::Mat& img, const Vec3& head_point, const HeadPose& pose) {
    const auto p = camera().project(pose.head_to_camera.apply(head_point));
    EXPECT_TRUE(p && camera().in_image(*p)) << "the test looks outside the image";
    if (!p || !camera().in_image(*p)) return cv::Vec3b(0, 0, 0);
    return img.at<cv::Vec3b>(static_cast<int>(std::lround(p->y)), static_cast<int>(std::lround(p->x)));
  }
  static inline std::unique_ptr<GlContext> context_;
  static inline std::unique_ptr<HeadRenderer> renderer_;
};

TEST_F(RendererGLTest, EveryModeDrawsAFaceNotABlankImage) {
  const HeadPose pose = HeadPose::from_euler_deg(10, 0, 0, Vec3(0, 20, 700));
  std::vector<glm::vec3> positions;
  testing::default_face().deform({}, positions);
  for (auto mode : {RenderMode::wireframe, RenderMode::flat, RenderMode::gouraud, RenderMode::phong}) {
    RenderOptions opt;
    opt.mode = mode;
    auto img = renderer_->render(positions, pose, opt);
    ASSERT_TRUE(img.ok()) << img.error().message;
    ASSERT_EQ(img->cols, 320);
    ASSERT_EQ(img->rows, 240);
    cv::Mat grey;
    cv::Mat diff;
    cv::absdiff(*img, cv::Scalar(38, 33, 31), diff);  // the background, BGR
    cv::Mat channels[3];
    cv::split(diff, channels);
    const double covered = cv::countNonZero(channels[0] + channels[1] + channels[2]) / double(320 * 240);
    EXPECT_GT(covered, mode == RenderMode::wireframe ? 0.03 : 0.08) << to_string(mode);
    EXPECT_LT(covered, 0.9) << to_string(mode);
  }
}

TEST_F(RendererGLTest, PaintedFeaturesAreWhereThePointsSay) {
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 20, 600));
  const auto& face = testing::default_face();
  std::vector<glm::vec3> positions;
  face.deform({}, positions);
  auto img = renderer_->render(positions, pose, {});
  ASSERT_TRUE(img.ok());
  const auto& eyes = testing::default_head().annotation.eyes;
  for (const auto& eye : eyes) {
    // The pupil: the front of the eyeball, dark.
    const cv::Vec3b pupil = pixel(*img, eye.centre + Vec3(0, 0, eye.radius_mm), pose);
    EXPECT_LT(pupil[0] + pupil[1] + pupil[2], 150)
        << "pupil " << int(pupil[0]) << "," << int(pupil[1]) << "," << int(pupil[2]);
  }
  // Skin on the forehead is warm and bright; lips redder than the cheek.
  const auto fp = face.neutral_feature_points();
  const cv::Vec3b forehead = pixel(*img, Vec3(0, 40, 20), pose);
  EXPECT_GT(forehead[2], forehead[0]);  // red above blue
  EXPECT_GT(forehead[2], 120);
  // The mouth: closed, the lip line is lip coloured; open (jaw 1), it shows the dark cavity.
  const Vec3 mouth_mid = 0.5 * (fp[index(FeaturePointId::lip_upper_r)] + fp[index(FeaturePointId::lip_lower_l)]);
  SynthesisParams open;
  open[Param::jaw] = 1.0;
  std::vector<glm::vec3> open_positions;
  face.deform(open, open_positions);
  auto open_img = renderer_->render(open_positions, pose, {});
  ASSERT_TRUE(open_img.ok());
  const Vec3 open_mid =
      0.5 * (fp[index(FeaturePointId::lip_upper_r)] + face.feature_points(open)[index(FeaturePointId::lip_lower_l)]);
  const cv::Vec3b closed_px = pixel(*img, mouth_mid, pose);
  const cv::Vec3b open_px = pixel(*open_img, open_mid, pose);
  EXPECT_LT(open_px[0] + open_px[1] + open_px[2], 150) << "open mouth should be dark";
  EXPECT_GT(closed_px[0] + closed_px[1] + closed_px[2], open_px[0] + open_px[1] + open_px[2] + 80);
}

// The paint's edges are at the feature points (per-fragment paint, not smeared per vertex):
// 1.5 mm inside a mouth corner or a brow end is painted, 1.5 mm beyond it is skin.
TEST_F(RendererGLTest, PaintedEdgesAreAtTheFeaturePoints) {
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 20, 450));
  const auto& face = testing::default_face();
  std::vector<glm::vec3> positions;
  face.deform({}, positions);
  RenderOptions opt;
  opt.mode = RenderMode::flat;
  auto img = renderer_->render(positions, pose, opt);
  ASSERT_TRUE(img.ok());
  const auto fp = face.neutral_feature_points();
  auto redness = [](cv::Vec3b c) { return int(c[2]) - int(c[1]); };  // lips: red well above green
  auto darkness = [](cv::Vec3b c) { return 765 - (c[0] + c[1] + c[2]); };
  auto at = [&](FeaturePointId id, Vec3 step) {
    const Vec3 p = fp[index(id)];
    return std::make_pair(pixel(*img, p - step, pose), pixel(*img, p + step, pose));  // inside, outside
  };
  for (auto [corner, outward] : {std::pair{FeaturePointId::mouth_r, -1.0}, std::pair{FeaturePointId::mouth_l, 1.0}}) {
    const auto [inside, outside] = at(corner, Vec3(1.5 * outward, 0, 0));
    EXPECT_GT(redness(inside), redness(outside) + 40) << feature_point_table()[index(corner)].name;
  }
  for (auto [end, outward] :
       {std::pair{FeaturePointId::brow_r_outer, -1.0}, std::pair{FeaturePointId::brow_l_outer, 1.0},
        std::pair{FeaturePointId::brow_r_inner, 1.0}, std::pair{FeaturePointId::brow_l_inner, -1.0}}) {
    const auto [inside, outside] = at(end, Vec3(1.5 * outward, 0, 0));
    EXPECT_GT(darkness(inside), darkness(outside) + 150) << feature_point_table()[index(end)].name;
  }
  // The upper lip's outline: just below lip_upper_r is lip, just above is skin.
  const auto [below, above] = at(FeaturePointId::lip_upper_r, Vec3(0, 1.5, 0));
  EXPECT_GT(redness(below), redness(above) + 40);
}

TEST_F(RendererGLTest, RendersAreDeterministic) {
  const HeadPose pose = HeadPose::from_euler_deg(-20, 5, 3, Vec3(0, 10, 650));
  std::vector<glm::vec3> positions;
  testing::default_face().deform(expression_params(Expression::smile), positions);
  auto a = renderer_->render(positions, pose, {});
  auto b = renderer_->render(positions, pose, {});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(cv::norm(*a, *b, cv::NORM_INF), 0.0);
}

TEST_F(RendererGLTest, TexturedFromAFrameReproducesThatFrameAndFollowsExpressions) {
  const auto& face = testing::default_face();
  // The "speaker's frame": a Gouraud render of the neutral head at a known pose.
  const HeadPose frame_pose = HeadPose::from_euler_deg(8, -4, 2, Vec3(0, 20, 600));
  std::vector<glm::vec3> neutral;
  face.deform({}, neutral);
  auto frame = renderer_->render(neutral, frame_pose, {});
  ASSERT_TRUE(frame.ok());
  const cv::Mat photo = frame->clone();
  ASSERT_TRUE(renderer_->set_texture(photo, camera(), frame_pose).ok());
  RenderOptions textured;
  textured.mode = RenderMode::textured;
  auto again = renderer_->render(neutral, frame_pose, textured);
  ASSERT_TRUE(again.ok()) << again.error().message;
  // The face region matches the frame it came from (the soft shading on top aside).
  const auto fp = face.neutral_feature_points();
  const auto a = *camera().project(frame_pose.head_to_camera.apply(fp[index(FeaturePointId::brow_r_outer)]));
  const auto b = *camera().project(frame_pose.head_to_camera.apply(fp[index(FeaturePointId::chin)]));
  const cv::Rect box(cv::Point(static_cast<int>(a.x), static_cast<int>(a.y)),
                     cv::Point(static_cast<int>(b.x + (b.x - a.x)), static_cast<int>(b.y)));
  cv::Mat diff;
  cv::absdiff((*again)(box), photo(box), diff);
  const cv::Scalar mean = cv::mean(diff);
  EXPECT_LT((mean[0] + mean[1] + mean[2]) / 3, 25.0) << "mean difference in the face box";
  // Another expression and pose: still a face, and different from the frame.
  std::vector<glm::vec3> laugh;
  face.deform(expression_params(Expression::laugh), laugh);
  auto other = renderer_->render(laugh, HeadPose::from_euler_deg(-15, 0, 0, Vec3(0, 20, 600)), textured);
  ASSERT_TRUE(other.ok());
  EXPECT_GT(cv::norm(*other, photo, cv::NORM_L1), 1e5);
  // A frame of the wrong size, or one that sees nothing, is refused.
  EXPECT_FALSE(renderer_->set_texture(cv::Mat(10, 10, CV_8UC3), camera(), frame_pose).ok());
  EXPECT_FALSE(renderer_->set_texture(photo, camera(), HeadPose::from_euler_deg(0, 0, 0, Vec3(5000, 0, 600))).ok());
}

// The speaker's own eyes, skin tone and no background: a frame with green irises painted
// over the eyes, a green-tinted face and a blue background. Textured, the eyes are the
// frame's, the skin the frame never saw (the back of the head) takes the frame's tone, and
// the head's silhouette picks up none of the blue.
TEST_F(RendererGLTest, TexturedTakesTheSpeakersEyesAndSkinToneAndNotTheBackground) {
  const auto& face = testing::default_face();
  const HeadModel& head = testing::default_head();
  const HeadPose frame_pose = HeadPose::from_euler_deg(5, -4, 0, Vec3(0, 20, 600));
  std::vector<glm::vec3> neutral;
  face.deform({}, neutral);
  RenderOptions over_blue;
  over_blue.background = {0.0f, 0.0f, 1.0f};
  auto frame = renderer_->render(neutral, frame_pose, over_blue);
  ASSERT_TRUE(frame.ok());
  cv::Mat photo = frame->clone();
  const cv::Vec3b blue(255, 0, 0);
  for (int y = 0; y < photo.rows; ++y)
    for (int x = 0; x < photo.cols; ++x) {
      cv::Vec3b& p = photo.at<cv::Vec3b>(y, x);
      if (p != blue)
        p[0] = static_cast<std::uint8_t>(p[0] / 2), p[2] = static_cast<std::uint8_t>(p[2] / 2);  // green-tinted skin
    }
  std::vector<cv::Point> iris;
  for (const auto& e : head.annotation.eyes) {
    const auto c = *camera().project(frame_pose.head_to_camera.apply(e.centre + Vec3(0, 0, e.radius_mm)));
    iris.emplace_back(static_cast<int>(std::lround(c.x)), static_cast<int>(std::lround(c.y)));
    cv::circle(photo, iris.back(), 3, cv::Scalar(0, 255, 0), cv::FILLED);
  }
  ASSERT_TRUE(renderer_->set_texture(photo, camera(), frame_pose).ok());
  RenderOptions textured;
  textured.mode = RenderMode::textured;
  auto front = renderer_->render(neutral, frame_pose, textured);
  ASSERT_TRUE(front.ok());
  for (const auto& c : iris) {
    const cv::Vec3b p = front->at<cv::Vec3b>(c);
    EXPECT_GT(p[1], 120) << "the eye at " << c << " is not the frame's green iris";
    EXPECT_LT(p[2], 80) << "the eye at " << c;
  }
  // Turned away: the back of the head, unseen, in the frame's (green) tone.
  const HeadPose away = HeadPose::from_euler_deg(100, 0, 0, Vec3(0, 20, 600));
  auto back = renderer_->render(neutral, away, textured);
  ASSERT_TRUE(back.ok());
  const auto centre = *camera().project(away.head_to_camera.apply(Vec3(0, 20, -60)));
  const cv::Vec3b b = back->at<cv::Vec3b>(static_cast<int>(centre.y), static_cast<int>(centre.x));
  EXPECT_GT(b[1], b[2]) << "the unseen skin is not the speaker's tone: " << b;
  // Turned a little, as a talking head is: no blue on the head.
  for (double yaw : {-35.0, 35.0}) {
    const HeadPose turned = HeadPose::from_euler_deg(yaw, 0, 0, Vec3(0, 20, 600));
    auto img = renderer_->render(neutral, turned, textured);
    ASSERT_TRUE(img.ok());
    int head_pixels = 0, blue_pixels = 0;
    for (int y = 0; y < img->rows; ++y)
      for (int x = 0; x < img->cols; ++x) {
        const cv::Vec3b p = img->at<cv::Vec3b>(y, x);
        if (p == cv::Vec3b(38, 33, 31)) continue;  // the default background
        ++head_pixels;
        if (p[0] > 120 && p[0] > p[1] + 60 && p[0] > p[2] + 60) ++blue_pixels;
      }
    EXPECT_LT(blue_pixels, head_pixels / 500 + 1) << "yaw " << yaw << ": " << blue_pixels << " blue of " << head_pixels;
  }
}

// Reference renders committed in tests/data/reference/, compared within a tolerance (llvmpipe
// renders are byte-identical from run to run; the tolerance absorbs other Mesa versions).
// MBASIC_UPDATE_REFERENCES=1 rewrites them and fails the run (a rewrite is not a pass); look
// at them before committing.
// One reference image: rewritten under MBASIC_UPDATE_REFERENCES (and a failure), else compared.
void expect_matches_reference(const cv::Mat& img, const std::string& name) {
  const std::string path = std::string(MBASIC_TEST_DATA) + "/reference/" + name + ".png";
  if (std::getenv("MBASIC_UPDATE_REFERENCES") != nullptr) {
    ASSERT_TRUE(cv::imwrite(path, img)) << path;
    ADD_FAILURE() << "rewrote " << path << " (MBASIC_UPDATE_REFERENCES): compared nothing";
    return;
  }
  const cv::Mat ref = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_FALSE(ref.empty()) << "missing reference " << path;
  ASSERT_EQ(ref.size(), img.size());
  cv::Mat diff, grey;
  cv::absdiff(ref, img, diff);
  cv::cvtColor(diff, grey, cv::COLOR_BGR2GRAY);
  const double mean = cv::mean(grey)[0];
  const double far_off = cv::countNonZero(grey > 40) / double(grey.total());
  EXPECT_LT(mean, 2.0) << name;
  EXPECT_LT(far_off, 0.01) << name;
}

TEST(RendererReferenceGLTest, ModesAndExpressionsMatchTheCommittedImages) {
  auto context = create_headless_context();
  ASSERT_TRUE(context.ok()) << context.error().message;
  const auto cam = PinholeCamera::create(250.0, 200, 150).value();
  auto renderer = HeadRenderer::create(testing::default_head(), cam);
  ASSERT_TRUE(renderer.ok());
  const HeadPose pose = HeadPose::from_euler_deg(15, -5, 0, Vec3(0, 25, 600));
  struct Case {
    const char* name;
    RenderMode mode;
    Expression e;
    bool muscles;
  };
  const Case cases[] = {{"wireframe_neutral", RenderMode::wireframe, Expression::neutral, false},
                        {"flat_smile", RenderMode::flat, Expression::smile, false},
                        {"gouraud_laugh", RenderMode::gouraud, Expression::laugh, false},
                        {"gouraud_sad_muscles", RenderMode::gouraud, Expression::sad, true},
                        {"gouraud_surprise", RenderMode::gouraud, Expression::surprise, false}};
  for (const auto& c : cases) {
    std::vector<glm::vec3> positions;
    testing::default_face().deform(expression_params(c.e), positions);
    RenderOptions opt;
    opt.mode = c.mode;
    opt.muscles = c.muscles;
    auto img = (*renderer)->render(positions, pose, opt);
    ASSERT_TRUE(img.ok());
    expect_matches_reference(*img, c.name);
  }
}

// The default head, framed as the decoder shows it: each mode, a blink (the lids closed), an
// open mouth (teeth and tongue), a turned head.
TEST(RendererReferenceGLTest, TheDefaultHeadFramedMatchesTheCommittedImages) {
  auto context = create_headless_context();
  ASSERT_TRUE(context.ok()) << context.error().message;
  auto head = load_default_head_model();
  ASSERT_TRUE(head.ok()) << head.error().message;
  const FaceModel face(*head);
  const auto cam = PinholeCamera::create(320.0, 240, 180).value();
  auto renderer = HeadRenderer::create(*head, cam);
  ASSERT_TRUE(renderer.ok());
  FramingCamera framing(*head, cam);
  SynthesisParams blink;
  blink[Param::lid_r] = 1;
  blink[Param::lid_l] = 1;
  struct Case {
    const char* name;
    RenderMode mode;
    SynthesisParams params;
    double yaw;
  };
  const Case cases[] = {
      {"makehuman_wireframe_neutral", RenderMode::wireframe, {}, 10},
      {"makehuman_flat_smile", RenderMode::flat, expression_params(Expression::smile), 10},
      {"makehuman_gouraud_neutral", RenderMode::gouraud, {}, 0},
      {"makehuman_gouraud_blink", RenderMode::gouraud, blink, 0},
      {"makehuman_gouraud_laugh_teeth", RenderMode::gouraud, expression_params(Expression::laugh), 0},
      {"makehuman_gouraud_turned_surprise", RenderMode::gouraud, expression_params(Expression::surprise), 40},
      {"makehuman_phong_smile", RenderMode::phong, expression_params(Expression::smile), 10},
      {"makehuman_phong_laugh_teeth", RenderMode::phong, expression_params(Expression::laugh), 0}};
  for (const auto& c : cases) {
    std::vector<glm::vec3> positions;
    face.deform(c.params, positions);
    const HeadPose pose = framing.frame(HeadPose::from_euler_deg(c.yaw, -5, 0, Vec3(0, 20, 600)), -1);
    auto img = (*renderer)->render(positions, pose, {c.mode, false, false});
    ASSERT_TRUE(img.ok());
    expect_matches_reference(*img, c.name);
  }
}

// The open mouth shows its inside (lining, teeth, tongue, all shaded as in shadow), never the
// skin tone: MakeHuman's mouth reaches 100 mm behind the lips, and skin-coloured walls at the
// corners were what a laugh showed before its inside was marked throughout.
TEST(RendererMouthGLTest, ALaughsOpenMouthShowsNoSkinInside) {
  auto context = create_headless_context();
  ASSERT_TRUE(context.ok()) << context.error().message;
  auto head = load_default_head_model();
  ASSERT_TRUE(head.ok()) << head.error().message;
  const FaceModel face(*head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  auto renderer = HeadRenderer::create(*head, cam);
  ASSERT_TRUE(renderer.ok());
  std::vector<glm::vec3> positions;
  face.deform(expression_params(Expression::laugh), positions);
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, -75, 180));  // the mouth fills the middle
  const auto points = head->feature_positions(positions);
  const auto at = [&](FeaturePointId id) { return *cam.project(pose.head_to_camera.apply(points[index(id)])); };
  const double x0 = at(FeaturePointId::mouth_r).x, x1 = at(FeaturePointId::mouth_l).x;
  const double y0 = std::max(at(FeaturePointId::lip_upper_r).y, at(FeaturePointId::lip_upper_l).y);
  const double y1 = std::min(at(FeaturePointId::lip_lower_r).y, at(FeaturePointId::lip_lower_l).y);
  ASSERT_GT(x1 - x0, 100);
  ASSERT_GT(y1 - y0, 40) << "the laugh opens the mouth";
  // The opening: the lips part over the middle 0.8 of the corners' span (the commissures stay
  // joined), tapering toward its ends, so the span less a fifth each side; the lips' inner
  // edges less a fifth of the gap (the lips' own red is not the inside).
  const cv::Rect box(cv::Point(int(x0 + 0.2 * (x1 - x0)), int(y0 + 0.2 * (y1 - y0))),
                     cv::Point(int(x1 - 0.2 * (x1 - x0)), int(y1 - 0.2 * (y1 - y0))));
  for (auto mode : {RenderMode::gouraud, RenderMode::phong}) {
    auto img = (*renderer)->render(positions, pose, {mode, false, false});
    ASSERT_TRUE(img.ok());
    int skin_like = 0;
    for (int y = box.y; y < box.y + box.height; ++y)
      for (int x = box.x; x < box.x + box.width; ++x) {
        const cv::Vec3b p = img->at<cv::Vec3b>(y, x);
        const double r = p[2], g = p[1], b = p[0];
        // The skin tone's hue at any light: red over green by 12-32%, green over blue by 10-30%.
        if (r > 50 && r > g && g > b && (r - g) / r > 0.12 && (r - g) / r < 0.32 && (g - b) / g > 0.10 &&
            (g - b) / g < 0.30)
          ++skin_like;
      }
    EXPECT_LT(skin_like, box.area() / 50)
        << to_string(mode) << ": " << skin_like << " skin-toned pixels of " << box.area();
  }
}

// Multisampling smooths the silhouette and changes nothing inside it: against the same frame
// without, pixels differ only where a polygon edge crosses them, and there take colours in
// between; sample counts the GL cannot give, or nonsense, are refused.
TEST(RendererMultisampleGLTest, EdgesTakeMixedColoursTheInsideStays) {
  auto context = create_headless_context();
  ASSERT_TRUE(context.ok()) << context.error().message;
  const auto cam = PinholeCamera::create(400.0, 320, 240).value();
  EXPECT_EQ(HeadRenderer::create(testing::default_head(), cam, 1).error().code, ErrorCode::invalid_argument);
  EXPECT_EQ(HeadRenderer::create(testing::default_head(), cam, -2).error().code, ErrorCode::invalid_argument);
  EXPECT_EQ(HeadRenderer::create(testing::default_head(), cam, HeadRenderer::kMaxSamples + 1).error().code,
            ErrorCode::invalid_argument);
  auto plain = HeadRenderer::create(testing::default_head(), cam);
  auto msaa = HeadRenderer::create(testing::default_head(), cam, 4);
  ASSERT_TRUE(plain.ok() && msaa.ok()) << (msaa.ok() ? "" : msaa.error().message);
  std::vector<glm::vec3> positions;
  testing::default_face().deform({}, positions);
  const HeadPose pose = HeadPose::from_euler_deg(10, 0, 0, Vec3(0, 20, 700));
  for (auto mode : {RenderMode::gouraud, RenderMode::phong}) {
    auto a = (*plain)->render(positions, pose, {mode, false, false});
    auto b = (*msaa)->render(positions, pose, {mode, false, false});
    ASSERT_TRUE(a.ok() && b.ok());
    // The head's silhouette in the plain frame: head pixels next to background ones.
    cv::Mat grey_a, head, edge;
    cv::cvtColor(*a, grey_a, cv::COLOR_BGR2GRAY);
    cv::absdiff(*a, cv::Scalar(38, 33, 31), head);
    cv::cvtColor(head, head, cv::COLOR_BGR2GRAY);
    head = head > 0;
    cv::Mat grown, shrunk;
    cv::dilate(head, grown, cv::Mat());
    cv::erode(head, shrunk, cv::Mat());
    edge = grown - shrunk;
    cv::Mat diff;
    cv::absdiff(*a, *b, diff);
    cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
    const int changed = cv::countNonZero(diff > 8);
    const int changed_on_edge = cv::countNonZero((diff > 8) & edge);
    EXPECT_GT(changed_on_edge, cv::countNonZero(edge) / 4) << to_string(mode) << ": the silhouette is not smoothed";
    // Inside, only the edges between the painted regions and the mesh's own creases change.
    EXPECT_LT(changed - changed_on_edge, cv::countNonZero(shrunk) / 20) << to_string(mode);
  }
}

// A session's renderer is made before its camera is known (the decoder's warm-up): a camera
// of the same size takes its intrinsics (a principal point 20 px to the right moves the head
// 20 px right), another size is refused; textured mode cannot warm up without a texture.
TEST(RendererCameraGLTest, SameSizeCameraTakesItsIntrinsicsOtherSizesAreRefused) {
  auto context = create_headless_context();
  ASSERT_TRUE(context.ok()) << context.error().message;
  auto renderer = HeadRenderer::create(testing::default_head(), PinholeCamera::create(400.0, 320, 240).value());
  ASSERT_TRUE(renderer.ok());
  EXPECT_EQ((*renderer)->warm_up(RenderMode::textured).error().code, ErrorCode::invalid_argument);
  EXPECT_TRUE((*renderer)->warm_up(RenderMode::gouraud).ok());
  std::vector<glm::vec3> positions;
  testing::default_face().deform({}, positions);
  const HeadPose pose = HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 20, 600));
  auto head_centre_x = [&] {
    auto img = (*renderer)->render(positions, pose, {});
    EXPECT_TRUE(img.ok());
    if (!img) return 0.0;
    cv::Mat diff, mask;
    cv::absdiff(*img, cv::Scalar(31, 33, 38), diff);  // the default background
    cv::cvtColor(diff, mask, cv::COLOR_BGR2GRAY);
    const cv::Moments m = cv::moments(mask > 20, true);
    EXPECT_GT(m.m00, 1000.0);
    return m.m00 > 0 ? m.m10 / m.m00 : 0.0;
  };
  const double before = head_centre_x();
  ASSERT_TRUE((*renderer)->set_camera(PinholeCamera::create(400.0, 400.0, 180.0, 120.0, 320, 240).value()).ok());
  EXPECT_NEAR(head_centre_x() - before, 20.0, 1.0);
  EXPECT_EQ((*renderer)->set_camera(PinholeCamera::create(400.0, 640, 480).value()).error().code,
            ErrorCode::invalid_argument);
}

TEST_F(RendererGLTest, BadInputIsRefused) {
  std::vector<glm::vec3> too_few(10);
  EXPECT_EQ(renderer_->render(too_few, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600)), {}).error().code,
            ErrorCode::invalid_argument);
  std::vector<glm::vec3> positions;
  testing::default_face().deform({}, positions);
  EXPECT_FALSE(renderer_->render(positions, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, -600)), {}).ok());
  EXPECT_FALSE(render_mode_from_name("cartoon").ok());
}

}  // namespace
}  // namespace mbasic::decoder
