// PFPE: the face's colour and the masks its searches threshold (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

namespace {

// Median of one channel of an 8-bit image region (a 256-bin histogram: exact and cheap).
double channel_median(const cv::Mat& ycrcb, const cv::Rect& r, int channel) {
  std::array<int, 256> hist{};
  for (int yy = r.y; yy < r.y + r.height; ++yy) {
    const auto* row = ycrcb.ptr<cv::Vec3b>(yy);
    for (int xx = r.x; xx < r.x + r.width; ++xx) ++hist[row[xx][channel]];
  }
  const int half = r.area() / 2;
  int acc = 0;
  for (int v = 0; v < 256; ++v) {
    acc += hist[v];
    if (acc > half) return v;
  }
  return 255;
}

}  // namespace

FaceColour median_colour(const cv::Mat& ycrcb, const cv::Rect& r) {
  return {channel_median(ycrcb, r, 0), channel_median(ycrcb, r, 1), channel_median(ycrcb, r, 2)};
}

// Skin chrominance per Chai and Ngan (1999: Cr 133..173, Cb 77..127), a little widened: the centre colour must be in it, or the
// centre is not a face (assumption (a)).
bool plausible_skin(const FaceColour& c) {
  return c.cr >= 133 && c.cr <= 185 && c.cb >= 70 && c.cb <= 130 && c.y >= 30;
}

// Face-coloured: chroma within `tolerance` of the face's. In shade the same skin has less
// chroma (Cr - 128 and Cb - 128 scale with the light, as Y does: the far side of a turned
// head, a face lit from one side), so a pixel darker than the face is also judged by its
// chroma scaled up to the face's luma, down to a third of it (below, noise dominates).
bool shaded_skin(const cv::Vec3b& v, const FaceColour& c, double tolerance) {
  if (v[0] < std::max(16.0, c.y / 3) || v[0] >= c.y) return false;
  const double k = c.y / v[0];
  return std::abs((v[1] - 128.0) * k - (c.cr - 128.0)) <= tolerance &&
         std::abs((v[2] - 128.0) * k - (c.cb - 128.0)) <= tolerance;
}

cv::Mat skin_mask(const cv::Mat& ycrcb_roi, const FaceColour& c, int tolerance) {
  cv::Mat skin;
  const int t = tolerance;
  cv::inRange(ycrcb_roi, cv::Scalar(16, c.cr - t, c.cb - t), cv::Scalar(255, c.cr + t, c.cb + t), skin);
  for (int y = 0; y < ycrcb_roi.rows; ++y) {
    const auto* px = ycrcb_roi.ptr<cv::Vec3b>(y);
    auto* out = skin.ptr<std::uint8_t>(y);
    for (int x = 0; x < ycrcb_roi.cols; ++x)
      if (!out[x] && shaded_skin(px[x], c, t)) out[x] = 255;
  }
  return skin;
}

Masks compute_masks(const cv::Mat& ycrcb, const cv::Rect& rect, const FaceColour& c, const PfpeSettings& s) {
  Masks m;
  m.rect = rect;
  const cv::Mat roi = ycrcb(rect);
  m.skin = skin_mask(roi, c, s.chroma_tolerance);
  cv::inRange(roi, cv::Scalar(0, 0, 0), cv::Scalar(s.dark_fraction * c.y, 255, 255), m.dark);
  return m;
}

// Redder than the face, over a region (only the mouth search needs it).
cv::Mat lip_mask(const cv::Mat& ycrcb, const cv::Rect& rect, const FaceColour& c, const PfpeSettings& s) {
  const cv::Mat roi = ycrcb(rect);
  cv::Mat lip;
  cv::inRange(roi, cv::Scalar(16, c.cr + s.lip_cr_offset, 0), cv::Scalar(255, 255, 255), lip);
  // In shade the same red has less chroma (Cr - 128 scales with the light, as Y does), so
  // redness is also judged relative to luma: (Cr - 128) / Y above the face's by the same
  // margin at the face's luma. Not in deep shadow, where noise dominates the ratio.
  const double face_ratio = (c.cr - 128.0) / std::max(1.0, c.y), margin = s.lip_cr_offset / std::max(1.0, c.y);
  const int min_luma = static_cast<int>(0.25 * c.y);
  for (int y = 0; y < roi.rows; ++y) {
    const auto* px = roi.ptr<cv::Vec3b>(y);
    auto* out = lip.ptr<std::uint8_t>(y);
    for (int x = 0; x < roi.cols; ++x)
      if (!out[x] && px[x][0] >= min_luma && (px[x][1] - 128.0) > (face_ratio + margin) * px[x][0]) out[x] = 255;
  }
  return lip;
}

// Special objects over a region (ObjectEvidence, steps.hpp).
ObjectEvidence object_evidence(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& rect, const FaceColour& c,
                               const PfpeSettings& s, int kernel) {
  const Masks m = compute_masks(ycrcb, rect, c, s);
  cv::Mat skin;
  cv::morphologyEx(m.skin, skin, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  ObjectEvidence e;
  cv::Mat closed;
  cv::morphologyEx(luma(rect), closed, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {kernel, kernel}));
  cv::subtract(closed, luma(rect), e.blackhat);
  e.not_skin_or_dark = ~skin | m.dark;
  return e;
}
cv::Mat object_mask(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& rect, const FaceColour& c,
                    const PfpeSettings& s, int kernel) {
  return object_evidence(ycrcb, luma, rect, c, s, kernel).objects(s.dark_contrast, c);
}

}  // namespace mbasic::encoder::pfpe
