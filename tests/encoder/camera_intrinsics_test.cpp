// --camera FILE and --hfov: OpenCV's calibration files read and checked, a calibration scaled
// to the frames, the points undistorted (against cv::projectPoints's distortion).
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "mbasic/encoder/camera_intrinsics.hpp"
#include "mbasic/encoder/command_line.hpp"

namespace mbasic::encoder {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("mbasic-intrinsics-test-" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

// A file as OpenCV's calibration sample writes it.
void write_calibration(const fs::path& file, const cv::Mat& k, const cv::Mat& d, int w = 1280, int h = 720) {
  cv::FileStorage fs(file.string(), cv::FileStorage::WRITE);
  fs << "image_width" << w << "image_height" << h;
  if (!k.empty()) fs << "camera_matrix" << k;
  if (!d.empty()) fs << "distortion_coefficients" << d;
}

const cv::Mat kK = (cv::Mat_<double>(3, 3) << 900, 0, 640, 0, 905, 360, 0, 0, 1);
const cv::Mat kD = (cv::Mat_<double>(5, 1) << -0.3, 0.12, 0.001, -0.002, 0.0);

TEST(CameraFile, ReadsOpenCvsCalibrationFiles) {
  TempDir t;
  for (const char* ext : {".yml", ".xml", ".json"}) {
    const auto f = t.path / (std::string("cam") + ext);
    write_calibration(f, kK, kD);
    auto c = load_camera_file(f);
    ASSERT_TRUE(c) << ext << ": " << c.error().message;
    EXPECT_EQ(c->fx, 900);
    EXPECT_EQ(c->fy, 905);
    EXPECT_EQ(c->cx, 640);
    EXPECT_EQ(c->cy, 360);
    EXPECT_EQ(c->distortion.size(), 5u);
    EXPECT_EQ(c->size, cv::Size(1280, 720));
  }
}

TEST(CameraFile, BadFilesAreClearErrors) {
  TempDir t;
  EXPECT_EQ(load_camera_file(t.path / "none.yml").error().code, ErrorCode::not_found);
  std::ofstream(t.path / "junk.yml") << "\x01\x02 not yaml {{{";
  EXPECT_EQ(load_camera_file(t.path / "junk.yml").error().code, ErrorCode::parse_error);
  write_calibration(t.path / "nomatrix.yml", cv::Mat(), kD);
  auto no_matrix = load_camera_file(t.path / "nomatrix.yml");
  ASSERT_FALSE(no_matrix);
  EXPECT_NE(no_matrix.error().message.find("no camera_matrix"), std::string::npos);
  EXPECT_NE(no_matrix.error().message.find("nomatrix.yml"), std::string::npos);
  write_calibration(t.path / "shape.yml", cv::Mat::eye(2, 3, CV_64F), kD);
  EXPECT_EQ(load_camera_file(t.path / "shape.yml").error().code, ErrorCode::parse_error);
  write_calibration(t.path / "focal.yml", (cv::Mat_<double>(3, 3) << -1, 0, 1, 0, 1, 1, 0, 0, 1), kD);
  EXPECT_EQ(load_camera_file(t.path / "focal.yml").error().code, ErrorCode::parse_error);
  write_calibration(t.path / "dist.yml", kK, cv::Mat::zeros(3, 1, CV_64F));
  EXPECT_EQ(load_camera_file(t.path / "dist.yml").error().code, ErrorCode::parse_error);
  write_calibration(t.path / "nodist.yml", kK, cv::Mat());
  auto no_dist = load_camera_file(t.path / "nodist.yml");
  ASSERT_TRUE(no_dist);
  EXPECT_TRUE(no_dist->distortion.empty());
}

TEST(CameraIntrinsics, FieldOfViewAndScaling) {
  auto c = intrinsics_from_hfov(90, {640, 480});
  ASSERT_TRUE(c);
  EXPECT_NEAR(c->fx, 320, 1e-9);
  EXPECT_NEAR(c->cy, 240, 1e-9);
  EXPECT_FALSE(intrinsics_from_hfov(10, {640, 480}));
  EXPECT_FALSE(intrinsics_from_hfov(std::nan(""), {640, 480}));
  CameraIntrinsics k{900, 900, 639.5, 359.5, {}, {1280, 720}};
  auto half = intrinsics_for_frame(k, {640, 360});
  ASSERT_TRUE(half);
  EXPECT_NEAR(half->fx, 450, 1e-9);
  EXPECT_NEAR(half->cx, 319.5, 1e-9);                 // the centre stays the centre
  EXPECT_FALSE(intrinsics_for_frame(k, {640, 480}));  // another aspect ratio
  auto pin = pinhole_of(*half, {640, 360});
  ASSERT_TRUE(pin);
  EXPECT_EQ(pin->fx(), 450);
}

TEST(CameraIntrinsics, UndistortedPointsAreThePinholeProjection) {
  TempDir t;
  write_calibration(t.path / "cam.yml", kK, kD);
  auto c = load_camera_file(t.path / "cam.yml");
  ASSERT_TRUE(c);
  // Points of a face-sized patch off-centre, seen through the distorting lens.
  std::vector<cv::Point3d> world;
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    world.emplace_back(-150 + 12.0 * static_cast<double>(i), -60 + 5.0 * static_cast<double>(i % 7), 600);
  std::vector<cv::Point2d> ideal, seen;
  cv::projectPoints(world, cv::Vec3d(), cv::Vec3d(), kK, cv::noArray(), ideal);
  cv::projectPoints(world, cv::Vec3d(), cv::Vec3d(), kK, kD, seen);
  FeaturePointSet p;
  for (std::size_t i = 0; i < kFeaturePointCount; ++i) p.set(static_cast<FeaturePointId>(i), {seen[i].x, seen[i].y});
  p.clear(FeaturePointId::chin);
  const auto u = undistort_points(p, *c);
  EXPECT_EQ(u.valid_mask, p.valid_mask);
  double moved = 0;
  for (std::size_t i = 0; i + 1 < kFeaturePointCount; ++i) {
    EXPECT_NEAR(u.position[i].x, ideal[i].x, 0.05) << i;
    EXPECT_NEAR(u.position[i].y, ideal[i].y, 0.05) << i;
    moved = std::max(moved, std::abs(seen[i].x - ideal[i].x));
  }
  EXPECT_GT(moved, 3.0);  // the lens moved them: the test measures something
  c->distortion.clear();
  EXPECT_EQ(undistort_points(p, *c).position, p.position);
}

TEST(EncoderCommandLine, CameraAndFieldOfView) {
  auto both = parse_command_line({"--source", "v4l2:/dev/video0", "--camera", "c.yml", "--hfov", "70"});
  EXPECT_FALSE(both);
  auto synthetic = parse_command_line({"--camera", "c.yml"});
  ASSERT_FALSE(synthetic);
  EXPECT_NE(synthetic.error().message.find("synthetic"), std::string::npos);
  EXPECT_FALSE(parse_command_line({"--source", "v4l2:/dev/video0", "--hfov", "5"}));
  EXPECT_FALSE(parse_command_line({"--source", "v4l2:/dev/video0", "--hfov", "70", "--analyze"}));
  auto ok = parse_command_line({"--source", "v4l2:/dev/video0", "--hfov", "70"});
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_EQ(ok->options.hfov_deg, 70);
  EXPECT_EQ(ok->options.extractor, "mesh");  // auto on a camera
}

}  // namespace
}  // namespace mbasic::encoder
