// --camera FILE and --hfov DEG: the intrinsics of a real camera, and the points undistorted.
#include "mbasic/encoder/camera_intrinsics.hpp"

#include <cmath>

#include <opencv2/calib3d.hpp>

namespace mbasic::encoder {

namespace {
constexpr double kMinHfovDeg = 20, kMaxHfovDeg = 170;
constexpr double kAspectTolerance = 0.01;
constexpr const char* kHowTo = " (docs/running.md, \"The camera's intrinsics\", says how to make one)";

bool finite_positive(double v) { return std::isfinite(v) && v > 0; }
}  // namespace

Result<CameraIntrinsics> load_camera_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    return make_error(ErrorCode::not_found, "--camera " + path.string() + ": no such file");
  const std::string where = "--camera " + path.string() + ": ";
  cv::FileStorage fs;
  try {
    if (!fs.open(path.string(), cv::FileStorage::READ))
      return make_error(ErrorCode::parse_error, where + "not an OpenCV calibration file" + kHowTo);
  } catch (const cv::Exception& e) {
    return make_error(ErrorCode::parse_error, where + "not an OpenCV calibration file (" + e.what() + ")" + kHowTo);
  }
  cv::Mat k, d;
  int width = 0, height = 0;
  try {
    fs["camera_matrix"] >> k;
    fs["distortion_coefficients"] >> d;
    if (!fs["image_width"].empty()) fs["image_width"] >> width;
    if (!fs["image_height"].empty()) fs["image_height"] >> height;
  } catch (const cv::Exception& e) {
    return make_error(ErrorCode::parse_error, where + "unreadable entries (" + e.what() + ")");
  }
  if (k.empty()) return make_error(ErrorCode::parse_error, where + "no camera_matrix" + kHowTo);
  if (k.rows != 3 || k.cols != 3 || k.channels() != 1)
    return make_error(ErrorCode::parse_error, where + "camera_matrix is not 3x3");
  k.convertTo(k, CV_64F);
  CameraIntrinsics c;
  c.fx = k.at<double>(0, 0), c.fy = k.at<double>(1, 1), c.cx = k.at<double>(0, 2), c.cy = k.at<double>(1, 2);
  if (!finite_positive(c.fx) || !finite_positive(c.fy) || !std::isfinite(c.cx) || !std::isfinite(c.cy))
    return make_error(ErrorCode::parse_error,
                      where + "camera_matrix needs positive, finite focal lengths and a finite principal point");
  if (!d.empty()) {
    d.convertTo(d, CV_64F);
    const auto n = d.total();
    if (d.channels() != 1 || (n != 4 && n != 5 && n != 8 && n != 12 && n != 14))
      return make_error(ErrorCode::parse_error,
                        where + "distortion_coefficients must be 4, 5, 8, 12 or 14 values, not " + std::to_string(n));
    for (std::size_t i = 0; i < n; ++i) {
      const double v = d.at<double>(static_cast<int>(i));
      if (!std::isfinite(v))
        return make_error(ErrorCode::parse_error, where + "a distortion coefficient is not finite");
      c.distortion.push_back(v);
    }
  }
  if (width < 0 || height < 0 || width > 16384 || height > 16384)
    return make_error(ErrorCode::parse_error, where + "image_width/image_height out of range");
  if (width > 0 && height > 0) c.size = {width, height};
  return c;
}

Result<CameraIntrinsics> intrinsics_from_hfov(double hfov_deg, cv::Size size) {
  if (!(hfov_deg >= kMinHfovDeg && hfov_deg <= kMaxHfovDeg))
    return make_error(ErrorCode::invalid_argument,
                      "--hfov " + std::to_string(hfov_deg) + ": a horizontal field of view in [20, 170] degrees");
  if (size.width <= 0 || size.height <= 0)
    return make_error(ErrorCode::invalid_argument, "--hfov: an empty frame size");
  CameraIntrinsics c;
  c.fx = c.fy = (size.width / 2.0) / std::tan(hfov_deg * CV_PI / 360.0);
  c.cx = size.width / 2.0, c.cy = size.height / 2.0;
  c.size = size;
  return c;
}

Result<CameraIntrinsics> intrinsics_for_frame(const CameraIntrinsics& c, cv::Size frame) {
  if (c.size.empty() || c.size == frame) return c;
  const double a = static_cast<double>(c.size.width) / c.size.height,
               b = static_cast<double>(frame.width) / frame.height;
  if (std::abs(a - b) > kAspectTolerance * a)
    return make_error(ErrorCode::invalid_argument,
                      "--camera: calibrated at " + std::to_string(c.size.width) + "x" + std::to_string(c.size.height) +
                          ", the frames are " + std::to_string(frame.width) + "x" + std::to_string(frame.height) +
                          " (another aspect ratio: calibrate at this size)");
  const double s = static_cast<double>(frame.width) / c.size.width;
  CameraIntrinsics out = c;
  // Pixel centres: x' + 0.5 = s (x + 0.5).
  out.fx *= s, out.fy *= s, out.cx = (c.cx + 0.5) * s - 0.5, out.cy = (c.cy + 0.5) * s - 0.5;
  out.size = frame;
  return out;
}

Result<PinholeCamera> pinhole_of(const CameraIntrinsics& c, cv::Size frame) {
  return PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, frame.width, frame.height);
}

FeaturePointSet undistort_points(const FeaturePointSet& points, const CameraIntrinsics& c) {
  if (c.distortion.empty()) return points;
  std::vector<cv::Point2d> in;
  std::vector<std::size_t> at;
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if ((points.valid_mask >> i) & 1u) in.emplace_back(points.position[i].x, points.position[i].y), at.push_back(i);
  if (in.empty()) return points;
  const cv::Matx33d k(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
  std::vector<cv::Point2d> out;
  cv::undistortPoints(in, out, k, c.distortion, cv::noArray(), k);
  FeaturePointSet r = points;
  for (std::size_t j = 0; j < at.size(); ++j) r.position[at[j]] = {out[j].x, out[j].y};
  return r;
}

}  // namespace mbasic::encoder
