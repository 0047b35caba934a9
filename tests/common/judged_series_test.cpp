#include "judged_series.hpp"

#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

namespace mbasic::testing {
namespace {

using P = FeaturePointId;

// A frontal face, eye distance 100 px: the outer eye corners at (100, 100) and (200, 100).
FeaturePointSet face(double mouth_open = 0.3, double lids = 0.1, double brow_lift = 0) {
  FeaturePointSet f;
  const auto put = [&](P id, double x, double y) { f.set(id, Vec2(x, y)); };
  put(P::eye_r_outer, 100, 100), put(P::eye_l_outer, 200, 100), put(P::eye_r_inner, 130, 100),
      put(P::eye_l_inner, 170, 100);
  put(P::lid_r_upper, 115, 100 - 50 * lids), put(P::lid_r_lower, 115, 100 + 50 * lids);
  put(P::lid_l_upper, 185, 100 - 50 * lids), put(P::lid_l_lower, 185, 100 + 50 * lids);
  for (const auto& [id, x] : {std::pair{P::brow_r_outer, 95.0},
                              {P::brow_r_mid, 115.0},
                              {P::brow_r_inner, 135.0},
                              {P::brow_l_outer, 205.0},
                              {P::brow_l_mid, 185.0},
                              {P::brow_l_inner, 165.0}})
    put(id, x, 75 - 100 * brow_lift);
  put(P::nostril_r, 140, 160), put(P::nostril_l, 160, 160);
  put(P::mouth_r, 125, 200), put(P::mouth_l, 175, 200);
  put(P::lip_upper_r, 140, 200 - 50 * mouth_open), put(P::lip_upper_l, 160, 200 - 50 * mouth_open);
  put(P::lip_lower_r, 140, 200 + 50 * mouth_open), put(P::lip_lower_l, 160, 200 + 50 * mouth_open);
  put(P::chin, 150, 260);
  return f;
}

// The same face turned by `angle` radians about (0, 0), scaled by `scale` and moved.
FeaturePointSet moved(const FeaturePointSet& f, double angle, double scale, Vec2 by) {
  FeaturePointSet out = f;
  for (auto& p : out.position)
    p = Vec2(scale * (std::cos(angle) * p.x - std::sin(angle) * p.y) + by.x,
             scale * (std::sin(angle) * p.x + std::cos(angle) * p.y) + by.y);
  return out;
}

TEST(FaceSignals, MeasureTheFaceOverTheEyeDistance) {
  const auto s = face_signals(face(0.3, 0.1, 0.05));
  EXPECT_NEAR(s[static_cast<int>(Signal::mouth_opening)], 0.3, 1e-12);
  EXPECT_NEAR(s[static_cast<int>(Signal::mouth_width)], 0.5, 1e-12);
  EXPECT_NEAR(s[static_cast<int>(Signal::brow_height)], 0.30, 1e-12);  // 25 px + 5 px above the eye line
  EXPECT_NEAR(s[static_cast<int>(Signal::lid_aperture)], 0.1, 1e-12);
  EXPECT_NEAR(s[static_cast<int>(Signal::roll)], 0.0, 1e-12);
  EXPECT_NEAR(s[static_cast<int>(Signal::yaw)], 0.0, 1e-12);
  // Turned in the image, scaled and moved: the same lengths, the roll is the turn.
  const auto t = face_signals(moved(face(0.3, 0.1, 0.05), 0.2, 1.7, Vec2(30, -20)));
  for (const Signal x : {Signal::mouth_opening, Signal::mouth_width, Signal::brow_height, Signal::lid_aperture})
    EXPECT_NEAR(t[static_cast<int>(x)], s[static_cast<int>(x)], 1e-9) << signal_name(x);
  EXPECT_NEAR(t[static_cast<int>(Signal::roll)], 0.2 * 180 / 3.14159265358979, 1e-9);
}

TEST(FaceSignals, EyeAlignedUndoesASimilarity) {
  const auto a = eye_aligned(face()), b = eye_aligned(moved(face(), -0.4, 0.6, Vec2(300, 10)));
  EXPECT_NEAR(a[static_cast<int>(P::eye_r_outer)].x, 0, 1e-12);
  EXPECT_NEAR(a[static_cast<int>(P::eye_l_outer)].x, 1, 1e-12);
  EXPECT_NEAR(a[static_cast<int>(P::eye_l_outer)].y, 0, 1e-12);
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    EXPECT_NEAR(a[k].x, b[k].x, 1e-9);
    EXPECT_NEAR(a[k].y, b[k].y, 1e-9);
  }
}

TEST(Dips, RunsUnderAShareOfTheMedianAtLeastSoLong) {
  const std::vector<int> frames = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  const std::vector<double> v = {1, 1, 0.5, 0.5, 1, 1, 0.4, 1, 1, 0.3, 0.3, 0.3};
  const auto two = dips(frames, v, 0.6, 2);
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two[0].first, 2);
  EXPECT_EQ(two[0].last, 3);
  EXPECT_EQ(two[1].first, 9);
  EXPECT_EQ(two[1].last, 11);
  EXPECT_EQ(dips(frames, v, 0.6, 1).size(), 3u);
}

// A display that copies the camera exactly, one that never moves but keeps the pose, and the
// events and drift: each figure says what the bench's docs say it does.
TEST(JudgedSeries, FiguresMeanWhatTheDocsSay) {
  JudgedSeries copy(25), shifted(25);
  for (int i = 0; i < 1000; ++i) {
    const bool blink = (i >= 100 && i < 104) || (i >= 500 && i < 503);  // two blinks on the camera
    const double mouth = 0.2 + 0.1 * std::sin(i * 0.05), brow = 0.02 * std::sin(i * 0.11);
    const FeaturePointSet cam = moved(face(mouth, blink ? 0.02 : 0.1, brow), 0.01 * std::sin(i * 0.03), 1, Vec2(0, 0));
    const FeaturePointSet still = moved(face(), 0.01 * std::sin(i * 0.03), 1, Vec2(0, 0));
    copy.add(i, cam, cam, &still, &cam);
    // The display: the mouth 0.05 more open after 30 s, the first blink shown, one false blink.
    const bool shown = (i >= 101 && i < 104) || (i >= 800 && i < 802);
    shifted.add(i, cam, face(mouth + (i >= 750 ? 0.05 : 0), shown ? 0.02 : 0.1, brow), nullptr, nullptr);
  }
  const auto c = copy.summary(), s = shifted.summary();
  EXPECT_EQ(c["frames_judged"], 1000);
  for (const char* name : {"mouth_opening", "brow_height", "lid_aperture", "roll"}) {
    EXPECT_NEAR(c["signals"][name]["display"]["r"].get<double>(), 1, 1e-9) << name;
    EXPECT_NEAR(c["signals"][name]["display"]["range_ratio"].get<double>(), 1, 1e-9) << name;
    EXPECT_NEAR(c["signals"][name]["ceiling"]["r"].get<double>(), 1, 1e-9) << name;
  }
  EXPECT_NEAR(c["signals"]["roll"]["pose_only"]["r"].get<double>(), 1, 1e-9) << "the pose-only display keeps the roll";
  EXPECT_EQ(c["deviation_median"]["display"].get<double>(), 0);
  EXPECT_GT(c["deviation_median"]["still_face"].get<double>(), 0.005);
  EXPECT_NEAR(c["deviation_median"]["pose_only"].get<double>(), c["deviation_median"]["still_face"].get<double>(), 1e-9)
      << "a still face turned with the head deviates as a still face";
  EXPECT_NEAR(c["deviation_gap_closed"].get<double>(), 1, 1e-9);
  EXPECT_EQ(c["blinks"]["camera_events"], 2);
  EXPECT_EQ(c["blinks"]["shown"], 2);
  EXPECT_EQ(c["blinks"]["false_rate"].get<double>(), 0);

  EXPECT_EQ(s["blinks"]["camera_events"], 2);
  EXPECT_EQ(s["blinks"]["shown"], 1);
  EXPECT_EQ(s["blinks"]["display_events"], 2);
  EXPECT_EQ(s["blinks"]["false_events"], 1);
  EXPECT_NEAR(s["blinks"]["false_rate"].get<double>(), 0.5, 1e-12);
  const auto& windows = s["mouth_drift"]["windows"];
  ASSERT_EQ(windows.size(), 2u);  // 1000 frames at 25 fps: 0-30 s and 30-40 s
  EXPECT_NEAR(windows[0]["median"].get<double>(), 0, 1e-9);
  EXPECT_NEAR(windows[1]["median"].get<double>(), 0.05, 1e-9);
  EXPECT_NEAR(s["mouth_drift"]["worst_window_median"].get<double>(), 0.05, 1e-9);
  EXPECT_FALSE(s["signals"]["mouth_opening"].contains("pose_only")) << "no pose-only frames, no figure";

  // A part: the figures of its frames only (the second blink alone; the drifted window).
  const auto late = shifted.summary(400);
  EXPECT_EQ(late["from_frame"], 400);
  EXPECT_EQ(late["frames_judged"], 600);
  EXPECT_EQ(late["blinks"]["camera_events"], 1);
  EXPECT_EQ(late["blinks"]["shown"], 0);
  EXPECT_EQ(shifted.summary(0, 399)["blinks"]["shown"], 1);

  const auto png = std::filesystem::temp_directory_path() / "judged_series_test.png";
  ASSERT_TRUE(copy.plot(png.string(), "test"));
  EXPECT_GT(std::filesystem::file_size(png), 1000u);
  std::filesystem::remove(png);
  EXPECT_FALSE(copy.plot("/nonexistent/dir/x.png", "test"));
  EXPECT_FALSE(JudgedSeries(25).plot(png.string(), "empty")) << "nothing to draw";
}

}  // namespace
}  // namespace mbasic::testing
