// The eyes from MediaPipe's iris landmark model: the crop about an eye and the lids from the
// model's contour (the pure parts; the extractor runs the model, extractor.cpp).
#include <algorithm>
#include <cmath>

#include "mbasic/encoder/mesh.hpp"

namespace mbasic::encoder {

cv::Matx23d eye_crop(cv::Point2f a, cv::Point2f b, bool mirror) {
  const cv::Point2f c = (a + b) * 0.5f;
  const double side = std::max(1.0, static_cast<double>(kEyeCropScale) * std::hypot(b.x - a.x, b.y - a.y));
  const double s = kEyeInput / side;
  // x' = s (x - c.x) + kEyeInput / 2, mirrored: kEyeInput / 2 - s (x - c.x).
  const double sx = mirror ? -s : s;
  return cv::Matx23d(sx, 0, kEyeInput / 2.0 - sx * c.x, 0, s, kEyeInput / 2.0 - s * c.y);
}

std::optional<std::pair<cv::Point2f, cv::Point2f>> lids_from_contour(std::span<const cv::Point2f> contour,
                                                                     cv::Point2f a, cv::Point2f b) {
  const float len = std::hypot(b.x - a.x, b.y - a.y);
  if (contour.size() != kEyeContourPoints || !(len > 0.0f)) return std::nullopt;
  const cv::Point2f u = (b - a) / len, v(-u.y, u.x);  // along the eye; across it
  const float mid = 0.5f * len;
  // The model's order: 0-8 the lower lid from corner to corner, 9-15 the upper from beside 0
  // to beside 8. Each lid's crossing of the middle, across the corners' line.
  auto crossing = [&](std::span<const int> chain) -> std::optional<float> {
    for (std::size_t i = 0; i + 1 < chain.size(); ++i) {
      const cv::Point2f p = contour[static_cast<std::size_t>(chain[i])] - a;
      const cv::Point2f q = contour[static_cast<std::size_t>(chain[i + 1])] - a;
      const float ps = p.dot(u), qs = q.dot(u);
      if ((ps - mid) * (qs - mid) > 0.0f || ps == qs) continue;
      const float t = (mid - ps) / (qs - ps);
      return p.dot(v) + t * (q.dot(v) - p.dot(v));
    }
    return std::nullopt;
  };
  static constexpr int kLower[] = {0, 1, 2, 3, 4, 5, 6, 7, 8};
  static constexpr int kUpper[] = {0, 9, 10, 11, 12, 13, 14, 15, 8};
  const auto down = crossing(kLower), up = crossing(kUpper);
  if (!up || !down || !std::isfinite(*up) || !std::isfinite(*down)) return std::nullopt;
  const cv::Point2f m = a + u * mid;
  return std::pair{m + v * *up, m + v * *down};
}

LidOffsets lid_offsets(cv::Point2f upper, cv::Point2f lower, cv::Point2f a, cv::Point2f b) {
  const float len = std::hypot(b.x - a.x, b.y - a.y);
  if (!(len > 0.0f)) return {};
  const cv::Point2f u = (b - a) / len, v(-u.y, u.x), m = (a + b) * 0.5f;
  return {(upper - m).dot(v) / len, (lower - m).dot(v) / len};
}

std::pair<cv::Point2f, cv::Point2f> lids_at(const LidOffsets& o, cv::Point2f a, cv::Point2f b) {
  const cv::Point2f d = b - a, v(-d.y, d.x), m = (a + b) * 0.5f;  // v: across, the corners' length
  return {m + v * o.upper, m + v * o.lower};
}

cv::Point2f eye_place(cv::Point2f p, cv::Point2f a, cv::Point2f b) {
  const cv::Point2f d = b - a, m = (a + b) * 0.5f;
  const float len2 = d.dot(d);
  if (!(len2 > 0.0f)) return {};
  const cv::Point2f v(-d.y, d.x);
  return {(p - m).dot(d) / len2, (p - m).dot(v) / len2};
}

cv::Point2f at_eye_place(cv::Point2f place, cv::Point2f a, cv::Point2f b) {
  const cv::Point2f d = b - a, v(-d.y, d.x), m = (a + b) * 0.5f;
  return m + d * place.x + v * place.y;
}

}  // namespace mbasic::encoder
