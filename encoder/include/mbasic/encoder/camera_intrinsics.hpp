#pragma once
// A real camera's intrinsics: OpenCV's calibration file (--camera FILE: camera_matrix and
// distortion_coefficients as cv::FileStorage writes them, e.g. OpenCV's calibration sample),
// or a quick horizontal field of view (--hfov DEG). The pose, the depth and the inversion read
// the focal length; the points are undistorted before they are sent, so the session's
// calibration (fx, fy, cx, cy) describes an ideal pinhole camera.

#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::encoder {

struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<double> distortion;  // OpenCV's order (k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]]); empty: none
  cv::Size size;                   // the calibration's image size; empty: unknown (any frame size)
};

// Reads an OpenCV calibration file (YAML, XML or JSON). not_found: no such file; parse_error:
// not a FileStorage file, no camera_matrix, a matrix that is not 3x3 with positive focal
// lengths, distortion coefficients not 4, 5, 8, 12 or 14 finite values.
Result<CameraIntrinsics> load_camera_file(const std::filesystem::path& path);

// A pinhole camera of this horizontal field of view (degrees, in [20, 170]) for frames of
// `size`: fx = fy = (width / 2) / tan(hfov / 2), the principal point at the centre.
Result<CameraIntrinsics> intrinsics_from_hfov(double hfov_deg, cv::Size size);

// The intrinsics for frames of `frame` size: a calibration made at another size of the same
// aspect ratio is scaled (invalid_argument when the aspect differs by more than 1%).
Result<CameraIntrinsics> intrinsics_for_frame(const CameraIntrinsics& c, cv::Size frame);

// The session's camera: the ideal pinhole of the intrinsics.
Result<PinholeCamera> pinhole_of(const CameraIntrinsics& c, cv::Size frame);

// The points where an ideal pinhole camera of the same fx, fy, cx, cy would see them
// (cv::undistortPoints); points without distortion coefficients are returned unchanged.
FeaturePointSet undistort_points(const FeaturePointSet& points, const CameraIntrinsics& c);

}  // namespace mbasic::encoder
