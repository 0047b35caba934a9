#include "dlib_judge.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::testing {
namespace {

const std::string kPhoto = "/usr/share/doc/libdlib19.1/examples/faces/Tom_Cruise_avp_2014_4.jpg";

// The judge's points are dlib's own, before dlib rounds them: within half a pixel of the
// detector's rounded answer on each axis, and most of them not whole numbers.
TEST(DlibJudge, KeepsDlibsAnswerAtSubPixelPrecision) {
  const cv::Mat photo = cv::imread(kPhoto, cv::IMREAD_COLOR);
  ASSERT_FALSE(photo.empty()) << kPhoto;
  auto judge = DlibJudge::create();
  ASSERT_TRUE(judge) << judge.error().message;
  auto seen = judge->judge(photo);
  ASSERT_TRUE(seen) << seen.error().message;
  ASSERT_TRUE(*seen);
  auto dlib = encoder::DlibExtractor::create();
  ASSERT_TRUE(dlib);
  auto all = (*dlib)->detect_all(photo);
  ASSERT_TRUE(all);
  ASSERT_EQ(all->size(), 1u);
  int fractional = 0;
  for (std::size_t i = 0; i < 68; ++i) {
    EXPECT_LE(std::abs((*seen)->landmarks[i].x - (*all)[0].landmarks[i].x), 0.5 + 1e-9) << i;
    EXPECT_LE(std::abs((*seen)->landmarks[i].y - (*all)[0].landmarks[i].y), 0.5 + 1e-9) << i;
    fractional += (*seen)->landmarks[i].x != std::round((*seen)->landmarks[i].x);
  }
  EXPECT_GT(fractional, 60);
  EXPECT_TRUE((*seen)->points.core_complete());
  // The next frame: found again near the last face (in a crop, whose detector box may sit a
  // pyramid step away), the 22 points within 3% of the eye distance (the jaw line moves more).
  auto again = judge->judge(photo);
  ASSERT_TRUE(again && *again);
  const double eyes = std::hypot((*seen)->landmarks[45].x - (*seen)->landmarks[36].x,
                                 (*seen)->landmarks[45].y - (*seen)->landmarks[36].y);
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    EXPECT_LE(std::hypot((*again)->points.position[i].x - (*seen)->points.position[i].x,
                         (*again)->points.position[i].y - (*seen)->points.position[i].y),
              0.03 * eyes)
        << i;
}

TEST(DlibJudge, NoFaceIsNoneAndBadInputIsAnError) {
  auto judge = DlibJudge::create();
  ASSERT_TRUE(judge);
  auto none = judge->judge(cv::Mat(240, 320, CV_8UC3, cv::Scalar(90, 90, 90)));
  ASSERT_TRUE(none);
  EXPECT_FALSE(*none);
  EXPECT_FALSE(judge->judge(cv::Mat(240, 320, CV_8UC1, cv::Scalar(90))));
  EXPECT_FALSE(judge->judge(cv::Mat()));
}

TEST(DlibJudge, AModelThatIsNotThereOrNotAPredictorIsRefused) {
  auto missing = DlibJudge::create("/nonexistent/model.dat");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::not_found);
  const auto junk = std::filesystem::temp_directory_path() / "dlib_judge_test_junk.dat";
  std::ofstream(junk) << "not a shape predictor";
  auto bad = DlibJudge::create(junk.string());
  std::filesystem::remove(junk);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::invalid_argument);
}

}  // namespace
}  // namespace mbasic::testing
