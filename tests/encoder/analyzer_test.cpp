// The analyzer's logic without a GL context: frame checks, no-face answers, the iBUG-68
// mapping, the One Euro filter and the file-backed frame sources. Over 600 lines: one suite
// per backend and source, sharing this file's fixtures (the real photographs, the drawn
// faces); analyzer_gl_test.cpp holds the tests that render.
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/encoder/one_euro.hpp"
#include "real_faces.hpp"

namespace mbasic::encoder {
namespace {

namespace fs = std::filesystem;

const std::string kFrame = std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png";

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("mbasic-analyzer-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

TEST(CheckFrame, RejectsWhatIsNotAColourFrame) {
  EXPECT_EQ(check_frame(cv::Mat()).error().code, ErrorCode::invalid_argument);
  const auto grey = check_frame(cv::Mat(480, 640, CV_8UC1, cv::Scalar(100)));
  ASSERT_FALSE(grey);
  EXPECT_NE(grey.error().message.find("grey"), std::string::npos);
  EXPECT_FALSE(check_frame(cv::Mat(480, 640, CV_16UC3, cv::Scalar(1, 2, 3))));
  EXPECT_FALSE(check_frame(cv::Mat(480, 640, CV_8UC4, cv::Scalar(1, 2, 3, 4))));
  EXPECT_FALSE(check_frame(cv::Mat(20, 20, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_TRUE(check_frame(cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3))));
}

TEST(Pfpe, BadFramesAreErrorsNotFaces) {
  PfpeExtractor pfpe;
  EXPECT_EQ(pfpe.analyze(cv::Mat()).error().code, ErrorCode::invalid_argument);
  EXPECT_EQ(pfpe.analyze(cv::Mat(480, 640, CV_8UC1, cv::Scalar(100))).error().code, ErrorCode::invalid_argument);
}

TEST(Pfpe, NoFaceInFramesWithoutOne) {
  PfpeExtractor pfpe;
  // A grey wall: the centre is not face-coloured (a).
  auto a = pfpe.analyze(cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128)));
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, ErrorCode::no_face);
  EXPECT_NE(a.error().message.find("(a)"), std::string::npos);
  // A face-coloured wall with noise: colour, but no brows or eyes (c).
  cv::Mat wall(480, 640, CV_8UC3, cv::Scalar(130, 160, 210)), noise(480, 640, CV_8UC3);
  cv::randn(noise, 0, 3);
  wall += noise;
  a = pfpe.analyze(wall);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, ErrorCode::no_face);
  // A face-coloured patch over most of the centre 1/16 but smaller than it: too small (b).
  cv::Mat small(480, 640, CV_8UC3, cv::Scalar(40, 90, 40));
  cv::rectangle(small, cv::Rect(245, 185, 150, 110), cv::Scalar(130, 160, 210), cv::FILLED);
  a = pfpe.analyze(small);
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().message.find("(b)"), std::string::npos);
}

TEST(Pfpe, FindsTheSyntheticFaceInTheCommittedFrame) {
  const cv::Mat frame = cv::imread(kFrame, cv::IMREAD_COLOR);
  ASSERT_FALSE(frame.empty());
  PfpeExtractor pfpe;
  auto a = pfpe.analyze(frame);
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_TRUE(a->points.core_complete());
  EXPECT_TRUE(a->assumptions.all());
  EXPECT_FALSE(a->tracked);
  // Anatomy: brows above eyes above nostrils above the mouth; right features on the left.
  const auto y = [&](FeaturePointId id) { return a->points.at(id).y; };
  const auto x = [&](FeaturePointId id) { return a->points.at(id).x; };
  EXPECT_LT(y(FeaturePointId::brow_r_mid), y(FeaturePointId::lid_r_upper));
  EXPECT_LT(y(FeaturePointId::lid_r_lower), y(FeaturePointId::nostril_r));
  EXPECT_LT(y(FeaturePointId::nostril_l), y(FeaturePointId::lip_upper_l));
  EXPECT_LT(y(FeaturePointId::lip_upper_l), y(FeaturePointId::lip_lower_l));
  EXPECT_LT(x(FeaturePointId::eye_r_outer), x(FeaturePointId::eye_r_inner));
  EXPECT_LT(x(FeaturePointId::eye_r_inner), x(FeaturePointId::eye_l_inner));
  EXPECT_LT(x(FeaturePointId::mouth_r), x(FeaturePointId::mouth_l));
  for (std::size_t i = 0; i < kCorePointCount; ++i) {
    EXPECT_GT(a->points.confidence[i], 0.0f);
    EXPECT_LE(a->points.confidence[i], 1.0f);
  }
  // The same frame again: found by the tracking search, at nearly the same places (the
  // search windows' borders shift the black-hat a little).
  auto b = pfpe.analyze(frame);
  ASSERT_TRUE(b);
  EXPECT_TRUE(b->tracked);
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    EXPECT_NEAR(glm::length(a->points.position[i] - b->points.position[i]), 0.0, 1.5);
  // Two speakers side by side: neither is at the centre, so no face (a), not a made-up one.
  cv::Mat two;
  cv::Mat half;
  cv::resize(frame, half, {320, 240});
  cv::hconcat(half, half, two);
  cv::copyMakeBorder(two, two, 120, 120, 0, 0, cv::BORDER_REPLICATE);
  pfpe.reset();
  EXPECT_FALSE(pfpe.analyze(two));
  // The face pushed to the border: the centre is background.
  cv::Mat shifted(frame.size(), frame.type(), frame.at<cv::Vec3b>(0, 0));
  frame(cv::Rect(0, 0, 300, 480)).copyTo(shifted(cv::Rect(340, 0, 300, 480)));
  pfpe.reset();
  EXPECT_FALSE(pfpe.analyze(shifted));
}

// The committed synthetic frame, its clean analysis (no tracking: each call detects), and an
// extractor for the spoilt copies of it.
class PfpeOnCommittedFrame : public ::testing::Test {
 protected:
  void SetUp() override {
    frame = cv::imread(kFrame, cv::IMREAD_COLOR);
    ASSERT_FALSE(frame.empty());
    auto a = pfpe.analyze(frame);
    ASSERT_TRUE(a) << a.error().message;
    clean = *a;
  }
  static PfpeSettings no_tracking() {
    PfpeSettings s;
    s.tracking = false;
    return s;
  }
  cv::Mat frame;
  PfpeExtractor pfpe{no_tracking()};
  FaceAnalysis clean;
};

// Something dark touching the outer corner of an eye (hair, the face's edge on a turned
// head) makes that eye too wide for its brow: no face, not a corner far off in the background.
TEST_F(PfpeOnCommittedFrame, AnEyeGrownPastItsBrowIsNoFace) {
  const Vec2 corner = clean.points.at(FeaturePointId::eye_l_outer);
  const double d =
      glm::length(clean.points.at(FeaturePointId::eye_l_outer) - clean.points.at(FeaturePointId::eye_r_outer));
  cv::Mat spoilt = frame.clone();
  cv::rectangle(spoilt,
                cv::Rect(static_cast<int>(corner.x) - 2, static_cast<int>(corner.y) - 2, static_cast<int>(0.5 * d), 4),
                cv::Scalar(20, 15, 15), cv::FILLED);
  auto a = pfpe.analyze(spoilt);
  ASSERT_FALSE(a) << "eye_l_outer at " << a->points.at(FeaturePointId::eye_l_outer).x << " (clean " << corner.x << ")";
  EXPECT_EQ(a.error().code, ErrorCode::no_face);
  EXPECT_NE(a.error().message.find("(c)"), std::string::npos) << a.error().message;
}

// A face-coloured background joined to the face (a wall, bare shoulders) makes the face's
// region wider than tall: its major axis lies across the face. The search then takes the
// image's vertical, as a speaker sits in front of a camera.
TEST_F(PfpeOnCommittedFrame, RegionWiderThanTallStillHasAnUprightFace) {
  // A band of the face's own colour (its centre's) across the frame at the mouth's height.
  const cv::Vec3b skin = frame.at<cv::Vec3b>(frame.rows / 2, frame.cols / 2);
  const int band_top = static_cast<int>(clean.points.at(FeaturePointId::lip_lower_l).y) + 12;
  cv::Mat wide = frame.clone();
  for (int y = band_top; y < band_top + 90; ++y)
    for (int x = 0; x < wide.cols; ++x)
      if (std::abs(x - frame.cols / 2) > 60) wide.at<cv::Vec3b>(y, x) = skin;
  auto a = pfpe.analyze(wide);
  ASSERT_TRUE(a) << a.error().message;
  // Near the clean frame's points: the region's larger box widens the special objects'
  // black-hat kernel, which moves the brows' and eyes' outer ends a little (up to 3.5 px).
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    EXPECT_LT(glm::length(a->points.position[i] - clean.points.position[i]), 4.0) << feature_point_table()[i].name;
}

// Dark glasses hide the eyes (assumption (d)): no face, not eye points on the lenses. A
// real eye's object is only its dark iris and lashes; its box holds the sclera and the lid.
TEST_F(PfpeOnCommittedFrame, DarkGlassesAreNoFace) {
  EXPECT_TRUE(clean.assumptions.no_dark_glasses);
  cv::Mat glasses = frame.clone();
  for (const auto& [outer, inner] : {std::pair{FeaturePointId::eye_r_outer, FeaturePointId::eye_r_inner},
                                     std::pair{FeaturePointId::eye_l_outer, FeaturePointId::eye_l_inner}}) {
    const Vec2 o = clean.points.at(outer), i = clean.points.at(inner);
    const Vec2 c = 0.5 * (o + i);
    const double w = glm::length(o - i);
    cv::ellipse(glasses, cv::Point(static_cast<int>(c.x), static_cast<int>(c.y)),
                cv::Size(static_cast<int>(0.6 * w), static_cast<int>(0.3 * w)), 0, 0, 360, cv::Scalar(25, 22, 20),
                cv::FILLED);
  }
  auto a = pfpe.analyze(glasses);
  ASSERT_FALSE(a) << "eye_r_outer at " << a->points.at(FeaturePointId::eye_r_outer).x;
  EXPECT_EQ(a.error().code, ErrorCode::no_face);
  EXPECT_NE(a.error().message.find("(d)"), std::string::npos) << a.error().message;
}

// Real faces: the 24 of dlib's example photograph of bald actors (Debian's libdlib19.1),
// each cropped as mbasic-bench analyzer crops them, against dlib's landmarks. Every answer
// within the failure line (NME 0.10), and at least 10 answers: faint, lowered brows close
// above narrowed eyes (two faces), eyes whose objects are only the dark iris and lashes
// (not dark glasses: one), a bearded chin against a dark collar taken for the mouth (one),
// lips barely redder than the skin, found by the dark line between them (one) were no faces
// before.
// detect_when_track_lost false: a frame whose tracking loses the face is no_face at once
// (not the detection's reason: no detection ran); the next frame is a full detection again.
TEST(Pfpe, ALostTrackCanBeNoFaceAtOnce) {
  const cv::Mat frame = cv::imread(kFrame, cv::IMREAD_COLOR);
  ASSERT_FALSE(frame.empty());
  const cv::Mat wall(frame.size(), CV_8UC3, cv::Scalar(40, 90, 40));
  for (const bool detect : {true, false}) {
    PfpeSettings s;
    s.detect_when_track_lost = detect;
    PfpeExtractor pfpe(s);
    ASSERT_TRUE(pfpe.analyze(frame));
    const auto lost = pfpe.analyze(wall);
    ASSERT_FALSE(lost);
    EXPECT_EQ(lost.error().code, ErrorCode::no_face);
    EXPECT_EQ(lost.error().message.find("lost its track") != std::string::npos, !detect) << lost.error().message;
    const auto again = pfpe.analyze(frame);
    ASSERT_TRUE(again) << again.error().message;
    EXPECT_FALSE(again->tracked);
    // Lost twice in a row: the second is a detection's answer (there is no track to lose).
    ASSERT_FALSE(pfpe.analyze(wall));
    const auto none = pfpe.analyze(wall);
    ASSERT_FALSE(none);
    EXPECT_EQ(none.error().message.find("lost its track"), std::string::npos) << none.error().message;
  }
}

TEST(Pfpe, RealFacesOfBaldActors) {
  const std::string photo = "/usr/share/doc/libdlib19.1/examples/faces/bald_guys.jpg";
  ASSERT_TRUE(fs::exists(photo)) << photo << " (package libdlib19.1, pulled by libdlib-dev)";
  DlibSettings reference_settings;
  reference_settings.upsample = 1;
  auto dlib = DlibExtractor::create(reference_settings);
  ASSERT_TRUE(dlib) << dlib.error().message;
  auto faces = test::real_faces_in(**dlib, photo);
  ASSERT_TRUE(faces) << faces.error().message;
  ASSERT_EQ(faces->size(), 24u);
  PfpeSettings no_tracking;
  no_tracking.tracking = false;
  PfpeExtractor pfpe(no_tracking);
  int right = 0;
  for (std::size_t i = 0; i < faces->size(); ++i) {
    pfpe.reset();
    auto a = pfpe.analyze((*faces)[i].crop);
    if (!a) {
      EXPECT_EQ(a.error().code, ErrorCode::no_face) << a.error().message;
      continue;
    }
    ASSERT_TRUE(a->points.core_complete());
    const double nme = test::normalised_mean_error(a->points, (*faces)[i].reference);
    EXPECT_LE(nme, 0.10) << "face " << i;
    right += nme <= 0.10;
  }
  EXPECT_GE(right, 10);
}

// Stills: a full detection on every image, none tracked from the one before.
PfpeSettings detection_only() {
  PfpeSettings s;
  s.tracking = false;
  return s;
}

// The crops of one of dlib's example photographs, as the bench makes them, with the reference.
std::vector<test::RealFace> crops_of(const std::string& name) {
  const std::string photo = "/usr/share/doc/libdlib19.1/examples/faces/" + name;
  EXPECT_TRUE(fs::exists(photo)) << photo << " (package libdlib19.1, pulled by libdlib-dev)";
  DlibSettings reference_settings;
  reference_settings.upsample = 1;
  auto dlib = DlibExtractor::create(reference_settings);
  EXPECT_TRUE(dlib) << dlib.error().message;
  if (!dlib) return {};
  auto faces = test::real_faces_in(**dlib, photo);
  EXPECT_TRUE(faces) << faces.error().message;
  return faces ? std::move(*faces) : std::vector<test::RealFace>{};
}

// A narrowed, smiling eye under a dark brow make one dark object at every contrast: the
// paper's steps find no brows with eyes below them; the eye detector's pair does, and the
// rest is the paper's.
TEST(Pfpe, EyeDetectorFindsTheEyesTheSpecialObjectsMiss) {
  const auto faces = crops_of("2008_007676.jpg");
  ASSERT_GE(faces.size(), 3u);
  const test::RealFace& face = faces[2];
  PfpeSettings paper_only;
  paper_only.tracking = false;
  paper_only.eye_cascade_path.clear();
  PfpeExtractor paper(paper_only);
  EXPECT_FALSE(paper.eye_detector_loaded());
  const auto without = paper.analyze(face.crop);
  ASSERT_FALSE(without);
  EXPECT_EQ(without.error().code, ErrorCode::no_face);
  EXPECT_NE(without.error().message.find("(c)"), std::string::npos) << without.error().message;
  PfpeSettings with_detector = paper_only;
  with_detector.eye_cascade_path = kDefaultEyeCascade;
  PfpeExtractor pfpe(with_detector);
  ASSERT_TRUE(pfpe.eye_detector_loaded()) << kDefaultEyeCascade << " (package opencv-data)";
  const auto a = pfpe.analyze(face.crop);
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_TRUE(a->eyes_from_eye_detector);
  ASSERT_TRUE(a->points.core_complete());
  EXPECT_LE(test::normalised_mean_error(a->points, face.reference), 0.10);
}

// Small, softly lit faces whose nostrils are no darker than three quarters of the face's luma:
// found as darker than the skin around them (no nostrils before).
TEST(Pfpe, SoftNostrilsOfSmallFaces) {
  const auto faces = crops_of("2008_002470.jpg");
  ASSERT_GE(faces.size(), 5u);
  PfpeExtractor pfpe(detection_only());
  for (const std::size_t i : {std::size_t{0}, std::size_t{4}}) {
    pfpe.reset();
    const auto a = pfpe.analyze(faces[i].crop);
    ASSERT_TRUE(a) << "face " << i << ": " << a.error().message;
    EXPECT_FALSE(a->eyes_from_eye_detector);
    ASSERT_TRUE(a->points.core_complete());
    EXPECT_LE(test::normalised_mean_error(a->points, faces[i].reference), 0.10) << "face " << i;
  }
}

// Noses that show no nostrils (lit from above, tilted down): the darkest spots either side
// of the nose's base, with a low confidence (no nostrils before).
TEST(Pfpe, NostrilsOnTheNoseBaseWhenNoneShow) {
  const auto small = crops_of("2008_002470.jpg");
  const auto bald = crops_of("bald_guys.jpg");
  ASSERT_GE(small.size(), 2u);
  ASSERT_GE(bald.size(), 7u);
  PfpeExtractor pfpe(detection_only());
  for (const test::RealFace* face : {&small[1], &bald[6]}) {
    pfpe.reset();
    const auto a = pfpe.analyze(face->crop);
    ASSERT_TRUE(a) << face->image << ": " << a.error().message;
    ASSERT_TRUE(a->points.core_complete());
    EXPECT_LE(test::normalised_mean_error(a->points, face->reference), 0.10) << face->image;
    EXPECT_LE(a->points.confidence[index(FeaturePointId::nostril_r)], 0.3f);
    EXPECT_LE(a->points.confidence[index(FeaturePointId::nostril_l)], 0.3f);
    // The nostrils where the reference has them, within a sixth of the eye distance.
    const double iod =
        glm::length(face->reference.at(FeaturePointId::eye_r_outer) - face->reference.at(FeaturePointId::eye_l_outer));
    for (const auto id : {FeaturePointId::nostril_r, FeaturePointId::nostril_l})
      EXPECT_LT(glm::length(a->points.at(id) - face->reference.at(id)), iod / 6) << face->image;
  }
}

// A brow's tail fades into the skin: the outer ends reach it, not the dark object's end
// (on these faces 0.054 eye distances short of the reference's on average before, 0.026 after).
TEST(Pfpe, BrowTailsReachTheirEnds) {
  const auto faces = crops_of("bald_guys.jpg");
  ASSERT_EQ(faces.size(), 24u);
  PfpeExtractor pfpe(detection_only());
  double outward = 0;
  int ends = 0;
  for (const auto& face : faces) {
    pfpe.reset();
    const auto a = pfpe.analyze(face.crop);
    if (!a) continue;
    const Vec2 r_eye = face.reference.at(FeaturePointId::eye_r_outer),
               l_eye = face.reference.at(FeaturePointId::eye_l_outer);
    const double iod = glm::length(l_eye - r_eye);
    const Vec2 across = (l_eye - r_eye) / iod;  // toward the subject's left
    outward +=
        glm::dot(face.reference.at(FeaturePointId::brow_r_outer) - a->points.at(FeaturePointId::brow_r_outer), across) /
        iod;
    outward +=
        glm::dot(a->points.at(FeaturePointId::brow_l_outer) - face.reference.at(FeaturePointId::brow_l_outer), across) /
        iod;
    ends += 2;
  }
  ASSERT_GE(ends, 20);
  EXPECT_GT(outward / ends, -0.04) << "the outer brow ends fall short of the reference's";
}

TEST(Pfpe, MissingOrBrokenEyeCascadeLeavesTheFallbackOff) {
  PfpeSettings s;
  s.eye_cascade_path = "/nonexistent/eyes.xml";
  EXPECT_FALSE(PfpeExtractor(s).eye_detector_loaded());
  const fs::path dir = temp_dir("cascade");
  s.eye_cascade_path = (dir / "broken.xml").string();
  std::ofstream(s.eye_cascade_path) << "<?xml version=\"1.0\"?><opencv_storage><cascade>not a cascade";
  EXPECT_FALSE(PfpeExtractor(s).eye_detector_loaded());
  fs::remove_all(dir);
  EXPECT_TRUE(PfpeExtractor(PfpeSettings{}).eye_detector_loaded()) << kDefaultEyeCascade << " (package opencv-data)";
}

TEST(Ibug68, MapsOntoTheTable) {
  std::array<Vec2, 68> lm;
  for (std::size_t i = 0; i < 68; ++i) lm[i] = Vec2(static_cast<double>(i), 2.0 * static_cast<double>(i));
  const auto p = points_from_ibug68(lm);
  EXPECT_EQ(p.valid_count(), kFeaturePointCount);
  EXPECT_EQ(p.at(FeaturePointId::brow_r_outer), Vec2(17, 34));
  EXPECT_EQ(p.at(FeaturePointId::eye_l_outer), Vec2(45, 90));
  EXPECT_EQ(p.at(FeaturePointId::lid_r_upper), Vec2(37.5, 75));  // mean of 37 and 38
  EXPECT_EQ(p.at(FeaturePointId::chin), Vec2(8, 16));
}

TEST(Extractors, FactoryKnowsTheNames) {
  auto pfpe = make_extractor("pfpe");
  ASSERT_TRUE(pfpe) << pfpe.error().message;
  EXPECT_EQ((*pfpe)->name(), "pfpe");
  auto paper = make_extractor("pfpe-paper");
  ASSERT_TRUE(paper) << paper.error().message;
  EXPECT_EQ((*paper)->name(), "pfpe-paper");
  EXPECT_FALSE(dynamic_cast<PfpeExtractor&>(dynamic_cast<ResizingExtractor&>(**paper).inner()).eye_detector_loaded());
  EXPECT_EQ(make_extractor("opencv").error().code, ErrorCode::not_found);
  auto mesh = make_extractor("mesh"), plain = make_extractor("mesh-plain");
  ASSERT_TRUE(mesh && plain) << (mesh ? plain.error().message : mesh.error().message);
  EXPECT_EQ((*mesh)->name(), "mesh");
  EXPECT_EQ((*plain)->name(), "mesh-plain");
  auto both = make_extractor("pfpe+dlib");
  ASSERT_TRUE(both) << both.error().message;
  EXPECT_EQ((*both)->name(), "pfpe+dlib");
}

// A backend whose answers a test scripts: a face (its points at x = the frame number) or
// no_face, and the calls it saw.
class ScriptedExtractor final : public FeatureExtractor {
 public:
  ScriptedExtractor(std::string name, std::function<bool(int)> answers)
      : name_(std::move(name)), answers_(std::move(answers)) {}
  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override {
    if (auto ok = check_frame(bgr); !ok) return ok.error();
    const int frame = bgr.at<cv::Vec3b>(0, 0)[0];
    calls.push_back(frame);
    if (!answers_(frame)) return make_error(ErrorCode::no_face, "no face: " + name_ + " found none");
    FaceAnalysis a;
    a.points.set(FeaturePointId::eye_r_outer, Vec2(frame, 0), 1.0f);
    a.face_box = cv::Rect(frame, 10, 20, 20);
    return a;
  }
  void reset() override { ++resets; }
  void expect_face_near(const cv::Rect& box) override { hints.push_back(box); }
  std::vector<cv::Rect> hints;
  std::string_view name() const noexcept override { return name_; }
  std::vector<int> calls;
  int resets = 0;

 private:
  std::string name_;
  std::function<bool(int)> answers_;
};

cv::Mat numbered_frame(int n) { return cv::Mat(48, 64, CV_8UC3, cv::Scalar(n, 0, 0)); }

// Frames 0..n-1 through the pair, each answered with its own points: which were the fallback's.
std::vector<bool> from_fallback_of_frames(FallbackExtractor& ex, int n) {
  std::vector<bool> from_fallback;
  for (int f = 0; f < n; ++f) {
    auto a = ex.analyze(numbered_frame(f));
    EXPECT_TRUE(a) << "frame " << f << ": " << a.error().message;
    if (!a) return from_fallback;
    EXPECT_EQ(a->points.at(FeaturePointId::eye_r_outer).x, f);
    from_fallback.push_back(a->from_fallback);
  }
  return from_fallback;
}

TEST(Fallback, ThePrimaryWhileItAnswersTheFallbackWhereItFindsNone) {
  // The primary finds the face on frames 0-2 and from 9 on; the fallback always.
  auto primary = std::make_unique<ScriptedExtractor>("fast", [](int f) { return f < 3 || f >= 9; });
  auto fallback = std::make_unique<ScriptedExtractor>("robust", [](int) { return true; });
  ScriptedExtractor* p = primary.get();
  ScriptedExtractor* b = fallback.get();
  FallbackExtractor ex(std::move(primary), std::move(fallback), 4);
  EXPECT_EQ(ex.name(), "fast+robust");
  const std::vector<bool> from_fallback = from_fallback_of_frames(ex, 14);
  // 0-2 primary; 3 the primary fails, the fallback answers and holds until the primary's
  // next try at 7 (every 4 frames) fails again, then 11 takes the face back.
  EXPECT_EQ(from_fallback, (std::vector<bool>{false, false, false, true, true, true, true, true, true, true, true,
                                              false, false, false}));
  EXPECT_EQ(p->calls, (std::vector<int>{0, 1, 2, 3, 7, 11, 12, 13}));
  EXPECT_EQ(b->calls, (std::vector<int>{3, 4, 5, 6, 7, 8, 9, 10}));
  EXPECT_GE(b->resets, 1);  // handed back: the fallback forgets its track
  // Where the primary last saw the face (frame 2), told to the fallback once, as it lost it.
  EXPECT_EQ(b->hints, (std::vector<cv::Rect>{cv::Rect(2, 10, 20, 20)}));
}

// The daemon's way: the primary's full detections (after it lost its track, and its retries)
// run beside the fallback's answer for the frame. The answers are those of the test above;
// the primary is asked twice on the frame it loses the face on (its tracking, then its
// detection), and the fallback also on the retries, whose answer the primary's replaces (11).
TEST(Fallback, ConcurrentDetectionsGiveTheSameAnswers) {
  auto primary = std::make_unique<ScriptedExtractor>("fast", [](int f) { return f < 3 || f >= 9; });
  auto fallback = std::make_unique<ScriptedExtractor>("robust", [](int) { return true; });
  ScriptedExtractor* p = primary.get();
  ScriptedExtractor* b = fallback.get();
  FallbackExtractor ex(std::move(primary), std::move(fallback), 4, true);
  const std::vector<bool> from_fallback = from_fallback_of_frames(ex, 14);
  EXPECT_EQ(from_fallback, (std::vector<bool>{false, false, false, true, true, true, true, true, true, true, true,
                                              false, false, false}));
  EXPECT_EQ(p->calls, (std::vector<int>{0, 1, 2, 3, 3, 7, 11, 12, 13}));
  EXPECT_EQ(b->calls, (std::vector<int>{3, 4, 5, 6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(b->hints, (std::vector<cv::Rect>{cv::Rect(2, 10, 20, 20)}));
  EXPECT_GE(b->resets, 1);  // handed back at 11: the fallback forgets its track and frame 11
}

// Beside, not after: the primary's detection waits for the fallback to have started on the
// same frame (it would wait in vain, and fail the test, if the two ran one after the other).
TEST(Fallback, TheDetectionAndTheFallbackRunAtTheSameTime) {
  std::promise<void> fallback_started;
  std::shared_future<void> started = fallback_started.get_future().share();
  int calls_of_frame_1 = 0;
  bool overlapped = false;
  auto primary = std::make_unique<ScriptedExtractor>("fast", [&](int f) {
    if (f == 0) return true;
    if (++calls_of_frame_1 == 1) return false;  // frame 1: the tracking loses it
    overlapped = started.wait_for(std::chrono::seconds(20)) == std::future_status::ready;
    return false;
  });
  bool told = false;
  auto fallback = std::make_unique<ScriptedExtractor>("robust", [&](int) {
    if (!told) {
      fallback_started.set_value();
      told = true;
    }
    return true;
  });
  FallbackExtractor ex(std::move(primary), std::move(fallback), 5, true);
  ASSERT_TRUE(ex.analyze(numbered_frame(0)));
  const auto a = ex.analyze(numbered_frame(1));
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_TRUE(a->from_fallback);
  EXPECT_TRUE(overlapped);
}

TEST(Fallback, NoFaceInEitherGivesBothReasonsAndBadFramesReachNeither) {
  auto primary = std::make_unique<ScriptedExtractor>("fast", [](int) { return false; });
  auto fallback = std::make_unique<ScriptedExtractor>("robust", [](int f) { return f == 1; });
  ScriptedExtractor* p = primary.get();
  ScriptedExtractor* b = fallback.get();
  FallbackExtractor ex(std::move(primary), std::move(fallback), 30);
  auto none = ex.analyze(numbered_frame(0));
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().code, ErrorCode::no_face);
  EXPECT_NE(none.error().message.find("fast: no face: fast found none"), std::string::npos) << none.error().message;
  EXPECT_NE(none.error().message.find("robust: no face: robust found none"), std::string::npos) << none.error().message;
  EXPECT_FALSE(ex.on_fallback());
  // The fallback's face lost on the next frame: the primary is asked again at once.
  ASSERT_TRUE(ex.analyze(numbered_frame(1)));
  EXPECT_TRUE(ex.on_fallback());
  EXPECT_FALSE(ex.analyze(numbered_frame(2)));
  EXPECT_EQ(p->calls, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(b->calls, (std::vector<int>{0, 1, 2, 2}));
  // Frames that are not colour images: an error, and neither backend sees them.
  for (const cv::Mat& bad : {cv::Mat(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(0))}) {
    auto e = ex.analyze(bad);
    ASSERT_FALSE(e);
    EXPECT_EQ(e.error().code, ErrorCode::invalid_argument);
  }
  EXPECT_EQ(p->calls.size(), 3u);
  EXPECT_EQ(b->calls.size(), 4u);
}

// The real pair: a photograph's face the paper's steps cannot find (brow, socket and eye one
// dark object) is answered by dlib; the synthetic camera's frame by PFPE.
TEST(Fallback, PfpeAndDlibOnARealAndASyntheticFace) {
  auto ex = make_extractor("pfpe+dlib", false);
  ASSERT_TRUE(ex) << ex.error().message;
  EXPECT_EQ((*ex)->name(), "pfpe+dlib");
  const auto faces = crops_of("2007_007763.jpg");
  ASSERT_FALSE(faces.empty());
  PfpeExtractor pfpe(detection_only());
  ASSERT_FALSE(pfpe.analyze(faces[0].crop));
  const auto a = (*ex)->analyze(faces[0].crop);
  ASSERT_TRUE(a) << a.error().message;
  EXPECT_TRUE(a->from_fallback);
  ASSERT_TRUE(a->points.core_complete());
  EXPECT_LE(test::normalised_mean_error(a->points, faces[0].reference), 0.05);  // dlib on its own crop
  const cv::Mat synthetic =
      cv::imread(std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(synthetic.empty());
  const auto b = (*ex)->analyze(synthetic);
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_FALSE(b->from_fallback);
  EXPECT_TRUE(b->points.core_complete());
}

TEST(FaceSearchPacer, SearchesLessOftenWhileNoFaceIsThereAndEveryFrameOnceOneIs) {
  FaceSearchPacer pacer(4);
  std::string pattern;  // s: searched (no face), f: searched (face), .: passed over
  for (int frame = 0; frame < 30; ++frame) {
    if (!pacer.search_this_frame()) {
      pattern += '.';
      continue;
    }
    const bool face = frame >= 22;
    pattern += face ? 'f' : 's';
    pacer.searched(face);
  }
  // Three searches every frame, then gaps of 1, 2, 3, and 4 frames at most; the face (from
  // frame 22) found at the first search after it appeared, then every frame.
  EXPECT_EQ(pattern, "ssss.s..s...s....s....ffffffff");
  FaceSearchPacer every(0);
  for (int frame = 0; frame < 10; ++frame) {
    ASSERT_TRUE(every.search_this_frame());
    every.searched(false);
  }
}

// The shape predictor answers in any box: tracking alone would give a face that left the
// frame invented points until the next full detection (30 frames). The check every 5th
// frame answers no face within 5 frames, and keeps a face that stays.
TEST(Dlib, TrackingNoticesAFaceThatLeft) {
  const cv::Mat face = cv::imread(std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(face.empty());
  const cv::Mat wall(face.size(), CV_8UC3, cv::Scalar(150, 150, 150));
  for (const int verify : {5, 0}) {
    DlibSettings s;
    s.verify_interval = verify;
    auto dlib = DlibExtractor::create(s);
    ASSERT_TRUE(dlib) << dlib.error().message;
    for (int k = 0; k < 12; ++k) {
      auto a = (*dlib)->analyze(face);
      ASSERT_TRUE(a) << "frame " << k << ": " << a.error().message;
      EXPECT_EQ(a->tracked, k > 0);
    }
    int answered = 0;
    for (int k = 0; k < 10; ++k) answered += (*dlib)->analyze(wall) ? 1 : 0;
    if (verify == 5) EXPECT_LE(answered, 4) << "of 10 faceless frames";
    else EXPECT_EQ(answered, 10);  // what the check is for
  }
}

// A hint where the face is not (another backend's stale box) costs a look, never the face.
TEST(Dlib, AHintElsewhereStillFindsTheFace) {
  const cv::Mat face = cv::imread(std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(face.empty());
  auto dlib = DlibExtractor::create();
  ASSERT_TRUE(dlib) << dlib.error().message;
  const auto plain = (*dlib)->analyze(face);
  ASSERT_TRUE(plain);
  for (const cv::Rect& hint : {cv::Rect(0, 0, 120, 120), plain->face_box}) {
    (*dlib)->reset();
    (*dlib)->expect_face_near(hint);
    const auto a = (*dlib)->analyze(face);
    ASSERT_TRUE(a) << a.error().message;
    EXPECT_FALSE(a->tracked);
    EXPECT_LT(glm::length(a->points.at(FeaturePointId::nostril_l) - plain->points.at(FeaturePointId::nostril_l)), 3.0);
  }
}

TEST(Dlib, MissingOrBrokenModelIsAClearError) {
  DlibSettings s;
  s.model_path = "/nonexistent/model.dat";
  EXPECT_EQ(DlibExtractor::create(s).error().code, ErrorCode::not_found);
  const fs::path dir = temp_dir("dlib");
  s.model_path = (dir / "broken.dat").string();
  std::ofstream(s.model_path) << "not a model";
  EXPECT_EQ(DlibExtractor::create(s).error().code, ErrorCode::parse_error);
  fs::remove_all(dir);
}

TEST(OneEuro, StillSignalPassesAndJitterIsDamped) {
  OneEuroFilter f;
  for (int i = 0; i < 30; ++i) EXPECT_DOUBLE_EQ(f.filter(5.0, i / 30.0), 5.0);
  // Alternating jitter of +-1 around 5: the output moves much less.
  OneEuroFilter g;
  double max_dev = 0;
  for (int i = 0; i < 120; ++i) {
    const double y = g.filter(5.0 + (i % 2 ? 1.0 : -1.0), i / 30.0);
    if (i > 30) max_dev = std::max(max_dev, std::abs(y - 5.0));
  }
  EXPECT_LT(max_dev, 0.5);
}

TEST(OneEuro, FastMotionLagsLessWithBeta) {
  OneEuroSettings slow{1.0, 0.0, 1.0}, adaptive{1.0, 0.05, 1.0};
  OneEuroFilter a(slow), b(adaptive);
  double lag_a = 0, lag_b = 0;
  for (int i = 0; i < 30; ++i) {
    const double x = 20.0 * i;  // 600 px/s
    lag_a = x - a.filter(x, i / 30.0);
    lag_b = x - b.filter(x, i / 30.0);
  }
  EXPECT_GT(lag_a, 0);
  EXPECT_LT(lag_b, 0.25 * lag_a);
}

TEST(OneEuro, PointSetRestartsAMissingPoint) {
  PointSetFilter f;
  FeaturePointSet p;
  p.set(FeaturePointId::nostril_r, {100, 100});
  f.filter(p, 0.0);
  p.clear(FeaturePointId::nostril_r);
  EXPECT_FALSE(f.filter(p, 1 / 30.0).valid(FeaturePointId::nostril_r));
  p.set(FeaturePointId::nostril_r, {300, 300});
  // Back after a gap: no smoothing toward the old position.
  EXPECT_EQ(f.filter(p, 2 / 30.0).at(FeaturePointId::nostril_r), Vec2(300, 300));
}

TEST(Sources, ImageSpecsExpandSortedAndFailClearly) {
  const fs::path dir = temp_dir("images");
  const cv::Mat img(48, 64, CV_8UC3, cv::Scalar(10, 20, 30));
  cv::imwrite((dir / "b.png").string(), img);
  cv::imwrite((dir / "a.png").string(), img);
  std::ofstream(dir / "notes.txt") << "not an image";
  auto files = expand_image_spec(dir.string());
  ASSERT_TRUE(files);
  ASSERT_EQ(files->size(), 2u);
  EXPECT_EQ(fs::path((*files)[0]).filename(), "a.png");
  auto glob = expand_image_spec((dir / "b*.png").string());
  ASSERT_TRUE(glob);
  EXPECT_EQ(glob->size(), 1u);
  EXPECT_EQ(expand_image_spec((dir / "z*.png").string()).error().code, ErrorCode::not_found);
  EXPECT_EQ(expand_image_spec((dir / "*" / "x.png").string()).error().code, ErrorCode::invalid_argument);
  EXPECT_EQ(expand_image_spec("/nonexistent/dir").error().code, ErrorCode::not_found);
  EXPECT_EQ(expand_image_spec("").error().code, ErrorCode::invalid_argument);
  fs::remove_all(dir);
}

TEST(Sources, CorruptImageIsAnErrorForThatFrameOnly) {
  const fs::path dir = temp_dir("corrupt");
  cv::imwrite((dir / "1.png").string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3)));
  std::ofstream(dir / "2.png") << "\x89PNG broken";
  cv::imwrite((dir / "3.png").string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(9)));  // grey file: read as colour
  auto src = open_source("images:" + dir.string(), {});
  ASSERT_TRUE(src);
  auto f1 = (*src)->next();
  ASSERT_TRUE(f1);
  EXPECT_EQ(f1->name, "1.png");
  auto f2 = (*src)->next();
  ASSERT_FALSE(f2);
  EXPECT_EQ(f2.error().code, ErrorCode::io_error);
  auto f3 = (*src)->next();
  ASSERT_TRUE(f3);
  EXPECT_EQ(f3->bgr.channels(), 3);
  EXPECT_EQ((*src)->next().error().code, ErrorCode::end_of_stream);
  fs::remove_all(dir);
}

TEST(Sources, VideoFileToItsEnd) {
  const fs::path dir = temp_dir("video");
  const std::string path = (dir / "clip.avi").string();
  {
    cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25, {160, 120});
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 7; ++i) w.write(cv::Mat(120, 160, CV_8UC3, cv::Scalar(i * 30, 100, 200)));
  }
  auto src = open_source("file:" + path, {});
  ASSERT_TRUE(src) << src.error().message;
  int n = 0;
  std::int64_t last = -1;
  for (;;) {
    auto f = (*src)->next();
    if (!f) {
      EXPECT_EQ(f.error().code, ErrorCode::end_of_stream);
      break;
    }
    EXPECT_EQ(f->bgr.size(), cv::Size(160, 120));
    EXPECT_GT(f->timestamp_us, last);
    last = f->timestamp_us;
    ++n;
  }
  EXPECT_EQ(n, 7);
  // A file that is not a video.
  std::ofstream(dir / "junk.avi") << "junk";
  EXPECT_FALSE(open_source("file:" + (dir / "junk.avi").string(), {}));
  EXPECT_EQ(open_source("file:/nonexistent.avi", {}).error().code, ErrorCode::not_found);
  fs::remove_all(dir);
}

TEST(Sources, UnknownKindsAndMissingDevices) {
  EXPECT_EQ(open_source("webcam:0", {}).error().code, ErrorCode::parse_error);
  EXPECT_EQ(open_source("v4l2:/dev/video-none", {}).error().code, ErrorCode::not_found);
  SourceOptions bad;
  bad.pixel_format = "H264";
  EXPECT_EQ(open_source("v4l2:/dev/video-none", bad).error().code, ErrorCode::invalid_argument);
}

}  // namespace
}  // namespace mbasic::encoder
