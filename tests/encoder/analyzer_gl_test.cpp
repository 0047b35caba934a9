// The analyzers against the synthetic camera's ground truth (a real GL context renders the
// frames). The accuracy targets are mbasic-bench analyzer's; these bounds guard against
// regressions of what the extractors do today (docs/benchmarks.md has the figures).
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include <gtest/gtest.h>

#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"

namespace mbasic::encoder {
namespace {

// The paper's extractor was tuned on CGAL's head as the synthetic camera films it: these
// thresholds hold for that subject (mbasic-bench analyzer reports the other head too).
SyntheticCameraOptions tuned_camera() {
  SyntheticCameraOptions so;
  so.head = "cgal";
  return so;
}

struct Score {
  int frames = 0, answered = 0, points = 0;
  double sum = 0, max = 0;
};

// Scores the frames `keep` accepts (all by default) on the given points (the 22 by default).
Score run(FeatureExtractor& ex, const SyntheticCameraOptions& so, int frames,
          const std::function<bool(const GroundTruth&)>& keep = {}, std::span<const FeaturePointId> ids = {}) {
  auto cam = SyntheticCamera::create(so);
  EXPECT_TRUE(cam) << cam.error().message;
  Score s;
  if (!cam) return s;
  std::vector<FeaturePointId> scored(ids.begin(), ids.end());
  if (scored.empty())
    for (std::size_t k = 0; k < kCorePointCount; ++k) scored.push_back(static_cast<FeaturePointId>(k));
  for (int i = 0; i < frames; ++i) {
    auto f = (*cam)->next();
    EXPECT_TRUE(f);
    if (!f) return s;
    if (keep && !keep(f->truth)) continue;
    ++s.frames;
    auto a = ex.analyze(f->bgr);
    if (!a) {
      EXPECT_EQ(a.error().code, ErrorCode::no_face);
      continue;
    }
    ++s.answered;
    for (const auto id : scored) {
      if (!a->points.valid(id) || !f->truth.points.valid(id)) continue;
      const double e = glm::length(a->points.at(id) - f->truth.points.at(id));
      s.sum += e;
      s.max = std::max(s.max, e);
      ++s.points;
    }
  }
  return s;
}

TEST(AnalyzerGL, PfpeFollowsTheTalkingHead) {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "talk";
  PfpeExtractor pfpe;
  const Score s = run(pfpe, so, 30);
  EXPECT_GE(s.answered, 24);
  ASSERT_GT(s.points, 0);
  EXPECT_LT(s.sum / s.points, 5.0);
  EXPECT_LT(s.max, 30.0);
}

// The periodic re-detection looks only at a crop around the tracked face: its points must
// come back in frame coordinates (an offset crop would put them tens of pixels off).
TEST(AnalyzerGL, PeriodicRedetectionInACropKeepsFrameCoordinates) {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "talk";
  PfpeSettings ps;
  ps.redetect_interval = 10;
  PfpeExtractor pfpe(ps);
  const Score s = run(pfpe, so, 45);  // four re-detections
  EXPECT_EQ(s.answered, 45);
  ASSERT_GT(s.points, 0);
  EXPECT_LT(s.sum / s.points, 2.0);
  EXPECT_LT(s.max, 8.0);
}

// The same re-detections beside the tracking (the daemon's way): every frame is answered by
// the tracking search, as accurately, and the detections' features replace the track's.
TEST(AnalyzerGL, BackgroundRedetectionKeepsEveryFrameTracked) {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "talk";
  auto cam = SyntheticCamera::create(so);
  ASSERT_TRUE(cam) << cam.error().message;
  PfpeSettings ps;
  ps.redetect_interval = 10;
  ps.background_redetection = true;
  PfpeExtractor pfpe(ps);
  double sum = 0, max = 0;
  int points = 0;
  for (int i = 0; i < 45; ++i) {
    auto f = (*cam)->next();
    ASSERT_TRUE(f);
    auto a = pfpe.analyze(f->bgr);
    ASSERT_TRUE(a) << "frame " << i << ": " << a.error().message;
    EXPECT_EQ(a->tracked, i > 0) << "frame " << i;  // the re-detections are not this frame's answer
    for (std::size_t k = 0; k < kCorePointCount; ++k) {
      const double e = glm::length(a->points.position[k] - f->truth.points.position[k]);
      sum += e, max = std::max(max, e), ++points;
    }
  }
  EXPECT_LT(sum / points, 2.0);
  EXPECT_LT(max, 8.0);
  // Four were due (every tenth frame). The worker runs only when the CPU is otherwise idle,
  // so on a busy machine one may still be running when the next is due (the tracking goes
  // on; no second one starts): at least the first has answered once waited for.
  pfpe.wait_for_background_redetection();
  EXPECT_GE(pfpe.background_redetections(), 1u);
}

// A turned head (12 to 22 degrees of yaw): the near half of the mouth looks wider than the far
// half, and the far half is in shade. The mouth's points must still stand where the truth has
// them (with redness judged by chroma alone and the outline points placed from the corners'
// midpoint, the far corner was 15 px short and the outline points 3-6 px off). Beyond about
// 23 degrees the far nostril is lost, and with it the midline (docs/benchmarks.md).
TEST(AnalyzerGL, MouthPointsOfATurnedHeadStayOnTheLips) {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "head-turn";
  PfpeExtractor pfpe;
  auto turned = [](const GroundTruth& t) {
    double yaw = 0, pitch = 0, roll = 0;
    t.pose.to_euler_deg(yaw, pitch, roll);
    return std::abs(yaw) >= 12.0 && std::abs(yaw) <= 22.0;
  };
  constexpr std::array mouth = {FeaturePointId::mouth_r,     FeaturePointId::mouth_l,     FeaturePointId::lip_upper_r,
                                FeaturePointId::lip_upper_l, FeaturePointId::lip_lower_r, FeaturePointId::lip_lower_l};
  const Score s = run(pfpe, so, 80, turned, mouth);
  ASSERT_GT(s.frames, 12);
  EXPECT_GE(s.answered, s.frames / 2);
  ASSERT_GT(s.points, 0);
  std::printf("mouth points of a turned head: %.2f px mean over %d frames answered of %d\n", s.sum / s.points,
              s.answered, s.frames);
  EXPECT_LT(s.sum / s.points, 2.0);
}

// A brow's ends on its centre line: the brow is an arch, cut square at its ends, so in face
// coordinates its ends are slanted. Taking the extreme along the face axis and the mean height
// near it put every end about 1 px beyond and 1 px above the truth (1.5 px on the expressions);
// along the brow's own direction just inside the end it is 0.6 px.
TEST(AnalyzerGL, BrowEndsStayOnTheBrowsCentreLine) {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "expressions";
  PfpeExtractor pfpe;
  constexpr std::array ends = {FeaturePointId::brow_r_outer, FeaturePointId::brow_l_outer, FeaturePointId::brow_r_inner,
                               FeaturePointId::brow_l_inner};
  const Score s = run(pfpe, so, 60, {}, ends);
  EXPECT_GE(s.answered, 50);
  ASSERT_GT(s.points, 0);
  std::printf("brow ends: %.2f px mean, %.2f max over %d frames answered\n", s.sum / s.points, s.max, s.answered);
  EXPECT_LT(s.sum / s.points, 1.0);
}

// Seeds 2 and 4 of the cluttered background put a pale pink rectangle against the top of the
// head, within the paper's chroma tolerance of the skin: the face's region took it in and the
// paper's threshold found no brows on any frame (the pair could not even calibrate). A
// stricter tolerance, tried after the paper's fails, cuts the face free.
TEST(AnalyzerGL, FaceAgainstAFaceColouredBackground) {
  for (const std::uint32_t seed : {2u, 4u}) {
    SyntheticCameraOptions so = tuned_camera();
    so.script = "talk";
    so.seed = seed;
    so.cluttered_background = true;
    so.noise_sigma = 3;
    PfpeSettings ps;
    ps.tracking = false;  // every frame a full detection
    PfpeExtractor pfpe(ps);
    const Score s = run(pfpe, so, 6);
    EXPECT_EQ(s.answered, 6) << "seed " << seed;
    ASSERT_GT(s.points, 0) << "seed " << seed;
    EXPECT_LT(s.sum / s.points, 1.5) << "seed " << seed;
    EXPECT_LT(s.max, 5.0) << "seed " << seed;
  }
}

// A head turned 24-30 degrees shows its far side in shade, where the skin's chroma is lower
// (it scales with the light): judged by absolute chroma the far half was not face-coloured,
// the face's region stopped at the nose, and no frame had a face. Judged by chroma scaled to
// the face's luma, the far eye and brow are inside the face: 17 of the 25 frames answered at
// 2.7 px (the far eye, nostril and lip midline are the hard part), where it was 4 of 25.
// The head-turn script on the cluttered, noisy camera, and its frames turned at least so far.
SyntheticCameraOptions head_turn_camera() {
  SyntheticCameraOptions so = tuned_camera();
  so.script = "head-turn";
  so.cluttered_background = true;
  so.noise_sigma = 3;
  return so;
}
std::function<bool(const GroundTruth&)> yaw_beyond(double deg, bool either_way) {
  return [=](const GroundTruth& t) {
    double yaw = 0, pitch = 0, roll = 0;
    t.pose.to_euler_deg(yaw, pitch, roll);
    return (either_way ? std::abs(yaw) : yaw) >= deg;
  };
}

TEST(AnalyzerGL, FarSideOfATurnedHeadInShade) {
  PfpeExtractor pfpe;
  const Score s = run(pfpe, head_turn_camera(), 60, yaw_beyond(24.0, false));
  ASSERT_GT(s.frames, 10);
  std::printf("far side in shade: %d of %d frames answered, %.2f px mean\n", s.answered, s.frames,
              s.points ? s.sum / s.points : 0.0);
  EXPECT_GE(s.answered, s.frames * 3 / 5);
  ASSERT_GT(s.points, 0);
  EXPECT_LT(s.sum / s.points, 3.0);
}

// The lip outline points (O, P, Q, R) of a head turned 18-30 degrees lie symmetric about the
// face's midline, not each half's share of the mouth's width from it (4.9 px mean that way
// and with the far nostril of FarNostrilOfAHeadTurnedFar taken from a shade, which moves the
// midline; 3.2 px with the symmetric points alone, 1.6 with both).
TEST(AnalyzerGL, LipOutlineOfATurnedHeadAboutTheMidline) {
  PfpeExtractor pfpe;
  const FeaturePointId lips[] = {FeaturePointId::lip_upper_r, FeaturePointId::lip_upper_l, FeaturePointId::lip_lower_r,
                                 FeaturePointId::lip_lower_l};
  const Score s = run(pfpe, head_turn_camera(), 150, yaw_beyond(18.0, true), lips);
  std::printf("lip outline of a turned head: %d of %d frames answered, %.2f px mean\n", s.answered, s.frames,
              s.points ? s.sum / s.points : 0.0);
  ASSERT_GT(s.answered, 10);
  EXPECT_LT(s.sum / s.points, 2.5);
}

// The eyes' inner corners of a head turning +-30 degrees: the eye's object reaches them (the
// eyeball fills the opening), and an extension beyond it went on into the skin beside the
// nose of the turned head (1.04 px before, 0.65 after).
TEST(AnalyzerGL, InnerEyeCornersOfATurningHead) {
  PfpeExtractor pfpe;
  const FeaturePointId inner[] = {FeaturePointId::eye_r_inner, FeaturePointId::eye_l_inner};
  const Score s = run(pfpe, head_turn_camera(), 150, {}, inner);
  std::printf("inner eye corners of a turning head: %d of %d frames answered, %.2f px mean\n", s.answered, s.frames,
              s.points ? s.sum / s.points : 0.0);
  ASSERT_GT(s.answered, 100);
  EXPECT_LT(s.sum / s.points, 0.85);
}

// Turned 24-30 degrees, the far nostril is a thin dark crescent beside the nose wing, beyond
// the nostril search's usual window; a milder shade below the nose inside it is no nostril.
TEST(AnalyzerGL, FarNostrilOfAHeadTurnedFar) {
  PfpeExtractor pfpe;
  const FeaturePointId nostrils[] = {FeaturePointId::nostril_r, FeaturePointId::nostril_l};
  const Score s = run(pfpe, head_turn_camera(), 150, yaw_beyond(24.0, true), nostrils);
  std::printf("nostrils of a head turned far: %d of %d frames answered, %.2f px mean, %.1f px max\n", s.answered,
              s.frames, s.points ? s.sum / s.points : 0.0, s.max);
  ASSERT_GT(s.answered, 10);
  EXPECT_LT(s.sum / s.points, 2.0);
  EXPECT_LT(s.max, 6.0);
}

TEST(AnalyzerGL, DlibFindsTheSyntheticFace) {
  auto dlib_ex = DlibExtractor::create();
  ASSERT_TRUE(dlib_ex) << dlib_ex.error().message;
  SyntheticCameraOptions so = tuned_camera();
  so.script = "talk";
  const Score s = run(**dlib_ex, so, 5);
  EXPECT_EQ(s.answered, 5);
  ASSERT_GT(s.points, 0);
  EXPECT_LT(s.sum / s.points, 15.0);
}

// dlib checks the paper's assumptions it can tell from its answer, (a), (b) and (e), and
// says it did not check (c) and (d): its shape predictor places every point, seen or not.
TEST(AnalyzerGL, DlibReportsOnlyTheAssumptionsItChecks) {
  auto dlib_ex = DlibExtractor::create();
  ASSERT_TRUE(dlib_ex) << dlib_ex.error().message;
  SyntheticCameraOptions so = tuned_camera();
  so.script = "talk";
  auto cam = SyntheticCamera::create(so);
  ASSERT_TRUE(cam);
  auto f = (*cam)->next();
  ASSERT_TRUE(f);
  auto a = (*dlib_ex)->analyze(f->bgr);
  ASSERT_TRUE(a) << a.error().message;
  using AR = AssumptionReport;
  EXPECT_EQ(a->assumptions.checked, AR::kA | AR::kB | AR::kE);
  EXPECT_TRUE(a->assumptions.face_centred);
  EXPECT_TRUE(a->assumptions.axis_upright);
  EXPECT_LT(std::abs(a->assumptions.axis_angle_deg), 15.0);
  EXPECT_TRUE(a->assumptions.all());
  // A face moved off the centre is no longer centred (the image shifted by half its width).
  cv::Mat shifted = cv::Mat::zeros(f->bgr.size(), f->bgr.type());
  f->bgr(cv::Rect(0, 0, f->bgr.cols * 5 / 8, f->bgr.rows))
      .copyTo(shifted(cv::Rect(f->bgr.cols * 3 / 8, 0, f->bgr.cols * 5 / 8, f->bgr.rows)));
  (*dlib_ex)->reset();
  auto off = (*dlib_ex)->analyze(shifted);
  ASSERT_TRUE(off) << off.error().message;
  EXPECT_FALSE(off->assumptions.face_centred);
}

// pfpe+dlib as the daemon runs it (pfpe's detections beside dlib's answer, on a second
// thread) answers every frame of a turning head as the one-thread pair does, to the bit:
// the daemon's figures are the bench's.
TEST(AnalyzerGL, ConcurrentPfpeDlibAnswersAsTheSequentialPair) {
  const auto pair = [](bool concurrent) {
    PfpeSettings ps;
    ps.detect_when_track_lost = !concurrent;
    auto dlib_ex = DlibExtractor::create();
    EXPECT_TRUE(dlib_ex) << dlib_ex.error().message;
    return std::make_unique<FallbackExtractor>(std::make_unique<PfpeExtractor>(ps), std::move(*dlib_ex), 5, concurrent);
  };
  auto sequential = pair(false), concurrent = pair(true);
  SyntheticCameraOptions so = tuned_camera();
  so.script = "head-turn";
  so.cluttered_background = true;
  so.noise_sigma = 3;
  auto cam = SyntheticCamera::create(so);
  ASSERT_TRUE(cam) << cam.error().message;
  int by_dlib = 0, by_pfpe = 0;
  for (int i = 0; i < 150; ++i) {
    auto f = (*cam)->next();
    ASSERT_TRUE(f);
    const auto a = sequential->analyze(f->bgr), b = concurrent->analyze(f->bgr);
    ASSERT_EQ(a.ok(), b.ok()) << "frame " << i;
    if (!a) continue;
    EXPECT_EQ(a->from_fallback, b->from_fallback) << "frame " << i;
    (a->from_fallback ? by_dlib : by_pfpe) += 1;
    for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
      const auto id = static_cast<FeaturePointId>(k);
      ASSERT_EQ(a->points.valid(id), b->points.valid(id)) << "frame " << i;
      if (a->points.valid(id)) {
        EXPECT_EQ(a->points.at(id), b->points.at(id)) << "frame " << i << " point " << k;
      }
    }
  }
  EXPECT_GT(by_dlib, 0);  // the turn takes the face from pfpe: the concurrent path ran
  EXPECT_GT(by_pfpe, by_dlib);
}

TEST(AnalyzerGL, NoFaceWhenTheHeadIsOutOfView) {
  const auto script = std::filesystem::temp_directory_path() / ("mbasic-away-" + std::to_string(::getpid()) + ".json");
  std::ofstream(script)
      << R"({"format": "mbasic-script", "version": 1, "keys": [{"t": 0, "pose": {"x": 1400, "z": 600}}]})";
  SyntheticCameraOptions so = tuned_camera();
  so.script = script.string();
  so.cluttered_background = true;
  so.noise_sigma = 3;
  PfpeExtractor pfpe;
  EXPECT_EQ(run(pfpe, so, 5).answered, 0);
  auto dlib_ex = DlibExtractor::create();
  ASSERT_TRUE(dlib_ex);
  EXPECT_EQ(run(**dlib_ex, so, 3).answered, 0);
  std::filesystem::remove(script);
}

}  // namespace
}  // namespace mbasic::encoder
