// PFPE: connected objects, face coordinates and row profiles (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

// How unlike two objects are in size: the larger area over the smaller (>= 1).
double area_ratio(const Blob& a, const Blob& b) {
  return std::max(a.area(), b.area()) / static_cast<double>(std::max(1, std::min(a.area(), b.area())));
}

// A blob's centroid from its pixels (the box is the caller's).
void summarise(Blob& b) {
  double sx = 0, sy = 0;
  for (const auto& p : b.pixels) {
    sx += p.x;
    sy += p.y;
  }
  const double n_px = static_cast<double>(b.pixels.size());
  b.centroid = {sx / n_px, sy / n_px};
}

// Connected components of a binary mask (in rect's coordinates) as blobs in image coordinates.
std::vector<Blob> blobs_of(const cv::Mat& mask, const cv::Point& offset, int min_area) {
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  std::vector<Blob> out;
  std::vector<int> slot(static_cast<std::size_t>(n), -1);
  for (int k = 1; k < n; ++k) {
    if (stats.at<int>(k, cv::CC_STAT_AREA) < min_area) continue;
    slot[static_cast<std::size_t>(k)] = static_cast<int>(out.size());
    Blob b;
    b.box = cv::Rect(stats.at<int>(k, cv::CC_STAT_LEFT) + offset.x, stats.at<int>(k, cv::CC_STAT_TOP) + offset.y,
                     stats.at<int>(k, cv::CC_STAT_WIDTH), stats.at<int>(k, cv::CC_STAT_HEIGHT));
    b.pixels.reserve(static_cast<std::size_t>(stats.at<int>(k, cv::CC_STAT_AREA)));
    out.push_back(std::move(b));
  }
  for (int yy = 0; yy < labels.rows; ++yy) {
    const int* row = labels.ptr<int>(yy);
    for (int xx = 0; xx < labels.cols; ++xx) {
      const int s = row[xx] > 0 ? slot[static_cast<std::size_t>(row[xx])] : -1;
      if (s >= 0) out[static_cast<std::size_t>(s)].pixels.emplace_back(xx + offset.x, yy + offset.y);
    }
  }
  for (auto& b : out) summarise(b);
  return out;
}

// Fills the holes of a binary mask (everything not reachable from the border).
void fill_holes(cv::Mat& mask) {
  cv::Mat padded;
  cv::copyMakeBorder(mask, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, 0);
  cv::Mat outside = padded.clone();
  cv::floodFill(outside, cv::Point(0, 0), 255);
  // Holes: neither the region nor reachable from outside.
  cv::Mat holes = ~outside;
  mask |= holes(cv::Rect(1, 1, mask.cols, mask.rows));
}

Extent extent_of(const Blob& b, const FaceFrame& f) {
  Extent e;
  for (const auto& p : b.pixels) {
    const auto q = f.to_face(cv::Point2d(p));
    e.s_min = std::min(e.s_min, q.x);
    e.s_max = std::max(e.s_max, q.x);
    e.t_min = std::min(e.t_min, q.y);
    e.t_max = std::max(e.t_max, q.y);
  }
  return e;
}

// Pixels in face coordinates.
std::vector<cv::Point2d> face_coords(const Blob& b, const FaceFrame& f) {
  std::vector<cv::Point2d> q;
  q.reserve(b.pixels.size());
  for (const auto& p : b.pixels) q.push_back(f.to_face(cv::Point2d(p)));
  return q;
}

// Darkness-weighted centroid: sub-pixel, and the darkest part counts most.
cv::Point2d dark_centroid(const Blob& b, const cv::Mat& luma, double face_luma) {
  double sx = 0, sy = 0, sw = 0;
  for (const auto& p : b.pixels) {
    const double w = std::max(1.0, face_luma - luma.at<std::uint8_t>(p));
    sx += w * p.x;
    sy += w * p.y;
    sw += w;
  }
  return {sx / sw, sy / sw};
}

cv::Rect grow(const cv::Rect& r, int m, const cv::Size& bounds) {
  return cv::Rect(r.x - m, r.y - m, r.width + 2 * m, r.height + 2 * m) & cv::Rect(cv::Point(0, 0), bounds);
}

// The window of face coordinates [s0, s1] x [t0, t1] as an image rectangle.
cv::Rect window_rect(const FaceFrame& f, double s0, double s1, double t0, double t1, const cv::Size& bounds) {
  std::vector<cv::Point2f> c;
  for (double s : {s0, s1})
    for (double t : {t0, t1}) {
      const auto p = f.to_image({s, t});
      c.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
    }
  return cv::boundingRect(c) & cv::Rect(cv::Point(0, 0), bounds);
}

bool inside(const cv::Point2d& q, double s0, double s1, double t0, double t1) {
  return q.x >= s0 && q.x <= s1 && q.y >= t0 && q.y <= t1;
}

Dip deepest_dip(const std::vector<double>& profile) {
  Dip dip;
  for (std::size_t j = 1; j + 1 < profile.size(); ++j) {
    if (profile[j] > profile[j - 1] || profile[j] > profile[j + 1]) continue;
    const auto at = profile.begin() + static_cast<std::ptrdiff_t>(j);
    const double dj =
        std::min(*std::max_element(profile.begin(), at), *std::max_element(at + 1, profile.end())) - profile[j];
    if (dj > dip.depth) dip.depth = dj, dip.at = j;
  }
  return dip;
}

// Per row t0, t0 + 1, .. t1 of face coordinates, the median luma over s0 .. s1 (1-px steps,
// pixels outside the image left out); none when a row has fewer than `min_samples`.
std::optional<std::vector<double>> median_row_profile(const cv::Mat& ycrcb, const FaceFrame& f, double s0, double s1,
                                                      double t0, double t1, std::size_t min_samples) {
  const cv::Rect image(cv::Point(0, 0), ycrcb.size());
  std::vector<double> profile;
  std::vector<int> row;
  for (double t = t0; t <= t1; t += 1.0) {
    row.clear();
    for (double s = s0; s <= s1; s += 1.0)
      if (const cv::Point p(f.to_image({s, t})); image.contains(p)) row.push_back(ycrcb.at<cv::Vec3b>(p)[0]);
    if (row.size() < min_samples) return std::nullopt;
    std::nth_element(row.begin(), row.begin() + static_cast<std::ptrdiff_t>(row.size() / 2), row.end());
    profile.push_back(row[row.size() / 2]);
  }
  return profile;
}

// The face frame from the eyes: origin between them, x along the line from right to left eye.
FaceFrame frame_from_eyes(const Blob& eye_r_blob, const Blob& eye_l_blob) {
  FaceFrame f;
  const cv::Point2d d = eye_l_blob.centroid - eye_r_blob.centroid;
  const double n = std::hypot(d.x, d.y);
  f.origin = 0.5 * (eye_r_blob.centroid + eye_l_blob.centroid);
  f.x = d / n;
  f.y = cv::Point2d(-f.x.y, f.x.x);
  return f;
}

int min_object_area(double eye_distance) { return std::max(3, static_cast<int>(eye_distance * eye_distance * 0.0008)); }

// The two ends of a blob along s: the mean t of the pixels within `band` of each extreme,
// and the extreme s pushed out half a pixel (the region's edge, not its last pixel centre).
Ends ends_of(const std::vector<cv::Point2d>& q, double band) {
  double s_min = 1e18, s_max = -1e18;
  for (const auto& p : q) {
    s_min = std::min(s_min, p.x);
    s_max = std::max(s_max, p.x);
  }
  double tl = 0, th = 0;
  int nl = 0, nh = 0;
  for (const auto& p : q) {
    if (p.x <= s_min + band) tl += p.y, ++nl;
    if (p.x >= s_max - band) th += p.y, ++nh;
  }
  return {{s_min - 0.5, tl / std::max(1, nl)}, {s_max + 0.5, th / std::max(1, nh)}};
}

// Top and bottom edges of a blob in the column s = s0 (face coordinates).
std::optional<std::pair<double, double>> column_edges(const std::vector<cv::Point2d>& q, double s0, double half_width) {
  double t_min = 1e18, t_max = -1e18;
  for (const auto& p : q)
    if (std::abs(p.x - s0) <= half_width) {
      t_min = std::min(t_min, p.y);
      t_max = std::max(t_max, p.y);
    }
  if (t_min > t_max) return std::nullopt;
  return std::make_pair(t_min - 0.5, t_max + 0.5);
}

}  // namespace mbasic::encoder::pfpe
