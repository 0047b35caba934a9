// The learned tracker: BlazeFace's anchors, decoding and suppression, the crops, the 22-point
// mapping (pure), and the extractor itself on real photographs against dlib's points, a face
// that leaves and comes back, the bad model files and the converter.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <tuple>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/mesh.hpp"
#include "real_faces.hpp"

namespace mbasic::encoder {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("mbasic-mesh-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

TEST(BlazeFaceAnchors, FollowMediaPipesScheme) {
  const auto a = blazeface_front_anchors();
  ASSERT_EQ(a.size(), 896u);
  // 16 x 16 cells, 2 each, then 8 x 8 cells, 6 each.
  EXPECT_FLOAT_EQ(a[0].x, 0.5f / 16);
  EXPECT_FLOAT_EQ(a[1].x, 0.5f / 16);
  EXPECT_FLOAT_EQ(a[2].x, 1.5f / 16);
  EXPECT_FLOAT_EQ(a[32].y, 1.5f / 16);
  EXPECT_FLOAT_EQ(a[511].x, 15.5f / 16);
  EXPECT_FLOAT_EQ(a[512].x, 0.5f / 8);
  EXPECT_FLOAT_EQ(a[517].x, 0.5f / 8);
  EXPECT_FLOAT_EQ(a[518].x, 1.5f / 8);
  EXPECT_FLOAT_EQ(a[895].x, 7.5f / 8);
  EXPECT_FLOAT_EQ(a[895].y, 7.5f / 8);
}

TEST(BlazeFaceDecoding, BoxesAndKeyPointsAroundTheAnchor) {
  const std::vector<Anchor> anchors{{0.25f, 0.5f}, {0.75f, 0.5f}};
  std::vector<float> scores{3.0f, -3.0f};  // sigmoid 0.95 and 0.05
  std::vector<float> boxes(32, 0.0f);
  boxes[0] = 12.8f;   // x: +0.1 of the 128 input
  boxes[1] = -6.4f;   // y: -0.05
  boxes[2] = 32.0f;   // w: 0.25
  boxes[3] = 64.0f;   // h: 0.5
  boxes[4] = -12.8f;  // right eye x: -0.1
  boxes[15] = 6.4f;   // last key point's y: +0.05
  const auto d = decode_blazeface(scores, boxes, anchors, 128, 0.5f);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_NEAR(d[0].score, 1 / (1 + std::exp(-3.0f)), 1e-6);
  EXPECT_NEAR(d[0].box.x + d[0].box.width / 2, 0.35f, 1e-6);
  EXPECT_NEAR(d[0].box.y + d[0].box.height / 2, 0.45f, 1e-6);
  EXPECT_NEAR(d[0].box.width, 0.25f, 1e-6);
  EXPECT_NEAR(d[0].box.height, 0.5f, 1e-6);
  EXPECT_NEAR(d[0].keypoints[0].x, 0.15f, 1e-6);
  EXPECT_NEAR(d[0].keypoints[5].y, 0.55f, 1e-6);
  // Wrong sizes, and a box without area, give nothing.
  EXPECT_TRUE(decode_blazeface(std::vector<float>{3.0f}, boxes, anchors, 128, 0.5f).empty());
  boxes[2] = 0;
  EXPECT_TRUE(decode_blazeface(scores, boxes, anchors, 128, 0.5f).empty());
}

TEST(BlazeFaceSuppression, MergesOverlapsByScoreAndKeepsTheRest) {
  FaceDetection a, b, c;
  a.box = {0, 0, 10, 10}, a.score = 0.9f;
  b.box = {1, 0, 10, 10}, b.score = 0.6f;  // overlaps a (IoU 0.82)
  c.box = {50, 50, 10, 10}, c.score = 0.7f;
  a.keypoints[0] = {0, 0}, b.keypoints[0] = {3, 0};
  EXPECT_NEAR(box_iou(a.box, b.box), 90.0f / 110.0f, 1e-6);
  EXPECT_EQ(box_iou(a.box, c.box), 0.0f);
  const auto out = weighted_nms({b, c, a}, 0.3f);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FLOAT_EQ(out[0].score, 0.9f);
  EXPECT_NEAR(out[0].box.x, 0.6f / 1.5f, 1e-5);           // (0.9 * 0 + 0.6 * 1) / 1.5
  EXPECT_NEAR(out[0].keypoints[0].x, 1.8f / 1.5f, 1e-5);  // (0.6 * 3) / 1.5
  EXPECT_FLOAT_EQ(out[1].box.x, 50.0f);
}

cv::Point2d apply(const cv::Matx23d& m, cv::Point2d p) {
  return {m(0, 0) * p.x + m(0, 1) * p.y + m(0, 2), m(1, 0) * p.x + m(1, 1) * p.y + m(1, 2)};
}

TEST(MeshCrop, LevelsATiltedEyeLineAndMapsBack) {
  // Eyes 100 px apart on a line tilted by 30 degrees (clockwise on screen: y grows).
  const double t = 30.0 * CV_PI / 180;
  const cv::Point2f right(300, 200),
      left(static_cast<float>(300 + 100 * std::cos(t)), static_cast<float>(200 + 100 * std::sin(t)));
  Crop c;
  c.centre = (right + left) * 0.5f;
  c.size = 300;
  c.angle = eye_line_angle(right, left);
  EXPECT_NEAR(c.angle, t, 1e-5);
  const auto to = crop_from_frame(c, 192), back = frame_from_crop(c, 192);
  const auto r = apply(to, right), l = apply(to, left);
  EXPECT_NEAR(r.y, l.y, 1e-4);  // level in the crop
  EXPECT_NEAR(l.x - r.x, 100.0 * 192 / 300, 1e-4);
  EXPECT_NEAR((r.x + l.x) / 2, 96.0, 1e-4);  // centred
  for (const cv::Point2d p : {cv::Point2d(0, 0), cv::Point2d(191, 17), cv::Point2d(96, 96)}) {
    const auto q = apply(to, apply(back, p));
    EXPECT_NEAR(q.x, p.x, 1e-5);  // float angle
    EXPECT_NEAR(q.y, p.y, 1e-5);
  }
}

TEST(MeshCrop, FromAMeshTakesItsRollAndExtent) {
  // A flat 'mesh': every vertex on a 40 x 60 box, turned by -20 degrees about (320, 240).
  std::vector<cv::Point3f> mesh(kMeshPointCount);
  const double t = -20.0 * CV_PI / 180;
  for (int i = 0; i < kMeshPointCount; ++i) {
    const double u = (i % 2 ? 20.0 : -20.0) * (i % 3 ? 1.0 : 0.5), v = (i % 5 - 2) * 15.0;
    mesh[static_cast<std::size_t>(i)] = {static_cast<float>(320 + u * std::cos(t) - v * std::sin(t)),
                                         static_cast<float>(240 + u * std::sin(t) + v * std::cos(t)), 0};
  }
  // The eye corners: right at u = -20, left at u = +20 (v = 0).
  mesh[33] = {static_cast<float>(320 - 20 * std::cos(t)), static_cast<float>(240 - 20 * std::sin(t)), 0};
  mesh[263] = {static_cast<float>(320 + 20 * std::cos(t)), static_cast<float>(240 + 20 * std::sin(t)), 0};
  const Crop c = crop_from_mesh(mesh, 1.5f);
  EXPECT_NEAR(c.angle, t, 1e-4);
  EXPECT_NEAR(c.centre.x, 320, 1e-2);
  EXPECT_NEAR(c.centre.y, 240, 1e-2);
  EXPECT_NEAR(c.size, 60 * 1.5, 1e-2);  // the longer side (v spans -30..30)
  EXPECT_EQ(crop_from_mesh(std::vector<cv::Point3f>(10), 1.5f).size, 0.0f);
}

TEST(MeshMapping, TheTableOfTheConventions) {
  std::vector<cv::Point3f> mesh(kMeshPointCount);
  for (int i = 0; i < kMeshPointCount; ++i)
    mesh[static_cast<std::size_t>(i)] = {static_cast<float>(i), static_cast<float>(2 * i), 0};
  const auto p = points_from_mesh468(mesh, 0.75f);
  EXPECT_EQ(p.valid_count(), kShapePointCount);  // the 23 and the lip contour (the irises: the eye model)
  EXPECT_EQ(p.at(FeaturePointId::chin), Vec2(152, 304));
  EXPECT_EQ(p.at(FeaturePointId::brow_r_outer), Vec2(101, 202));  // mean of 46 and 156
  EXPECT_EQ(p.at(FeaturePointId::eye_l_inner), Vec2(382, 764));
  EXPECT_EQ(p.at(FeaturePointId::mouth_r), Vec2(61, 122));
  EXPECT_FLOAT_EQ(p.confidence[index(FeaturePointId::nostril_l)], 0.75f);
  EXPECT_EQ(points_from_mesh468(std::vector<cv::Point3f>(3), 1.0f).valid_count(), 0u);
}

// Profile 1's places from the mesh's outer lip contour: at (k - 0.5) / 8 of the way across
// from the right corner (61) to the left (291), on the contour between its vertices.
TEST(MeshMapping, TheLipContourSamplesTheOuterLipsAcrossFromCornerToCorner) {
  std::vector<cv::Point3f> mesh(kMeshPointCount, cv::Point3f(150, 200, 0));
  const int upper[] = {61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291};
  const int lower[] = {61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291};
  const auto lip = [](double t, double sign) { return 200.0 + sign * 20.0 * std::sin(3.14159265358979 * t); };
  for (int i = 0; i <= 10; ++i) {
    const double t = i / 10.0;
    mesh[static_cast<std::size_t>(upper[i])] = {static_cast<float>(100 + 100 * t), static_cast<float>(lip(t, -1)), 0};
    mesh[static_cast<std::size_t>(lower[i])] = {static_cast<float>(100 + 100 * t), static_cast<float>(lip(t, +1)), 0};
  }
  const auto p = points_from_mesh468(mesh, 0.5f);
  ASSERT_TRUE(p.lip_contour_complete());
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const double t = (k % kLipContourPerLip + 0.5) / kLipContourPerLip;
    const Vec2 q = p.at(lip_contour_id(k));
    EXPECT_NEAR(q.x, 100 + 100 * t, 1e-3) << k;
    EXPECT_NEAR(q.y, lip(t, k < kLipContourPerLip ? -1 : 1), 0.8) << k;  // the chord under the sine
    EXPECT_FLOAT_EQ(p.confidence[index(lip_contour_id(k))], 0.5f);
  }
  // Corners together (lips not seen): no contour, the 23 still there.
  mesh[291] = mesh[61];
  const auto q = points_from_mesh468(mesh, 0.5f);
  EXPECT_EQ(q.valid_count(), kFeaturePointCount);
  EXPECT_FALSE(q.valid(lip_contour_id(0)));
}

TEST(ResolveExtractor, AutoIsTheMeshOnRealSourcesAndPfpeOnTheSyntheticCamera) {
  EXPECT_EQ(resolve_extractor("auto", "v4l2:/dev/video0"), "mesh");
  EXPECT_EQ(resolve_extractor("auto", "file:talk.mp4"), "mesh");
  EXPECT_EQ(resolve_extractor("auto", "gst:videotestsrc ! appsink"), "mesh");
  EXPECT_EQ(resolve_extractor("auto", "images:dir"), "mesh");
  EXPECT_EQ(resolve_extractor("auto", "synthetic:talk"), "pfpe");
  EXPECT_EQ(resolve_extractor("dlib", "v4l2:/dev/video0"), "dlib");
}

// A backend that answers one point at a fixed place of whatever frame it is given.
class FixedPoint final : public FeatureExtractor {
 public:
  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override {
    seen = bgr.size();
    FaceAnalysis a;
    a.points.set(FeaturePointId::chin, {10, 20});
    a.face_box = {4, 6, 100, 50};
    return a;
  }
  void reset() override {}
  std::string_view name() const noexcept override { return "fixed"; }
  cv::Size seen;
};

TEST(ResizingExtractor, ShrinksLargeFramesAndMapsThePointsBack) {
  auto inner = std::make_unique<FixedPoint>();
  auto* raw = inner.get();
  ResizingExtractor r(std::move(inner), 640);
  auto big = r.analyze(cv::Mat(720, 1280, CV_8UC3, cv::Scalar(1, 2, 3)));
  ASSERT_TRUE(big);
  EXPECT_EQ(raw->seen, cv::Size(640, 360));
  EXPECT_EQ(big->points.at(FeaturePointId::chin), Vec2(20.5, 40.5));  // pixel centres, 2x
  EXPECT_EQ(big->face_box, cv::Rect(8, 12, 200, 100));
  auto huge = r.analyze(cv::Mat(1080, 1920, CV_8UC3, cv::Scalar(1, 2, 3)));
  ASSERT_TRUE(huge);
  EXPECT_EQ(raw->seen, cv::Size(640, 360));
  EXPECT_EQ(huge->points.at(FeaturePointId::chin), Vec2(31, 61));  // 3x
  auto small = r.analyze(cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3)));
  ASSERT_TRUE(small);
  EXPECT_EQ(raw->seen, cv::Size(640, 480));
  EXPECT_EQ(small->points.at(FeaturePointId::chin), Vec2(10, 20));  // untouched
  EXPECT_FALSE(r.analyze(cv::Mat(480, 640, CV_8UC1)));
}

TEST(Shrink, HalvesThenInterpolates) {
  cv::Mat in(1080, 1920, CV_8UC3, cv::Scalar(10, 20, 30)), out, scratch;
  shrink(in, out, scratch, {640, 360});
  EXPECT_EQ(out.size(), cv::Size(640, 360));
  EXPECT_EQ(out.at<cv::Vec3b>(100, 100), cv::Vec3b(10, 20, 30));
  shrink(in, out, scratch, {960, 540});
  EXPECT_EQ(out.size(), cv::Size(960, 540));
}

TEST(EyeCrop, CentresTheEyeAndMirrorsTheRightOne) {
  const cv::Point2f a(100, 200), b(140, 200);
  for (bool mirror : {false, true}) {
    const cv::Matx23d m = eye_crop(a, b, mirror);
    auto apply = [&](cv::Point2f p) {
      return cv::Point2d(m(0, 0) * p.x + m(0, 1) * p.y + m(0, 2), m(1, 0) * p.x + m(1, 1) * p.y + m(1, 2));
    };
    const cv::Point2d c = apply((a + b) * 0.5f), pa = apply(a), pb = apply(b);
    EXPECT_NEAR(c.x, kEyeInput / 2.0, 1e-9);
    EXPECT_NEAR(c.y, kEyeInput / 2.0, 1e-9);
    EXPECT_NEAR(std::abs(pb.x - pa.x), kEyeInput / kEyeCropScale, 1e-4);  // the corners 1/2.3 of the side apart
    EXPECT_EQ(pa.x < pb.x, !mirror);
  }
}

// A contour in the model's order (0-8 the lower lid corner to corner, 9-15 the upper back
// toward 8), an eye 30 px wide, 10 px open, tilted 10 degrees.
std::array<cv::Point2f, kEyeContourPoints> eye_contour(cv::Point2f a, cv::Point2f b, float open) {
  std::array<cv::Point2f, kEyeContourPoints> c{};
  const cv::Point2f u = (b - a) / static_cast<float>(cv::norm(b - a)), v(-u.y, u.x);
  const float len = static_cast<float>(cv::norm(b - a));
  for (int k = 0; k <= 8; ++k) {
    const float s = len * k / 8.0f, t = open / 2 * std::sin(3.14159265f * k / 8.0f);
    c[static_cast<std::size_t>(k)] = a + u * s + v * t;
  }
  for (int k = 9; k <= 15; ++k) {
    const float f = (k - 8) / 8.0f, s = len * f, t = -open / 2 * std::sin(3.14159265f * f);
    c[static_cast<std::size_t>(k)] = a + u * s + v * t;
  }
  return c;
}

TEST(EyeLids, MidwayBetweenTheCornersOnEachLid) {
  const float angle = 10 * 3.14159265f / 180;
  const cv::Point2f a(50, 80), b = a + cv::Point2f(std::cos(angle), std::sin(angle)) * 30.0f;
  const auto contour = eye_contour(a, b, 10);
  const auto lids = lids_from_contour(contour, a, b);
  ASSERT_TRUE(lids);
  const cv::Point2f mid = (a + b) * 0.5f, v(-std::sin(angle), std::cos(angle));
  EXPECT_LT(cv::norm(lids->first - (mid - v * 5.0f)), 0.3) << lids->first;    // the upper lid
  EXPECT_LT(cv::norm(lids->second - (mid + v * 5.0f)), 0.3) << lids->second;  // the lower
  // Corners given the other way round: the same lids.
  const auto swapped = lids_from_contour(contour, b, a);
  ASSERT_TRUE(swapped);
  EXPECT_LT(cv::norm(swapped->first - lids->first), 1e-3);
  // A shut eye: both lids on the line between the corners.
  const auto shut = lids_from_contour(eye_contour(a, b, 0), a, b);
  ASSERT_TRUE(shut);
  EXPECT_LT(cv::norm(shut->first - shut->second), 1e-3);
  // No contour across the middle, a wrong count, coincident corners: none.
  auto squeezed = contour;
  for (auto& p : squeezed) p = a + (p - a) * 0.3f;  // all on the first third
  EXPECT_FALSE(lids_from_contour(squeezed, a, b));
  EXPECT_FALSE(lids_from_contour(std::span(contour).first(10), a, b));
  EXPECT_FALSE(lids_from_contour(contour, a, a));
}

// The opening carried to a frame the eye model did not see: offsets across the corners' line
// over their distance, so the lids move, turn and scale with the corners.
TEST(EyeLids, OffsetsCarryTheOpeningWithTheCorners) {
  const cv::Point2f a(50, 80), b(80, 84), upper(64, 74), lower(66, 86);
  const LidOffsets o = lid_offsets(upper, lower, a, b);
  EXPECT_LT(o.upper, 0.0f);  // image y down: the upper lid on the negative side
  EXPECT_GT(o.lower, 0.0f);
  const auto [u, l] = lids_at(o, a, b);
  // Back at the corners' midpoint, at the same distance across the line.
  const cv::Point2f d = (b - a) / static_cast<float>(cv::norm(b - a)), across(-d.y, d.x), mid = (a + b) * 0.5f;
  EXPECT_NEAR((u - mid).dot(across), (upper - mid).dot(across), 1e-4);
  EXPECT_NEAR((u - mid).dot(d), 0.0, 1e-4);
  EXPECT_NEAR((l - mid).dot(across), (lower - mid).dot(across), 1e-4);
  // The corners moved, turned a quarter and twice as far apart: the lids with them.
  const auto move = [](cv::Point2f p) { return cv::Point2f(200 - 2 * (p.y - 80), 300 + 2 * (p.x - 50)); };
  const auto [u2, l2] = lids_at(o, move(a), move(b));
  EXPECT_LT(cv::norm(u2 - move(u)), 1e-3);
  EXPECT_LT(cv::norm(l2 - move(l)), 1e-3);
  EXPECT_EQ(lid_offsets(upper, lower, a, a).upper, 0.0f);  // coincident corners: no opening
}

TEST(EyeLids, AnIrisPlaceMovesWithTheCorners) {
  const cv::Point2f a(50, 80), b(80, 84), iris(70, 81);
  const cv::Point2f place = eye_place(iris, a, b);
  EXPECT_GT(place.x, 0.0f);  // toward b
  EXPECT_LT(cv::norm(at_eye_place(place, a, b) - iris), 1e-4);
  const auto move = [](cv::Point2f p) { return cv::Point2f(200 - 2 * (p.y - 80), 300 + 2 * (p.x - 50)); };
  EXPECT_LT(cv::norm(at_eye_place(place, move(a), move(b)) - move(iris)), 1e-3);
  EXPECT_EQ(eye_place(iris, a, a), cv::Point2f());  // coincident corners: the midpoint
}

// --- The extractor with the real models ---

std::unique_ptr<MeshExtractor> make_mesh(bool tracking = true) {
  MeshSettings s;
  s.tracking = tracking;
  auto m = MeshExtractor::create(s);
  EXPECT_TRUE(m) << (m ? "" : m.error().message);
  return m ? std::move(*m) : nullptr;
}

std::vector<test::RealFace> portraits() {
  DlibSettings ref;
  ref.upsample = 1;
  auto dlib = DlibExtractor::create(ref);
  EXPECT_TRUE(dlib);
  std::vector<test::RealFace> out;
  for (const char* photo : {"/usr/share/matplotlib/mpl-data/sample_data/grace_hopper.jpg",
                            "/usr/share/doc/opencv-doc/opencv4/html/230501201_1.jpg",
                            "/usr/share/doc/opencv-doc/opencv4/html/227943776_1.jpg"}) {
    auto faces = test::real_faces_in(**dlib, photo);
    EXPECT_TRUE(faces && faces->size() == 1u) << photo;
    if (faces && !faces->empty()) out.push_back(faces->front());
  }
  return out;
}

TEST(MeshExtractor, RealPhotographsWithinATenthOfDlib) {
  auto mesh = make_mesh(false);
  ASSERT_TRUE(mesh);
  const auto faces = portraits();
  ASSERT_EQ(faces.size(), 3u);
  for (const auto& f : faces) {
    auto a = mesh->analyze(f.crop);
    ASSERT_TRUE(a) << f.image << ": " << a.error().message;
    ASSERT_TRUE(a->points.core_complete());
    EXPECT_EQ(a->mesh.size(), static_cast<std::size_t>(kMeshPointCount));
    EXPECT_GT(a->face_score, 0.5f);
    EXPECT_LT(test::normalised_mean_error(a->points, f.reference), 0.10) << f.image;
    // make_extractor's mesh, the one the daemon uses, answers the same.
    auto made = make_extractor("mesh", false);
    ASSERT_TRUE(made) << made.error().message;
    auto b = (*made)->analyze(f.crop);
    ASSERT_TRUE(b);
    EXPECT_EQ(b->points.position, a->points.position);
  }
}

// The lids from the eye model against dlib's on the portraits (eye distances), beside the
// mesh's own; and each lid lies between its eye's corners' line and beyond it on its side.
TEST(MeshExtractor, TheEyeModelsLidsOnRealPhotographs) {
  auto with_eyes = make_mesh(false);
  MeshSettings s;
  s.tracking = false;
  s.eye_model = false;
  auto without = MeshExtractor::create(s);
  ASSERT_TRUE(with_eyes && without);
  using P = FeaturePointId;
  const std::array<P, 4> lids = {P::lid_r_upper, P::lid_r_lower, P::lid_l_upper, P::lid_l_lower};
  for (const auto& f : portraits()) {
    auto a = with_eyes->analyze(f.crop);
    auto b = (*without)->analyze(f.crop);
    ASSERT_TRUE(a && b) << f.image;
    const Vec2 er = f.reference.position[index(P::eye_r_outer)], el = f.reference.position[index(P::eye_l_outer)];
    const double eyes = glm::length(el - er);
    double model = 0, mesh = 0;
    for (P id : lids) {
      model += glm::length(a->points.position[index(id)] - f.reference.position[index(id)]) / eyes / 4;
      mesh += glm::length(b->points.position[index(id)] - f.reference.position[index(id)]) / eyes / 4;
    }
    std::printf("%s: lids from the eye model %.4f, the mesh's %.4f eye distances from dlib's\n", f.image.c_str(), model,
                mesh);
    EXPECT_LT(model, 0.04) << f.image;
    for (auto [upper, lower] : {std::pair{P::lid_r_upper, P::lid_r_lower}, std::pair{P::lid_l_upper, P::lid_l_lower}})
      EXPECT_LT(a->points.position[index(upper)].y, a->points.position[index(lower)].y) << f.image;
    // The irises: the eye model's, inside each eye (these portraits look about ahead); none
    // without the eye model.
    EXPECT_TRUE(a->points.irises_complete()) << f.image;
    EXPECT_FALSE(b->points.valid(P::iris_r) || b->points.valid(P::iris_l)) << f.image;
    for (auto [iris, outer, inner] : {std::tuple{P::iris_r, P::eye_r_outer, P::eye_r_inner},
                                      std::tuple{P::iris_l, P::eye_l_outer, P::eye_l_inner}}) {
      const auto at = [&](P id) {
        const Vec2 v = a->points.position[index(id)];
        return cv::Point2f(static_cast<float>(v.x), static_cast<float>(v.y));
      };
      const cv::Point2f place = eye_place(at(iris), at(outer), at(inner));
      EXPECT_LT(std::abs(place.x), 0.3f) << f.image << " iris " << index(iris);
      EXPECT_LT(std::abs(place.y), 0.2f) << f.image << " iris " << index(iris);
    }
    // Everything else is the mesh's.
    for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
      if (std::find(lids.begin(), lids.end(), static_cast<P>(i)) == lids.end()) {
        EXPECT_EQ(a->points.position[i], b->points.position[i]) << i;
      }
    }
  }
}

// The eye model on one eye a tracked frame (alternate_eyes, the default): on a still face the
// carried eye's lids stay within 0.03 eye distances of where both passes put them (the passes'
// own frame-to-frame change there, as the tracked crop settles, is up to 0.015), at half the
// passes; a face found afresh runs both.
TEST(MeshExtractor, AlternateEyesHalveThePassesAndCarryTheOtherEyesLids) {
  auto alternate = make_mesh();
  MeshSettings s;
  s.alternate_eyes = false;
  auto both = MeshExtractor::create(s);
  ASSERT_TRUE(alternate && both);
  using P = FeaturePointId;
  const auto faces = portraits();
  ASSERT_FALSE(faces.empty());
  const auto& f = faces.front();
  const double eyes =
      glm::length(f.reference.position[index(P::eye_l_outer)] - f.reference.position[index(P::eye_r_outer)]);
  for (int frame = 0; frame < 5; ++frame) {
    auto a = alternate->analyze(f.crop);
    auto b = (*both)->analyze(f.crop);
    ASSERT_TRUE(a && b);
    for (P id : {P::lid_r_upper, P::lid_r_lower, P::lid_l_upper, P::lid_l_lower})
      EXPECT_LT(glm::length(a->points.position[index(id)] - b->points.position[index(id)]) / eyes, 0.03)
          << "frame " << frame << " point " << index(id);
  }
  EXPECT_EQ(alternate->eye_passes(), 2u + 4u);  // both on the detected frame, then one a frame
  EXPECT_EQ((*both)->eye_passes(), 10u);
  alternate->reset();  // a new session: the face is found afresh, both eyes again
  ASSERT_TRUE(alternate->analyze(f.crop));
  EXPECT_EQ(alternate->eye_passes(), 8u);
}

// The portrait with both eyes painted over with the skin below them: shut, to the eye model.
cv::Mat painted_shut(const test::RealFace& f) {
  using P = FeaturePointId;
  cv::Mat shut = f.crop.clone();
  for (const auto& [outer, inner] :
       {std::pair{P::eye_r_outer, P::eye_r_inner}, std::pair{P::eye_l_outer, P::eye_l_inner}}) {
    const Vec2 a = f.reference.position[index(outer)], b = f.reference.position[index(inner)];
    const double w = glm::length(b - a);
    const Vec2 c = 0.5 * (a + b);
    const cv::Vec3b skin = f.crop.at<cv::Vec3b>(static_cast<int>(c.y + 0.8 * w), static_cast<int>(c.x));
    cv::ellipse(shut, cv::Point(static_cast<int>(c.x), static_cast<int>(c.y)),
                cv::Size(static_cast<int>(0.7 * w), static_cast<int>(0.35 * w)), 0, 0, 360, cv::Scalar(skin),
                cv::FILLED);
  }
  return shut;
}

// The eye model's passes on each of frames, analysed in turn; every frame after the first
// must be tracked (so two passes come from a blink, not from a face found afresh).
std::vector<std::uint64_t> passes_over(MeshExtractor& mesh, const std::vector<const cv::Mat*>& frames) {
  std::vector<std::uint64_t> passes;
  for (const cv::Mat* frame : frames) {
    const std::uint64_t before = mesh.eye_passes();
    auto r = mesh.analyze(*frame);
    EXPECT_TRUE(r && (passes.empty() || r->tracked)) << "frame " << passes.size();
    passes.push_back(mesh.eye_passes() - before);
  }
  return passes;
}

// The eye model through blinks: a portrait, and the same with its eyes painted shut.
class MeshBlinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh = make_mesh();
    ASSERT_TRUE(mesh);
    const auto faces = portraits();
    ASSERT_FALSE(faces.empty());
    open = faces.front().crop;
    shut = painted_shut(faces.front());
  }
  std::unique_ptr<MeshExtractor> mesh;
  cv::Mat open, shut;
};

// A blink seen in one eye has the other seen on the same frame: the frames that close, stay
// shut and open again run both passes; the open frames around them one.
TEST_F(MeshBlinkTest, ABlinkInTheEyeSeenHasTheOtherSeenToo) {
  EXPECT_EQ(passes_over(*mesh, {&open, &open, &open, &shut, &shut, &open, &open}),
            (std::vector<std::uint64_t>{2, 1, 1, 2, 2, 2, 1}));
}

// An eye that stays under its open level (looking down, a squint) is not a blink for ever:
// after half a second of seen frames its open level starts again from there, and the frames
// go back to about one pass (without that, two on every frame).
TEST_F(MeshBlinkTest, EyesThatStayShutGoBackToOnePass) {
  std::vector<const cv::Mat*> frames(3, &open);
  frames.resize(3 + 24, &shut);
  const auto passes = passes_over(*mesh, frames);
  EXPECT_EQ(passes[3], 2u) << "the closing is a blink";
  // Still shut from the 17th frame on: about one pass a frame again (an opening near nothing
  // moves by its own noise now and then), not two.
  EXPECT_LE(std::accumulate(passes.end() - 8, passes.end(), std::uint64_t{0}), 10u);
}

TEST(MeshExtractor, AFaceThatLeavesAndComesBack) {
  auto mesh = make_mesh();
  ASSERT_TRUE(mesh);
  const auto faces = portraits();
  ASSERT_FALSE(faces.empty());
  const cv::Mat& face = faces.front().crop;
  auto first = mesh->analyze(face);
  ASSERT_TRUE(first) << first.error().message;
  EXPECT_FALSE(first->tracked);
  auto second = mesh->analyze(face);
  ASSERT_TRUE(second);
  EXPECT_TRUE(second->tracked);  // from the last mesh's crop
  const cv::Mat empty(face.size(), CV_8UC3, cv::Scalar(90, 110, 120));
  for (int i = 0; i < 3; ++i) {
    auto gone = mesh->analyze(empty);
    ASSERT_FALSE(gone);
    EXPECT_EQ(gone.error().code, ErrorCode::no_face);
  }
  auto back = mesh->analyze(face);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_FALSE(back->tracked);  // found again by the detector
  EXPECT_LT(test::normalised_mean_error(back->points, faces.front().reference), 0.10);
}

TEST(MeshExtractor, ASmallFaceInAWideFrameIsFoundInTheTiles) {
  const auto faces = portraits();
  ASSERT_FALSE(faces.empty());
  // The portrait's face (about 160 px of its 400) at 80 px in a 1280x720 frame: a speaker
  // sitting back from a wide camera.
  cv::Mat frame(720, 1280, CV_8UC3, cv::Scalar(120, 130, 125)), small;
  cv::resize(faces.front().crop, small, {200, 200}, 0, 0, cv::INTER_AREA);
  small.copyTo(frame(cv::Rect(900, 400, 200, 200)));
  MeshSettings whole_only;
  whole_only.tile_search = false;
  auto without = MeshExtractor::create(whole_only);
  ASSERT_TRUE(without);
  EXPECT_FALSE((*without)->analyze(frame));  // too small for the whole frame's pass
  auto mesh = make_mesh();
  ASSERT_TRUE(mesh);
  auto a = mesh->analyze(frame);
  ASSERT_TRUE(a) << a.error().message;
  FeaturePointSet reference = faces.front().reference;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k)
    if ((reference.valid_mask >> k) & 1u) reference.position[k] = reference.position[k] * 0.5 + Vec2(900, 400);
  EXPECT_LT(test::normalised_mean_error(a->points, reference), 0.10);
  auto next = mesh->analyze(frame);  // and tracked from there
  ASSERT_TRUE(next);
  EXPECT_TRUE(next->tracked);
}

TEST(MeshModels, MissingCorruptAndWrongFilesAreClearErrors) {
  const auto dir = temp_dir("models");
  const auto defaults = MeshModelFiles::defaults();
  MeshSettings s;
  s.models = {dir / "none.onnx", defaults.mesh, defaults.iris};
  auto missing = MeshExtractor::create(s);
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::not_found);
  EXPECT_NE(missing.error().message.find("none.onnx"), std::string::npos);
  EXPECT_NE(missing.error().message.find("./mbasic.sh build"), std::string::npos);

  // Cut short: the checksum says so first; without the check, OpenCV's reader does.
  std::ifstream in(defaults.mesh, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  ASSERT_GT(bytes.size(), 100000u);
  std::ofstream(dir / "cut.onnx", std::ios::binary) << bytes.substr(0, bytes.size() / 3);
  s.models = {defaults.detector, dir / "cut.onnx", defaults.iris};
  auto cut = MeshExtractor::create(s);
  ASSERT_FALSE(cut);
  EXPECT_EQ(cut.error().code, ErrorCode::parse_error);
  EXPECT_NE(cut.error().message.find("SHA-256"), std::string::npos);
  EXPECT_NE(cut.error().message.find("cut.onnx"), std::string::npos);
  s.check_checksums = false;
  auto unread = MeshExtractor::create(s);
  ASSERT_FALSE(unread);
  EXPECT_EQ(unread.error().code, ErrorCode::parse_error);
  std::ofstream(dir / "junk.onnx", std::ios::binary) << "not a model at all";
  s.models = {dir / "junk.onnx", defaults.mesh, defaults.iris};
  EXPECT_EQ(MeshExtractor::create(s).error().code, ErrorCode::parse_error);

  // The right format, the wrong model: each in the other's place.
  s.models = {defaults.mesh, defaults.detector, defaults.iris};
  auto swapped = MeshExtractor::create(s);
  ASSERT_FALSE(swapped);
  EXPECT_EQ(swapped.error().code, ErrorCode::parse_error);
  EXPECT_NE(swapped.error().message.find(defaults.mesh.filename().string()), std::string::npos);

  // The eye model: missing, or the mesh in its place (unchecked: its input is not 64x64).
  s.check_checksums = true;
  s.models = {defaults.detector, defaults.mesh, dir / "no_iris.onnx"};
  auto no_iris = MeshExtractor::create(s);
  ASSERT_FALSE(no_iris);
  EXPECT_EQ(no_iris.error().code, ErrorCode::not_found);
  EXPECT_NE(no_iris.error().message.find("no_iris.onnx"), std::string::npos);
  s.check_checksums = false;
  s.models = {defaults.detector, defaults.mesh, defaults.mesh};
  EXPECT_EQ(MeshExtractor::create(s).error().code, ErrorCode::parse_error);
  // Off, it is not needed.
  s.check_checksums = true;
  s.eye_model = false;
  s.models = {defaults.detector, defaults.mesh, dir / "no_iris.onnx"};
  EXPECT_TRUE(MeshExtractor::create(s));
  fs::remove_all(dir);
}

TEST(MeshModels, TheSetUpsFilesHaveTheirChecksums) {
  const auto files = MeshModelFiles::defaults();
  EXPECT_EQ(*file_sha256(files.detector), kBlazeFaceSha256);
  EXPECT_EQ(*file_sha256(files.mesh), kFaceMeshSha256);
  EXPECT_EQ(*file_sha256(files.iris), kIrisSha256);
  EXPECT_EQ(file_sha256("/nonexistent/model.onnx").error().code, ErrorCode::not_found);
}

int run(const std::string& command) { return std::system(command.c_str()); }

TEST(MeshConverter, MakesTheSameModelAndRefusesOneCutShort) {
  const fs::path src = MBASIC_TFJS_MODEL_DIR;
  const auto dir = temp_dir("convert");
  const std::string tool = std::string(MBASIC_PYTHON3) + " " + MBASIC_TFJS_CONVERTER;
  ASSERT_EQ(run(tool + " " + (src / "facemesh.json").string() + " " + (dir / "whole.onnx").string()), 0);
  EXPECT_EQ(*file_sha256(dir / "whole.onnx"), kFaceMeshSha256);  // deterministic, the one the build made
  // The iris model (a channel concatenation, one output) the same way.
  ASSERT_EQ(run(tool + " " + (src / "iris.json").string() + " " + (dir / "iris.onnx").string()), 0);
  EXPECT_EQ(*file_sha256(dir / "iris.onnx"), kIrisSha256);

  fs::copy_file(src / "facemesh.json", dir / "facemesh.json");
  std::ifstream in(src / "facemesh.bin", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  std::ofstream(dir / "facemesh.bin", std::ios::binary) << bytes.substr(0, bytes.size() - 1000);
  const auto log = dir / "log.txt";
  EXPECT_NE(
      run(tool + " " + (dir / "facemesh.json").string() + " " + (dir / "cut.onnx").string() + " 2> " + log.string()),
      0);
  EXPECT_FALSE(fs::exists(dir / "cut.onnx"));
  std::ifstream l(log);
  const std::string message((std::istreambuf_iterator<char>(l)), {});
  EXPECT_NE(message.find("weight files end"), std::string::npos) << message;
  fs::remove_all(dir);
}

// A graph the converter must refuse, written as tfjs writes one: a concatenation along the
// height (only the channels' is known), and a model whose signature names no outputs.
TEST(MeshConverter, RefusesAConcatenationItDoesNotKnowAndAModelWithoutOutputs) {
  const auto dir = temp_dir("convert_bad");
  const std::string tool = std::string(MBASIC_PYTHON3) + " " + MBASIC_TFJS_CONVERTER;
  const std::int32_t axis = 1;  // NHWC: the height
  std::ofstream(dir / "tiny.bin", std::ios::binary).write(reinterpret_cast<const char*>(&axis), sizeof axis);
  auto write_model = [&](const fs::path& file, bool with_signature) {
    auto m = nlohmann::json::parse(R"({
      "format": "graph-model",
      "modelTopology": {"node": [
        {"name": "x", "op": "Placeholder",
         "attr": {"shape": {"shape": {"dim": [{"size": "1"}, {"size": "4"}, {"size": "4"}, {"size": "3"}]}}}},
        {"name": "axis", "op": "Const"},
        {"name": "cat", "op": "ConcatV2", "input": ["x", "x", "axis"]},
        {"name": "Identity", "op": "Identity", "input": ["cat"]}]},
      "weightsManifest": [{"paths": ["tiny.bin"], "weights": [{"name": "axis", "shape": [], "dtype": "int32"}]}]})");
    if (with_signature)
      m["userDefinedMetadata"] =
          nlohmann::json::parse(R"({"signature": {"outputs": {"Identity:0": {"name": "Identity:0"}}}})");
    std::ofstream(file) << m.dump();
  };
  auto refused = [&](const fs::path& model, const std::string& why) {
    const auto log = dir / "log.txt";
    EXPECT_EQ(run(tool + " " + model.string() + " " + (dir / "out.onnx").string() + " 2> " + log.string()) >> 8, 1);
    EXPECT_FALSE(fs::exists(dir / "out.onnx"));
    std::ifstream l(log);
    const std::string message((std::istreambuf_iterator<char>(l)), {});
    EXPECT_NE(message.find(why), std::string::npos) << message;
  };
  write_model(dir / "height.json", true);
  refused(dir / "height.json", "only channel concatenation");
  write_model(dir / "unsigned.json", false);
  refused(dir / "unsigned.json", "no signature");
  fs::remove_all(dir);
}

// A depthwise convolution on a map narrower than OpenCV's fast path is computed wider and sliced
// back: the converted graph must give the narrow convolution's values exactly (here against a
// plain loop), whatever the widening. The head is an identity convolution so every value shows.
TEST(MeshConverter, ANarrowDepthwiseMapComputedWideGivesTheNarrowValues) {
  const auto dir = temp_dir("convert_narrow");
  const std::string tool = std::string(MBASIC_PYTHON3) + " " + MBASIC_TFJS_CONVERTER;
  constexpr int kSide = 16, kC = 3, kValues = kSide * kSide * kC;
  cv::RNG rng(5);
  std::vector<float> dw(3 * 3 * kC), head(static_cast<std::size_t>(kValues) * kValues, 0.0f), bias(kValues, 0.0f);
  for (auto& w : dw) w = static_cast<float>(rng.uniform(-1.0, 1.0));
  for (int k = 0; k < kValues; ++k) head[static_cast<std::size_t>(k) * kValues + static_cast<std::size_t>(k)] = 1;
  {
    std::ofstream bin(dir / "narrow.bin", std::ios::binary);
    for (const auto* v : {&dw, &head, &bias})
      bin.write(reinterpret_cast<const char*>(v->data()), static_cast<std::streamsize>(v->size() * sizeof(float)));
  }
  // tfjs keeps attribute strings base64: "SAME", "VALID", "BiasAdd".
  std::ofstream(dir / "narrow.json") << R"({"format": "graph-model",
    "modelTopology": {"node": [
      {"name": "x", "op": "Placeholder",
       "attr": {"shape": {"shape": {"dim": [{"size": "1"}, {"size": "16"}, {"size": "16"}, {"size": "3"}]}}}},
      {"name": "dw", "op": "DepthwiseConv2dNative", "input": ["x", "dw_k"],
       "attr": {"strides": {"list": {"i": ["1", "1", "1", "1"]}}, "padding": {"s": "U0FNRQ=="}}},
      {"name": "head", "op": "_FusedConv2D", "input": ["dw", "head_k", "head_b"],
       "attr": {"strides": {"list": {"i": ["1", "1", "1", "1"]}}, "padding": {"s": "VkFMSUQ="},
                "fused_ops": {"list": {"s": ["Qmlhc0FkZA=="]}}}},
      {"name": "Identity", "op": "Identity", "input": ["head"]}]},
    "userDefinedMetadata": {"signature": {"outputs": {"Identity:0": {"name": "Identity:0"}}}},
    "weightsManifest": [{"paths": ["narrow.bin"], "weights": [
      {"name": "dw_k", "shape": [3, 3, 3, 1], "dtype": "float32"},
      {"name": "head_k", "shape": [16, 16, 3, 768], "dtype": "float32"},
      {"name": "head_b", "shape": [768], "dtype": "float32"}]}]})";
  ASSERT_EQ(run(tool + " " + (dir / "narrow.json").string() + " " + (dir / "narrow.onnx").string()), 0);
  std::ifstream in(dir / "narrow.onnx", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(bytes.find("Slice"), std::string::npos);  // widened: 16 columns is under OpenCV's fast width

  cv::dnn::Net net = cv::dnn::readNetFromONNX((dir / "narrow.onnx").string());
  const int dims[] = {1, kC, kSide, kSide};
  cv::Mat x(4, dims, CV_32F);
  rng.fill(x, cv::RNG::UNIFORM, -1.0, 1.0);
  net.setInput(x);
  const cv::Mat out = net.forward().reshape(1, 1);
  ASSERT_EQ(out.total(), static_cast<std::size_t>(kValues));
  const auto at = [&](int c, int y, int xx) {
    return y < 0 || y >= kSide || xx < 0 || xx >= kSide ? 0.0f : x.ptr<float>()[(c * kSide + y) * kSide + xx];
  };
  double worst = 0;
  for (int y = 0; y < kSide; ++y)
    for (int xx = 0; xx < kSide; ++xx)
      for (int c = 0; c < kC; ++c) {
        float want = 0;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j)
            want += at(c, y + i - 1, xx + j - 1) * dw[static_cast<std::size_t>((i * 3 + j) * kC + c)];
        worst = std::max(worst, std::abs(double(out.at<float>((y * kSide + xx) * kC + c)) - want));
      }
  EXPECT_LT(worst, 1e-5);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace mbasic::encoder
