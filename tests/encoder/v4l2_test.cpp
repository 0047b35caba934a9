// The V4L2 path through real open/ioctl/mmap/poll calls, answered by the LD_PRELOAD shim
// (tests/support/v4l2_shim.cpp) because this machine has no camera. ctest runs this binary
// with LD_PRELOAD set; without the shim it fails rather than skips.
#include <cstdlib>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/v4l2_source.hpp"

namespace mbasic::encoder {
namespace {

const std::string kFrame = std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png";

class V4l2 : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NE(std::getenv("LD_PRELOAD"), nullptr) << "run under the shim (ctest sets LD_PRELOAD)";
    ::setenv("MBASIC_SHIM_IMAGE", kFrame.c_str(), 1);
    ::unsetenv("MBASIC_SHIM_BUSY");
    ::unsetenv("MBASIC_SHIM_UNPLUG_AFTER");
    ::unsetenv("MBASIC_SHIM_FORMATS");
  }
};

TEST_F(V4l2, ListsFormatsAndSizes) {
  auto f = V4l2Source::list_formats("/dev/video0");
  ASSERT_TRUE(f) << f.error().message;
  ASSERT_EQ(f->size(), 2u);
  EXPECT_EQ((*f)[0].fourcc, "YUYV");
  EXPECT_EQ((*f)[1].fourcc, "MJPG");
  ASSERT_FALSE((*f)[0].sizes.empty());
  EXPECT_EQ((*f)[0].sizes[0], std::make_pair(640, 480));
}

void expect_frames_like_the_image(PixelFormat format) {
  V4l2Options o;
  o.pixel_format = format;
  auto cam = V4l2Source::open(o);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_EQ((*cam)->width(), 640);
  const cv::Mat want = cv::imread(kFrame, cv::IMREAD_COLOR);
  std::int64_t last = -1;
  for (int i = 0; i < 4; ++i) {
    auto f = (*cam)->next();
    ASSERT_TRUE(f) << f.error().message;
    ASSERT_EQ(f->bgr.size(), cv::Size(640, 480));
    EXPECT_GE(f->timestamp_us, last);  // the driver's timestamps
    last = f->timestamp_us;
    cv::Mat diff;
    cv::absdiff(f->bgr, want, diff);
    EXPECT_LT(cv::mean(diff)[0] + cv::mean(diff)[1] + cv::mean(diff)[2], 3 * 4.0);  // chroma subsampling, JPEG
  }
}

TEST_F(V4l2, StreamsYuyvAsBgr) { expect_frames_like_the_image(PixelFormat::yuyv); }
TEST_F(V4l2, StreamsMjpegAsBgr) { expect_frames_like_the_image(PixelFormat::mjpeg); }

TEST_F(V4l2, TheAnalyzerSeesTheFaceThroughTheCamera) {
  auto cam = V4l2Source::open({});
  ASSERT_TRUE(cam);
  PfpeExtractor pfpe;
  for (int i = 0; i < 3; ++i) {
    auto f = (*cam)->next();
    ASSERT_TRUE(f);
    auto a = pfpe.analyze(f->bgr);
    ASSERT_TRUE(a) << a.error().message;
    EXPECT_TRUE(a->points.core_complete());
  }
}

TEST_F(V4l2, MissingBusyAndUnsupported) {
  V4l2Options o;
  o.device = "/dev/video9";
  EXPECT_EQ(V4l2Source::open(o).error().code, ErrorCode::not_found);
  ::setenv("MBASIC_SHIM_BUSY", "1", 1);
  auto busy = V4l2Source::open({});
  ASSERT_FALSE(busy);
  EXPECT_EQ(busy.error().code, ErrorCode::unavailable);
  EXPECT_NE(busy.error().message.find("busy"), std::string::npos);
  ::unsetenv("MBASIC_SHIM_BUSY");
  // The same device opened twice: the second open is busy.
  auto first = V4l2Source::open({});
  ASSERT_TRUE(first);
  EXPECT_EQ(V4l2Source::open({}).error().code, ErrorCode::unavailable);
  first->reset();
  ::setenv("MBASIC_SHIM_FORMATS", "YUYV", 1);
  V4l2Options mj;
  mj.pixel_format = PixelFormat::mjpeg;
  auto unsupported = V4l2Source::open(mj);
  ASSERT_FALSE(unsupported);
  EXPECT_EQ(unsupported.error().code, ErrorCode::unsupported);
  EXPECT_NE(unsupported.error().message.find("offers: YUYV"), std::string::npos);
  o.device = "/dev/video0";
  o.width = 5;
  EXPECT_EQ(V4l2Source::open(o).error().code, ErrorCode::invalid_argument);
}

TEST_F(V4l2, UnpluggedMidStreamIsReportedAndReopened) {
  ::setenv("MBASIC_SHIM_UNPLUG_AFTER", "3", 1);
  ::setenv("MBASIC_SHIM_REPLUG_MS", "1200", 1);
  auto cam = V4l2Source::open({});
  ASSERT_TRUE(cam);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*cam)->next());
  ::unsetenv("MBASIC_SHIM_UNPLUG_AFTER");  // the camera that comes back stays
  auto gone = (*cam)->next();
  ASSERT_FALSE(gone);
  EXPECT_EQ(gone.error().code, ErrorCode::unavailable);
  EXPECT_NE(gone.error().message.find("unplugged"), std::string::npos);
  // Until it is back, every call says so, and waits for the next reopen attempt (one a
  // second): a caller that loops on next() without sleeping does not spin.
  const auto t0 = std::chrono::steady_clock::now();
  int errors = 0;
  for (;;) {
    auto f = (*cam)->next();
    if (f) break;
    EXPECT_EQ(f.error().code, ErrorCode::unavailable);
    ++errors;
    ASSERT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(8)) << "never reopened";
  }
  EXPECT_GE(errors, 1);  // the device is absent for 1.2 s: the attempt at 1 s fails
  EXPECT_LE(errors, 3);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(1200));
  EXPECT_EQ((*cam)->reopen_count(), 1u);
  EXPECT_TRUE((*cam)->next());
}

}  // namespace
}  // namespace mbasic::encoder
