// The mesh's crops: a square of the frame, turned so the eyes are level, as an affine map.
#include <algorithm>
#include <cmath>
#include <limits>

#include "mbasic/encoder/mesh.hpp"

namespace mbasic::encoder {

namespace {
// The mesh's eye corners (subject's right outer, left outer): MediaPipe's landmark-to-rect
// rotation uses these two.
constexpr int kRightEyeOuter = 33, kLeftEyeOuter = 263;
}  // namespace

cv::Matx23d crop_from_frame(const Crop& crop, int n) {
  // Crop pixel q = s * R(-angle) * (p - centre) + n / 2: turning the frame back by the face's
  // angle levels the eyes.
  const double s = static_cast<double>(n) / crop.size;
  const double c = std::cos(crop.angle), si = std::sin(crop.angle);
  const double a00 = s * c, a01 = s * si, a10 = -s * si, a11 = s * c;
  const double half = n / 2.0;
  return {a00, a01, half - (a00 * crop.centre.x + a01 * crop.centre.y),  //
          a10, a11, half - (a10 * crop.centre.x + a11 * crop.centre.y)};
}

cv::Matx23d frame_from_crop(const Crop& crop, int n) {
  const double s = crop.size / static_cast<double>(n);
  const double c = std::cos(crop.angle), si = std::sin(crop.angle);
  const double a00 = s * c, a01 = -s * si, a10 = s * si, a11 = s * c;
  const double half = n / 2.0;
  return {a00, a01, crop.centre.x - (a00 + a01) * half,  //
          a10, a11, crop.centre.y - (a10 + a11) * half};
}

float eye_line_angle(cv::Point2f subject_right_eye, cv::Point2f subject_left_eye) noexcept {
  return std::atan2(subject_left_eye.y - subject_right_eye.y, subject_left_eye.x - subject_right_eye.x);
}

Crop crop_from_detection(const FaceDetection& d, float scale) {
  Crop c;
  c.centre = {d.box.x + d.box.width / 2, d.box.y + d.box.height / 2};
  c.size = std::max(d.box.width, d.box.height) * scale;
  c.angle = eye_line_angle(d.keypoints[0], d.keypoints[1]);
  return c;
}

Crop crop_from_mesh(std::span<const cv::Point3f> mesh, float scale) {
  Crop c;
  if (mesh.size() < static_cast<std::size_t>(kMeshPointCount)) return c;
  const cv::Point3f& r = mesh[kRightEyeOuter];
  const cv::Point3f& l = mesh[kLeftEyeOuter];
  c.angle = eye_line_angle({r.x, r.y}, {l.x, l.y});
  // The extent in the levelled frame: rotate every point by -angle about the origin.
  const float co = std::cos(c.angle), si = std::sin(c.angle);
  float lo_u = std::numeric_limits<float>::max(), hi_u = -lo_u, lo_v = lo_u, hi_v = -lo_u;
  for (const auto& p : mesh) {
    const float u = co * p.x + si * p.y, v = -si * p.x + co * p.y;
    lo_u = std::min(lo_u, u), hi_u = std::max(hi_u, u);
    lo_v = std::min(lo_v, v), hi_v = std::max(hi_v, v);
  }
  const float mu = (lo_u + hi_u) / 2, mv = (lo_v + hi_v) / 2;
  c.centre = {co * mu - si * mv, si * mu + co * mv};
  c.size = std::max(hi_u - lo_u, hi_v - lo_v) * scale;
  return c;
}

}  // namespace mbasic::encoder
