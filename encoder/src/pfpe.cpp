// The paper's feature point extractor (PFPE, section 3.1; ../shared/paper/NOTES.md).
// Detection: face colour from the centre 1/16 -> chrominance threshold -> the largest region
// at the centre -> holes and contour hollows filled -> dark or non-face-coloured "special
// objects" -> the highest pair is the eyebrows -> the eyes below them -> nostrils and mouth
// where facial proportions put them (when the special objects give no eyes: OpenCV's eye
// detector in the face's upper part, then the same steps). Tracking: the same per-feature
// search, only inside windows around the previous frame's features.
#include <algorithm>
#include <array>
#include <cmath>
#include <future>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <sched.h>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::encoder {
namespace {

using P = FeaturePointId;

struct FaceColour {
  double y = 0, cr = 0, cb = 0;
};

// A face-aligned frame: x toward the subject's left (image right when upright), y down the face.
struct FaceFrame {
  cv::Point2d origin{0, 0}, x{1, 0}, y{0, 1};
  cv::Point2d to_face(cv::Point2d p) const {
    const cv::Point2d d = p - origin;
    return {d.dot(x), d.dot(y)};
  }
  cv::Point2d to_image(cv::Point2d f) const { return origin + x * f.x + y * f.y; }
};

// One connected special object: its pixels (image coordinates) and summary.
struct Blob {
  std::vector<cv::Point> pixels;
  cv::Rect box;
  cv::Point2d centroid;
  int id = -1, parent_id = -1;  // detection: a brow-and-eye object's halves name it as parent
  int area() const { return static_cast<int>(pixels.size()); }
};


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

FaceColour median_colour(const cv::Mat& ycrcb, const cv::Rect& r) {
  return {channel_median(ycrcb, r, 0), channel_median(ycrcb, r, 1), channel_median(ycrcb, r, 2)};
}

// Skin chrominance per Chai and Ngan (1999: Cr 133..173, Cb 77..127), a little widened: the centre colour must be in it, or the
// centre is not a face (assumption (a)).
bool plausible_skin(const FaceColour& c) { return c.cr >= 133 && c.cr <= 185 && c.cb >= 70 && c.cb <= 130 && c.y >= 30; }

// The masks one search needs, over a region of the frame.
struct Masks {
  cv::Rect rect;
  cv::Mat skin;  // face colour
  cv::Mat dark;  // luma below dark_fraction of the face's
};

// Face-coloured: chroma within `tolerance` of the face's. In shade the same skin has less
// chroma (Cr - 128 and Cb - 128 scale with the light, as Y does: the far side of a turned
// head, a face lit from one side), so a pixel darker than the face is also judged by its
// chroma scaled up to the face's luma, down to a third of it (below, noise dominates).
bool shaded_skin(const cv::Vec3b& v, const FaceColour& c, double tolerance) {
  if (v[0] < std::max(16.0, c.y / 3) || v[0] >= c.y) return false;
  const double k = c.y / v[0];
  return std::abs((v[1] - 128.0) * k - (c.cr - 128.0)) <= tolerance && std::abs((v[2] - 128.0) * k - (c.cb - 128.0)) <= tolerance;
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

// Special objects over a region: not face-coloured (skin mask opened, so speckle is not a
// hole), darker than dark_fraction of the face, or darker than its surroundings by
// dark_contrast (black-hat of the luma with a kernel of about a ninth of the face).
// The two parts of it: what does not depend on dark_contrast (not face-coloured, or dark)
// and the black-hat, so the detection's contrast rungs threshold one black-hat.
struct ObjectEvidence {
  cv::Mat not_skin_or_dark, blackhat;
  cv::Mat objects(double contrast, const FaceColour& c) const { return not_skin_or_dark | (blackhat > contrast * c.y); }
};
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
cv::Mat object_mask(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& rect, const FaceColour& c, const PfpeSettings& s,
                    int kernel) {
  return object_evidence(ycrcb, luma, rect, c, s, kernel).objects(s.dark_contrast, c);
}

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

// Extent of a blob in face coordinates.
struct Extent {
  double s_min = 1e18, s_max = -1e18, t_min = 1e18, t_max = -1e18;
  double width() const { return s_max - s_min + 1; }
  double height() const { return t_max - t_min + 1; }
};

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

// On real faces a brow and the eye below it often touch (lashes, the brow ridge's shadow)
// and make one special object. In most of its columns across the face axis such an object
// is two runs, the brow above the eye, with a gap between them: the gaps' middles, fitted
// with a parabola along s (brow and lid are arches), split it into the brow and the eye.
std::optional<std::pair<Blob, Blob>> split_brow_and_eye(const Blob& b, const FaceFrame& f) {
  const Extent e = extent_of(b, f);
  const int cols = static_cast<int>(std::ceil(e.width()));
  if (e.height() < 6 || e.width() < 1.0 * e.height() || cols < 8) return std::nullopt;
  std::vector<std::vector<double>> column(static_cast<std::size_t>(cols));
  const auto q = face_coords(b, f);
  for (const auto& p : q) column[static_cast<std::size_t>(std::clamp(static_cast<int>(p.x - e.s_min), 0, cols - 1))].push_back(p.y);
  // Per column: the widest gap between the 1-px rows the object covers, and its middle.
  std::vector<double> gs, gt;
  for (int c = 0; c < cols; ++c) {
    auto& ts = column[static_cast<std::size_t>(c)];
    if (ts.size() < 2) continue;
    std::sort(ts.begin(), ts.end());
    double widest = 0, middle = 0;
    for (std::size_t i = 1; i < ts.size(); ++i)
      if (ts[i] - ts[i - 1] > widest) widest = ts[i] - ts[i - 1], middle = 0.5 * (ts[i] + ts[i - 1]);
    if (widest >= 2.0) gs.push_back(e.s_min + c + 0.5), gt.push_back(middle);
  }
  // Two runs in at least two fifths of the columns, or it is one object.
  if (gs.size() < 4 || gs.size() * 5 < static_cast<std::size_t>(cols) * 2) return std::nullopt;
  // Least-squares parabola t = c0 + c1 u + c2 u^2 over the gaps (u centred, scaled).
  const double s0 = 0.5 * (e.s_min + e.s_max), scale = std::max(1.0, 0.5 * e.width());
  cv::Mat A(static_cast<int>(gs.size()), 3, CV_64F), y(static_cast<int>(gs.size()), 1, CV_64F);
  for (std::size_t i = 0; i < gs.size(); ++i) {
    const double u = (gs[i] - s0) / scale;
    A.at<double>(static_cast<int>(i), 0) = 1;
    A.at<double>(static_cast<int>(i), 1) = u;
    A.at<double>(static_cast<int>(i), 2) = u * u;
    y.at<double>(static_cast<int>(i), 0) = gt[i];
  }
  cv::Mat coef;
  if (!cv::solve(A, y, coef, cv::DECOMP_SVD)) return std::nullopt;
  const auto split_t = [&](double s_) {
    const double u = (s_ - s0) / scale;
    return coef.at<double>(0) + coef.at<double>(1) * u + coef.at<double>(2) * u * u;
  };
  Blob brow, eye;
  for (std::size_t i = 0; i < q.size(); ++i) (q[i].y < split_t(q[i].x) ? brow : eye).pixels.push_back(b.pixels[i]);
  const std::size_t min_part = b.pixels.size() / 8;
  if (brow.pixels.size() < min_part || eye.pixels.size() < min_part) return std::nullopt;
  for (Blob* part : {&brow, &eye}) {
    part->box = cv::boundingRect(part->pixels);
    summarise(*part);
  }
  return std::make_pair(std::move(brow), std::move(eye));
}

// The two ends of a blob along s: the mean t of the pixels within `band` of each extreme,
// and the extreme s pushed out half a pixel (the region's edge, not its last pixel centre).
struct Ends {
  cv::Point2d low, high;  // s_min end, s_max end (face coordinates)
};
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

// One end of a brow (side -1: the low-s end, +1: the high-s end). An arch slopes at its
// ends, so the end cut is slanted in face coordinates: the extreme in s is a corner of it,
// and the mean t near that extreme lies off the centre line. Instead: the centre line's
// direction just inside the end (a least-squares line through the middles of `reach`
// columns of lo/hi, which start at s0, after the `skip` outermost ones), then the extreme of
// the end's pixels (those within `reach` of it in s) along that direction, pushed out half a
// pixel, at the mean of their offsets across it within `band` of the extreme.
cv::Point2d brow_end(const std::vector<cv::Point2d>& q, const std::vector<double>& lo, const std::vector<double>& hi, double s0,
                     int side, double skip, double reach, double band) {
  const int n = static_cast<int>(lo.size());
  // The end's own columns are cut short by the slanted end: their middles lie off the
  // centre line, so the slope skips them.
  const int first = std::min(n / 3, static_cast<int>(std::ceil(skip)));
  const int columns = std::min(n, first + static_cast<int>(std::ceil(reach)));
  double sw = 0, ss = 0, st = 0, sss = 0, sst = 0;
  for (int j = first; j < columns; ++j) {
    const auto k = static_cast<std::size_t>(side < 0 ? j : n - 1 - j);
    if (lo[k] > hi[k]) continue;
    const double sc = s0 + static_cast<double>(k) + 0.5, tc = 0.5 * (lo[k] + hi[k]);
    sw += 1, ss += sc, st += tc, sss += sc * sc, sst += sc * tc;
  }
  const double var = sss - ss * ss / std::max(1.0, sw);
  const double slope = sw >= 2 && var > 1e-9 ? std::clamp((sst - ss * st / sw) / var, -1.0, 1.0) : 0.0;
  const double norm = std::hypot(1.0, slope);
  const cv::Point2d u(side / norm, side * slope / norm), across(-u.y, u.x);
  const double s_end = side < 0 ? s0 + reach : s0 + n - reach;  // pixels beyond this are the end region
  double extreme = -1e18;
  for (const auto& p : q)
    if (side * (p.x - s_end) >= 0) extreme = std::max(extreme, p.dot(u));
  double sum = 0;
  int count = 0;
  for (const auto& p : q)
    if (side * (p.x - s_end) >= 0 && p.dot(u) >= extreme - band) sum += p.dot(across), ++count;
  // The end region holds the blob's extreme pixel in s, so count >= 1.
  return (extreme + 0.5) * u + (sum / count) * across;
}

// Eyebrow: outer end, middle (top of the arch), inner end, on the brow's centre line.
struct BrowPoints {
  cv::Point2d outer, mid, inner;
};
BrowPoints brow_points(const Blob& b, const FaceFrame& f, bool right) {
  const auto q = face_coords(b, f);
  const Extent e = extent_of(b, f);
  // Centre line: per 1-px column of s, the middle of the brow's extent in t.
  const int n = std::max(1, static_cast<int>(std::ceil(e.width())));
  std::vector<double> lo(static_cast<std::size_t>(n), 1e18), hi(static_cast<std::size_t>(n), -1e18);
  for (const auto& p : q) {
    const auto i = static_cast<std::size_t>(std::clamp(static_cast<int>(p.x - e.s_min), 0, n - 1));
    lo[i] = std::min(lo[i], p.y);
    hi[i] = std::max(hi[i], p.y);
  }
  std::vector<double> thick;
  for (int i = 0; i < n; ++i)
    if (lo[static_cast<std::size_t>(i)] <= hi[static_cast<std::size_t>(i)]) thick.push_back(hi[static_cast<std::size_t>(i)] - lo[static_cast<std::size_t>(i)] + 1);
  std::nth_element(thick.begin(), thick.begin() + static_cast<std::ptrdiff_t>(thick.size() / 2), thick.end());
  const double h = thick.empty() ? 1.0 : thick[thick.size() / 2];
  // The ends: the tips, each along the brow's own direction there (brow_end).
  const double band = std::max(1.0, 0.5 * h), reach = std::max(3.0, h);
  const cv::Point2d low = brow_end(q, lo, hi, e.s_min, -1, 0.6 * h, reach, band);
  const cv::Point2d high = brow_end(q, lo, hi, e.s_min, +1, 0.6 * h, reach, band);
  // The arch's top: the highest centre-line column in the middle 70%, averaged over the
  // columns within half a pixel of it (the top of an arch is flat).
  const int a = static_cast<int>(0.15 * n), z = std::max(a + 1, static_cast<int>(0.85 * n));
  double best = 1e18;
  std::vector<double> centre(static_cast<std::size_t>(n), 1e18);
  for (int i = a; i < z; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (lo[k] > hi[k]) continue;
    centre[k] = 0.5 * (lo[k] + hi[k]);
    best = std::min(best, centre[k]);
  }
  double ss = 0, st = 0;
  int cnt = 0;
  for (int i = a; i < z; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (centre[k] <= best + 0.5) ss += e.s_min + i + 0.5, st += centre[k], ++cnt;
  }
  const cv::Point2d mid = cnt > 0 ? cv::Point2d(ss / cnt, st / cnt) : 0.5 * (low + high);
  BrowPoints out;
  // The subject's right brow is on the low-s side: its outer end is the low end.
  out.outer = f.to_image(right ? low : high);
  out.inner = f.to_image(right ? high : low);
  out.mid = f.to_image(mid);
  return out;
}

// A brow's tail thins and fades into the skin, and the special object stops where it is no
// longer dark enough. From the object's outer end, along the chord from the arch's top to it,
// the tail goes on while the luma stays below 30% of the way from the brow's median luma to
// the face's (the synthetic brows' outer ends 0.79-0.82 -> 0.67-0.79 px; real photographs: the
// outer ends 0.09 eye distances short of the reference's before, 0.02-0.03 after).
cv::Point2d extend_brow_tail(const BrowPoints& brow, const Blob& b, const cv::Mat& luma, double face_luma, double max_px) {
  std::vector<std::uint8_t> values;
  values.reserve(b.pixels.size());
  for (const auto& p : b.pixels) values.push_back(luma.at<std::uint8_t>(p));
  if (values.empty()) return brow.outer;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2), values.end());
  const double median = values[values.size() / 2];
  const double level = median + 0.3 * (face_luma - median);
  cv::Point2d u = brow.outer - brow.mid;
  const double length = std::hypot(u.x, u.y);
  if (length < 1) return brow.outer;
  u /= length;
  const cv::Rect image(cv::Point(0, 0), luma.size());
  cv::Point2d last = brow.outer;
  for (double step = 0.5; step <= max_px; step += 0.5) {
    const cv::Point2d q = brow.outer + step * u;
    const cv::Point px(static_cast<int>(std::lround(q.x)), static_cast<int>(std::lround(q.y)));
    if (!image.contains(px) || luma.at<std::uint8_t>(px) >= level) break;
    last = q;
  }
  return last;
}

struct EyePoints {
  cv::Point2d outer, inner, upper, lower;
};
// The eye opening's outer tip is thinner than a pixel: there the sclera blends into the skin
// and the object mask stops short. From the object's end, along the eye axis, the corner
// goes on while the pixels still differ from the skin by half the chroma tolerance or are
// clearly lighter. Not while they are darker: beyond a real eye's canthus that is the lash
// line's tail or the socket's shade (real outer corners 0.065 -> 0.06 eye distances beyond
// the reference's; the synthetic head unchanged). Not at the inner corner: the object reaches it.
cv::Point2d extend_corner(cv::Point2d end, double direction, double max_px, const FaceFrame& f, const cv::Mat& ycrcb,
                          const FaceColour& c, const PfpeSettings& s) {
  const cv::Rect bounds(cv::Point(0, 0), ycrcb.size());
  cv::Point2d last = end;
  for (double step = 0.5; step <= max_px; step += 0.5) {
    const cv::Point2d q(end.x + direction * step, end.y);
    const cv::Point2d p = f.to_image(q);
    const cv::Point px(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
    if (!bounds.contains(px)) break;
    const cv::Vec3b v = ycrcb.at<cv::Vec3b>(px);
    // Skin in shade (the far side of a turned head) is darker but not an eye.
    const bool differs = !shaded_skin(v, c, 0.5 * s.chroma_tolerance) &&
                         (std::max(std::abs(v[1] - c.cr), std::abs(v[2] - c.cb)) > 0.5 * s.chroma_tolerance ||
                          v[0] > 1.15 * c.y);
    if (!differs) break;
    last = q;
  }
  return last;
}

std::optional<EyePoints> eye_points(const Blob& b, const FaceFrame& f, bool right, const cv::Mat& ycrcb, const FaceColour& c,
                                    const PfpeSettings& s) {
  const auto q = face_coords(b, f);
  Ends e = ends_of(q, 1.0);
  const double s_mid = 0.5 * (e.low.x + e.high.x);
  const auto lids = column_edges(q, s_mid, 1.0);
  if (!lids) return std::nullopt;
  const double reach = 0.2 * (e.high.x - e.low.x);
  // Only the outer corner: the eyeball fills the opening up to the inner one, and an
  // extension there goes on into the skin beside the nose when the head turns.
  if (right) e.low = extend_corner(e.low, -1.0, reach, f, ycrcb, c, s);
  else e.high = extend_corner(e.high, 1.0, reach, f, ycrcb, c, s);
  EyePoints out;
  out.outer = f.to_image(right ? e.low : e.high);
  out.inner = f.to_image(right ? e.high : e.low);
  out.upper = f.to_image({s_mid, lids->first});
  out.lower = f.to_image({s_mid, lids->second});
  return out;
}

struct MouthPoints {
  cv::Point2d right, left, upper_r, upper_l, lower_r, lower_l;
};
// The lip outline points stand offset * width either side of the lip's middle. The middle is
// the face's midline where the mouth crosses it (below the nostrils' midpoint, which lies on
// the midline too), not the midpoint of the corners: on a turned head the near half of the
// mouth looks wider than the far half. The two points stay symmetric about the midline, as
// the lip's bow is: they lie near its centre, where the lip curves round little, while the
// near corner's extra width is the lip's sides turning toward the camera (the synthetic
// head turned 22-30 degrees: 1 px off this way, 4-5 px with each half's own share).
std::optional<MouthPoints> mouth_points(const Blob& b, const FaceFrame& f, double offset, double midline_s) {
  const auto q = face_coords(b, f);
  const Ends e = ends_of(q, 1.0);
  const double w = e.high.x - e.low.x;
  const double c = std::clamp(midline_s, e.low.x + 0.25 * w, e.high.x - 0.25 * w);
  const double sr = c - offset * w, sl = c + offset * w;
  const auto r = column_edges(q, sr, 1.0);
  const auto l = column_edges(q, sl, 1.0);
  if (!r || !l) return std::nullopt;
  MouthPoints m;
  m.right = f.to_image(e.low);
  m.left = f.to_image(e.high);
  m.upper_r = f.to_image({sr, r->first});
  m.lower_r = f.to_image({sr, r->second});
  m.upper_l = f.to_image({sl, l->first});
  m.lower_l = f.to_image({sl, l->second});
  return m;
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

Vec2 vec(const cv::Point2d& p) { return {p.x, p.y}; }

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

// The deepest dip of a profile: the interior local minimum lying deepest below the brightest
// value on each side (the dimmer of the two), and that depth (0 and no index: none).
struct Dip {
  std::optional<std::size_t> at;
  double depth = 0;
};
Dip deepest_dip(const std::vector<double>& profile) {
  Dip dip;
  for (std::size_t j = 1; j + 1 < profile.size(); ++j) {
    if (profile[j] > profile[j - 1] || profile[j] > profile[j + 1]) continue;
    const auto at = profile.begin() + static_cast<std::ptrdiff_t>(j);
    const double dj = std::min(*std::max_element(profile.begin(), at), *std::max_element(at + 1, profile.end())) - profile[j];
    if (dj > dip.depth) dip.depth = dj, dip.at = j;
  }
  return dip;
}

// A brow as the darkest band of skin above an eye (eye-aligned frame f, eye distance d).
// Row by row up from the eye, over the eye's columns, the luma falls into the brow and
// rises onto the forehead; below the brow the lid is lighter again before the eye (a
// lowered brow lies only a sixth of d above the eye's centre, the socket's shade beside
// it). The brow's rows: the deepest dip of that row profile with lighter rows on both sides;
// the brow: the pixels of those rows darker than halfway up the dip, their largest long
// component.
std::optional<Blob> brow_above(const cv::Mat& luma, const FaceFrame& f, const Blob& eye, double d, const cv::Size& bounds) {
  const Extent e = extent_of(eye, f);
  const double ct = f.to_face(eye.centroid).y;
  const double t0 = ct - 0.75 * d, t1 = e.t_min - 1.0;
  const int rows = static_cast<int>(std::floor(t1 - t0));
  if (rows < 5) return std::nullopt;
  // The profile: per row, the median luma over the eye's own columns (the window's margins
  // beside them hold the brow's tips, but also the temple and the nose's side).
  std::vector<double> profile(static_cast<std::size_t>(rows), -1);
  std::vector<int> row;
  const cv::Rect image(cv::Point(0, 0), bounds);
  for (int j = 0; j < rows; ++j) {
    row.clear();
    for (double sc = e.s_min; sc <= e.s_max; sc += 1.0) {
      const cv::Point2d p = f.to_image({sc, t0 + j + 0.5});
      const cv::Point px(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
      if (image.contains(px)) row.push_back(luma.at<std::uint8_t>(px));
    }
    if (row.size() < 3) return std::nullopt;
    std::nth_element(row.begin(), row.begin() + static_cast<std::ptrdiff_t>(row.size() / 2), row.end());
    profile[static_cast<std::size_t>(j)] = row[row.size() / 2];
  }
  std::vector<double> smooth = profile;
  for (int j = 1; j + 1 < rows; ++j) {
    const auto k = static_cast<std::size_t>(j);
    smooth[k] = 0.25 * profile[k - 1] + 0.5 * profile[k] + 0.25 * profile[k + 1];
  }
  const Dip found = deepest_dip(smooth);
  if (!found.at || found.depth < 6) return std::nullopt;  // no band darker than the skin around it
  const int dip = static_cast<int>(*found.at);
  const double depth = found.depth;
  const double level = smooth[static_cast<std::size_t>(dip)] + 0.5 * depth;
  int ja = dip, jb = dip;
  while (ja > 0 && smooth[static_cast<std::size_t>(ja - 1)] < level) --ja;
  while (jb + 1 < rows && smooth[static_cast<std::size_t>(jb + 1)] < level) ++jb;
  const double s0 = e.s_min - 0.12 * d, s1 = e.s_max + 0.12 * d, ta = t0 + ja - 1, tb = t0 + jb + 2;
  const cv::Rect r = window_rect(f, s0, s1, ta, tb, bounds);
  if (r.area() < 16) return std::nullopt;
  cv::Mat dark(r.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < r.height; ++y)
    for (int x = 0; x < r.width; ++x) {
      const cv::Point p(r.x + x, r.y + y);
      if (inside(f.to_face(cv::Point2d(p)), s0, s1, ta, tb) && luma.at<std::uint8_t>(p) < level) dark.at<std::uint8_t>(y, x) = 255;
    }
  cv::morphologyEx(dark, dark, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  auto bands = blobs_of(dark, r.tl(), std::max(4, static_cast<int>(0.002 * d * d)));
  std::optional<Blob> best;
  for (auto& b : bands) {
    const Extent be = extent_of(b, f);
    if (be.width() < 2.0 * be.height() || be.width() < 0.6 * e.width()) continue;
    if (!best || b.area() > best->area()) best = std::move(b);
  }
  return best;
}


Error no_face(const std::string& why) { return make_error(ErrorCode::no_face, "no face: " + why); }

}  // namespace

Result<void> check_frame(const cv::Mat& bgr) {
  if (bgr.empty()) return make_error(ErrorCode::invalid_argument, "empty frame");
  if (bgr.depth() != CV_8U) return make_error(ErrorCode::invalid_argument, "frame is not 8-bit");
  if (bgr.channels() != 3)
    return make_error(ErrorCode::invalid_argument,
                      bgr.channels() == 1 ? "grey-scale frame: the analyzer needs colour (BGR)" : "frame is not 3-channel BGR");
  if (bgr.cols < 64 || bgr.rows < 48) return make_error(ErrorCode::invalid_argument, "frame smaller than 64x48");
  return {};
}

// What one frame's features were, kept for the next frame's tracking search.
struct TrackedFeatures {
  FaceColour colour;
  FaceFrame frame;  // origin at the eyes' midpoint, x along the eye line
  double eye_distance = 0;
  std::array<Blob, 6> blobs;  // brow_r, brow_l, eye_r, eye_l, nostrils (both), mouth
  cv::Rect face_box;
  int blackhat_kernel = 5;
  AssumptionReport assumptions;
};

struct PfpeExtractor::State {
  std::optional<TrackedFeatures> last;
  int frames_since_detection = 0;
  cv::Mat ycrcb, luma;  // tracking's frame buffers, converted only where it searches
  cv::Rect last_work;
  int region_tolerance = 0;  // the face region's chroma tolerance that last found a face (0: none)
  // Background re-detection: the extractor that runs it (its own state, touched by the
  // worker only while `pending` runs) and its outcome, the features in frame coordinates
  // (none: no face in the crop). Declared in this order so `pending` is waited for first.
  std::unique_ptr<PfpeExtractor> background;
  std::future<std::optional<TrackedFeatures>> pending;
  bool pending_stale = false;  // a detection in this thread since it started: its answer is older
  std::uint64_t background_adopted = 0;
  cv::CascadeClassifier eye_cascade;  // empty: the eye detector fallback is off
};

namespace {
// The extractor a background re-detection runs: full detections, none of its own beside them.
std::unique_ptr<PfpeExtractor> make_background_extractor(const PfpeSettings& s) {
  PfpeSettings detect_only = s;
  detect_only.tracking = false;
  detect_only.background_redetection = false;
  return std::make_unique<PfpeExtractor>(detect_only);
}
}  // namespace

PfpeExtractor::PfpeExtractor(PfpeSettings settings) : settings_(std::move(settings)), state_(std::make_unique<State>()) {
  // A cascade that does not load leaves the fallback off; make_extractor reports it.
  if (!settings_.eye_cascade_path.empty()) {
    try {
      state_->eye_cascade.load(settings_.eye_cascade_path);
    } catch (const cv::Exception&) {
      state_->eye_cascade = cv::CascadeClassifier();
    }
  }
  // The background re-detection's extractor now, not at the first re-detection: loading its
  // eye cascade (a 340 kB XML file) takes milliseconds, which would land on that frame.
  if (settings_.background_redetection && settings_.tracking) state_->background = make_background_extractor(settings_);
}
bool PfpeExtractor::eye_detector_loaded() const noexcept { return !state_->eye_cascade.empty(); }
PfpeExtractor::~PfpeExtractor() = default;
std::uint64_t PfpeExtractor::background_redetections() const noexcept { return state_->background_adopted; }
void PfpeExtractor::wait_for_background_redetection() { take_background_answer(true); }

void PfpeExtractor::take_background_answer(bool wait) {
  State& st = *state_;
  if (!st.pending.valid()) return;
  if (!wait && st.pending.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  auto found = st.pending.get();
  if (st.pending_stale) return;
  if (found && st.last) st.last = std::move(*found), ++st.background_adopted;
  else if (!found) st.frames_since_detection = settings_.redetect_interval;
  if (found) st.region_tolerance = st.background->state_->region_tolerance;
}
void PfpeExtractor::reset() {
  if (state_->pending.valid()) state_->pending.wait();
  state_->pending = {};
  state_->last.reset();
  state_->region_tolerance = 0;
}

namespace {

enum BlobSlot { brow_r = 0, brow_l, eye_r, eye_l, nostrils, mouth };

// The nostrils and the mouth, below the eyes, where facial proportions put them. Works on
// full-frame masks or on a window.
struct LowerFace {
  Blob nostril_r, nostril_l, nostrils_union, mouth;
  bool nostrils_on_nose_base = false;  // no nostril objects: the darkest spots of the nose's base
};

// Per row t0, t0 + 1, .. t1 of face coordinates, the median luma over s0 .. s1 (1-px steps,
// pixels outside the image left out); none when a row has fewer than `min_samples`.
std::optional<std::vector<double>> median_row_profile(const cv::Mat& ycrcb, const FaceFrame& f, double s0, double s1, double t0,
                                                      double t1, std::size_t min_samples) {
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

// Real lips are often barely redder than the skin (Cr 8-17 above it; the lip test wants
// more), and the lip mask is then empty or in pieces. What a closed or open mouth always
// shows is the dark line between the lips: the deepest valley of the luma's row profile over
// the midline below the nose, with lighter rows above (the upper lip, the philtrum) and below.
// The mouth's object: the pixels of the mouth's window darker than halfway from the valley
// to the face's luma, the component on the valley at the midline.
std::optional<Blob> mouth_from_dark_line(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c, double mid_s,
                                         double t0, double t1, const cv::Rect& window, int min_area) {
  const auto rows = median_row_profile(ycrcb, f, mid_s - 0.25 * d, mid_s + 0.25 * d, t0, t1, 4);
  if (!rows || rows->size() < 5) return std::nullopt;
  const std::vector<double>& profile = *rows;
  const auto valley = static_cast<std::size_t>(std::min_element(profile.begin() + 1, profile.end() - 1) - profile.begin());
  const double v = profile[valley];
  const double above = *std::max_element(profile.begin(), profile.begin() + static_cast<std::ptrdiff_t>(valley));
  const double below = *std::max_element(profile.begin() + static_cast<std::ptrdiff_t>(valley) + 1, profile.end());
  if (above - v < 12 || below - v < 12 || c.y - v < 20) return std::nullopt;
  const double level = v + 0.5 * (std::min(above, c.y) - v);
  cv::Mat dark;
  cv::inRange(ycrcb(window), cv::Scalar(0, 0, 0), cv::Scalar(level, 255, 255), dark);
  const cv::Point2d at = f.to_image({mid_s, t0 + static_cast<double>(valley)});
  const Blob* best = nullptr;
  double best_dist = 0.06 * d;
  const auto blobs = blobs_of(dark, window.tl(), min_area);
  for (const auto& b : blobs)
    for (const auto& px : b.pixels) {
      const double dist = std::hypot(px.x - at.x, px.y - at.y);
      if (dist < best_dist) best_dist = dist, best = &b;
    }
  if (!best) return std::nullopt;
  return *best;
}

// The nostrils as the luma's black-hat (kernel 0.2 d) above `kSoftNostrilContrast` of the
// face's luma, 0.4..0.85 d below the eye line: a pair 0.15..0.5 d apart, level within 0.1 d,
// its midpoint within 0.075 d of the eyes' midline, neither more than 3 times the other.
constexpr double kSoftNostrilContrast = 0.08;
struct NostrilPair {
  Blob r, l;
  int rung = 0;  // the threshold it was found at: 0 the darkest of the four, then these two
};
constexpr int kSoftNostrilRung = 4, kNoseBaseRung = 5;

// The best nostril pair among candidates (right, left): side by side within the limits, as
// high and as near the eyes' midline as possible, level.
struct NostrilLimits {
  double min_apart, max_apart, max_dt, max_off_midline, max_area_ratio;
};
std::optional<std::pair<std::size_t, std::size_t>> best_nostril_pair(const std::vector<Blob>& cands, const FaceFrame& f,
                                                                     const NostrilLimits& lim) {
  double best = 1e18;
  std::optional<std::pair<std::size_t, std::size_t>> pair;
  for (std::size_t i = 0; i < cands.size(); ++i)
    for (std::size_t j = 0; j < cands.size(); ++j) {
      if (i == j) continue;
      const auto a = f.to_face(cands[i].centroid), b = f.to_face(cands[j].centroid);
      const double ds = b.x - a.x, dt = std::abs(b.y - a.y);
      if (ds < lim.min_apart || ds > lim.max_apart || dt > lim.max_dt || std::abs(a.x + b.x) > lim.max_off_midline) continue;
      if (area_ratio(cands[i], cands[j]) > lim.max_area_ratio) continue;
      const double score = 0.5 * (a.y + b.y) + std::abs(a.x + b.x) + 2.0 * dt;
      if (score < best) best = score, pair = std::make_pair(i, j);
    }
  return pair;
}
std::optional<NostrilPair> soft_nostril_pair(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c, int min_area) {
  const cv::Size bounds = ycrcb.size();
  const double s0 = -0.4 * d, s1 = 0.4 * d, t0 = 0.4 * d, t1 = 0.85 * d;
  const cv::Rect nr = window_rect(f, s0, s1, t0, t1, bounds);
  if (nr.area() == 0) return std::nullopt;
  const int k = std::max(3, static_cast<int>(0.2 * d) | 1);
  const cv::Rect around = grow(nr, k, bounds);
  cv::Mat luma, hat;
  cv::extractChannel(ycrcb(around), luma, 0);
  cv::morphologyEx(luma, hat, cv::MORPH_BLACKHAT, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  const cv::Mat dark = hat(cv::Rect(nr.tl() - around.tl(), nr.size())) > kSoftNostrilContrast * c.y;
  auto cands = blobs_of(dark, nr.tl(), min_area);
  std::erase_if(cands, [&](const Blob& b) { return !inside(f.to_face(b.centroid), s0, s1, t0, t1); });
  const auto pair = best_nostril_pair(cands, f, {0.15 * d, 0.5 * d, 0.1 * d, 0.15 * d, 3});
  if (!pair) return std::nullopt;
  return NostrilPair{cands[pair->first], cands[pair->second], kSoftNostrilRung};
}

// A nose lit from above, or tilted down, shows no nostrils at all, only its base: the deepest
// valley (lighter rows above and below, by `kNoseBaseDepth` at least) of the row profile over
// the nose's width (0.12 d either side of the eyes' midline), 0.4..0.85 d below the eye line.
// The nostrils: the darkest spot of that row (5 rows' mean) on each side, 0.06..0.25 d from
// the midline, both darker than the columella between them. Points with a low confidence.
constexpr double kNoseBaseDepth = 6;
std::optional<NostrilPair> nostrils_on_nose_base(const cv::Mat& ycrcb, const FaceFrame& f, double d) {
  const cv::Rect image(cv::Point(0, 0), ycrcb.size());
  const auto luma_at = [&](double s, double t) -> int {
    const cv::Point p(f.to_image({s, t}));
    return image.contains(p) ? ycrcb.at<cv::Vec3b>(p)[0] : -1;
  };
  const double t0 = 0.4 * d, t1 = 0.85 * d;
  const auto profile = median_row_profile(ycrcb, f, -0.12 * d, 0.12 * d, t0, t1, 3);
  if (!profile) return std::nullopt;
  const Dip valley = deepest_dip(*profile);
  if (!valley.at || valley.depth < kNoseBaseDepth) return std::nullopt;
  const double t_base = t0 + static_cast<double>(*valley.at);
  const auto column = [&](double s) {
    double sum = 0;
    int n = 0;
    for (double t = t_base - 2; t <= t_base + 2; t += 1.0)
      if (const int v = luma_at(s, t); v >= 0) sum += v, ++n;
    return n > 0 ? sum / n : 1e9;
  };
  const double columella = column(0);
  NostrilPair pair;
  pair.rung = kNoseBaseRung;
  for (const int side : {-1, 1}) {
    double darkest = 1e9, at = 0;
    for (double u = 0.06 * d; u <= 0.25 * d; u += 0.5)
      if (const double v = column(side * u); v < darkest) darkest = v, at = side * u;
    if (darkest >= columella - 2) return std::nullopt;
    const cv::Point2d c = f.to_image({at, t_base});
    Blob spot;
    spot.box = cv::Rect(static_cast<int>(std::lround(c.x)) - 1, static_cast<int>(std::lround(c.y)) - 1, 3, 3);
    for (int y = spot.box.y; y < spot.box.y + 3; ++y)
      for (int x = spot.box.x; x < spot.box.x + 3; ++x) spot.pixels.emplace_back(x, y);
    summarise(spot);
    (side < 0 ? pair.r : pair.l) = std::move(spot);
  }
  return pair;
}

// `face_region` (detection: the face's filled region over the whole frame; empty when
// tracking) bounds the mouth's objects: beside or below a small face's chin the window takes
// in background, a neck in shade or a collar, none of them face-coloured.
std::optional<LowerFace> find_lower_face(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                         const PfpeSettings& s, std::string& why, const cv::Mat& face_region = {}) {
  const cv::Size bounds = ycrcb.size();
  const int min_area = std::max(3, static_cast<int>(d * d * 0.0008));
  // Nostrils: the darkest objects 0.3..1.0 eye distances below the eye line, near the axis.
  // The best pair: side by side (small dt), apart by 0.1..0.7 d, as high as possible. From
  // the darkest threshold up: a shaded nose underside joins the two nostrils into one object
  // at the paper's "dark" (half the face's luma), and a nose lit from the front shows them
  // only as a milder shade.
  const double nt0 = 0.3 * d, nt1 = 1.0 * d;
  const auto nostril_pair = [&](double half_width, double max_area_ratio) -> std::optional<NostrilPair> {
    const double ns0 = -half_width, ns1 = half_width;
    const cv::Rect nr = window_rect(f, ns0, ns1, nt0, nt1, bounds);
    if (nr.area() == 0) return std::nullopt;
    constexpr std::array kFractions = {0.35, 0.5, 0.62, 0.75};
    for (std::size_t rung = 0; rung < kFractions.size(); ++rung) {
      cv::Mat ndark;
      cv::inRange(ycrcb(nr), cv::Scalar(0, 0, 0), cv::Scalar(kFractions[rung] * c.y, 255, 255), ndark);
      auto cands = blobs_of(ndark, nr.tl(), min_area);
      std::erase_if(cands, [&](const Blob& b) { return !inside(f.to_face(b.centroid), ns0, ns1, nt0, nt1); });
      const auto pair = best_nostril_pair(cands, f, {0.1 * d, 0.7 * d, 0.2 * d, 1e18, max_area_ratio});
      if (pair) return NostrilPair{cands[pair->first], cands[pair->second], static_cast<int>(rung)};
    }
    return std::nullopt;
  };
  if (window_rect(f, -0.45 * d, 0.45 * d, nt0, nt1, bounds).area() == 0) return why = "nose outside the image", std::nullopt;
  auto nostrils = nostril_pair(0.45 * d, 4);
  // A head turned beyond about 25 degrees: its far nostril is a thin crescent (a fifth of the
  // near one's area) beyond 0.45 d of the eyes' midpoint, and the window above pairs the near
  // nostril with a milder shade below the nose. A pair in a wider window wins when it is
  // darker (found at a darker threshold) and keeps one of the nostrils (not a moustache's
  // two ends below them).
  if (nostrils && nostrils->rung > 0)
    if (auto wide = nostril_pair(0.6 * d, 8); wide && wide->rung < nostrils->rung) {
      const auto within = [](const Blob& a, const Blob& b) { return b.box.contains(cv::Point(a.centroid)); };
      if (within(wide->r, nostrils->r) || within(wide->r, nostrils->l) || within(wide->l, nostrils->r) || within(wide->l, nostrils->l))
        nostrils = std::move(wide);
    }
  // A small, softly lit face's nostrils are soft shades no darker than three quarters of the
  // face's luma, but darker than the skin around them: the luma's black-hat at about a
  // nostril pair's size. Only a frontal pair, symmetric about the eyes' midline (a turned
  // head's shaded nose side and cheek make pairs there too).
  if (!nostrils) nostrils = soft_nostril_pair(ycrcb, f, d, c, min_area);
  if (!nostrils) nostrils = nostrils_on_nose_base(ycrcb, f, d);
  if (!nostrils) return why = "no nostrils below the eyes", std::nullopt;
  LowerFace out;
  out.nostrils_on_nose_base = nostrils->rung == kNoseBaseRung;
  out.nostril_r = std::move(nostrils->r);
  out.nostril_l = std::move(nostrils->l);
  out.nostrils_union = out.nostril_r;
  out.nostrils_union.pixels.insert(out.nostrils_union.pixels.end(), out.nostril_l.pixels.begin(), out.nostril_l.pixels.end());
  out.nostrils_union.box |= out.nostril_l.box;
  const double t_nose = 0.5 * (f.to_face(out.nostril_r.centroid).y + f.to_face(out.nostril_l.centroid).y);

  // Mouth: the largest lip-red (or dark, for an open mouth) object below the nostrils.
  const double ms0 = -0.85 * d, ms1 = 0.85 * d, mt0 = t_nose + 0.12 * d, mt1 = t_nose + 1.0 * d;
  const cv::Rect mr = window_rect(f, ms0, ms1, mt0, mt1, bounds);
  if (mr.area() == 0) return why = "mouth outside the image", std::nullopt;
  const Masks m = compute_masks(ycrcb, mr, c, s);
  // Lip-red, or not face-coloured at all (an open mouth, teeth, lips close to the face's
  // own colour on a darker skin), speckle removed.
  cv::Mat not_skin;
  cv::morphologyEx(~m.skin, not_skin, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  cv::Mat lips = lip_mask(ycrcb, mr, c, s) | not_skin;
  cv::morphologyEx(lips, lips, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  if (!face_region.empty()) lips &= face_region(mr);
  auto mouths = blobs_of(lips, mr.tl(), min_area * 4);
  std::erase_if(mouths, [&](const Blob& b) { return !inside(f.to_face(b.centroid), -0.5 * d, 0.5 * d, mt0, mt1); });
  const auto largest = std::max_element(mouths.begin(), mouths.end(), [](const Blob& a, const Blob& b) { return a.area() < b.area(); });
  // No lip object, or one too narrow for a mouth: the dark line between the lips.
  std::optional<Blob> line_mouth;
  if (largest == mouths.end() || extent_of(*largest, f).width() < 0.35 * d) {
    const double mid_s = 0.5 * (f.to_face(out.nostril_r.centroid).x + f.to_face(out.nostril_l.centroid).x);
    line_mouth = mouth_from_dark_line(ycrcb, f, d, c, mid_s, t_nose + 0.15 * d, t_nose + 0.9 * d, mr, min_area * 4);
  }
  if (!line_mouth && largest == mouths.end()) return why = "no mouth below the nose", std::nullopt;
  out.mouth = line_mouth ? *line_mouth : *largest;
  // A smile shows teeth between the lips: the other lip objects over the largest one's span,
  // close above or below it, are the same mouth.
  {
    const Extent le = extent_of(out.mouth, f);
    const cv::Point2d lc = f.to_face(out.mouth.centroid);
    for (auto it = mouths.begin(); it != mouths.end() && !line_mouth; ++it) {
      if (it == largest) continue;
      const cv::Point2d q = f.to_face(it->centroid);
      if (q.x < le.s_min - 0.1 * d || q.x > le.s_max + 0.1 * d || std::abs(q.y - lc.y) > 0.4 * d) continue;
      out.mouth.pixels.insert(out.mouth.pixels.end(), it->pixels.begin(), it->pixels.end());
      out.mouth.box |= it->box;
    }
    summarise(out.mouth);
  }
  const Extent me = extent_of(out.mouth, f);
  if (me.width() < 0.35 * d || me.width() > 1.6 * d) return why = "the mouth's width is not a mouth's", std::nullopt;
  return out;
}

// Everything from the found blobs: the points, their confidence, the assumptions.
FaceAnalysis points_from(const TrackedFeatures& tf, const LowerFace& low, const cv::Mat& ycrcb, const cv::Mat& luma, const PfpeSettings& s,
                         std::string& why, bool& ok) {
  FaceAnalysis a;
  a.assumptions = tf.assumptions;
  a.face_box = tf.face_box;
  ok = false;
  const FaceFrame& f = tf.frame;
  auto& pts = a.points;
  auto br = brow_points(tf.blobs[brow_r], f, true);
  auto bl = brow_points(tf.blobs[brow_l], f, false);
  const auto er = eye_points(tf.blobs[eye_r], f, true, ycrcb, tf.colour, s);
  const auto el = eye_points(tf.blobs[eye_l], f, false, ycrcb, tf.colour, s);
  const auto mo = mouth_points(low.mouth, f, s.lip_point_offset,
                               f.to_face(0.5 * (low.nostril_r.centroid + low.nostril_l.centroid)).x);
  if (!er || !el || !mo) return why = "eye or mouth outline not measurable", a;
  // Each brow above its own eye (a brow lies about a quarter of the eye distance above it;
  // raised or lowered, between an eighth and nine tenths): otherwise the features are not a
  // face's, or a search took one for another, and an answer would be invented points.
  for (const auto& [brow, eye] : {std::pair{brow_r, eye_r}, std::pair{brow_l, eye_l}}) {
    const double above = f.to_face(tf.blobs[eye].centroid).y - f.to_face(tf.blobs[brow].centroid).y;
    if (above < 0.12 * tf.eye_distance || above > 0.9 * tf.eye_distance) return why = "(c) a brow is not above its eye", a;
  }
  // The eyes alike: a turned head narrows the far one, but an eye much wider than the other
  // has taken in something beside it (hair, the face's edge, the background).
  const double wr = std::hypot(er->outer.x - er->inner.x, er->outer.y - er->inner.y);
  const double wl = std::hypot(el->outer.x - el->inner.x, el->outer.y - el->inner.y);
  if (wr > 1.8 * wl || wl > 1.8 * wr || wr + wl > 1.4 * tf.eye_distance) return why = "(c) the eyes are not alike", a;
  // The outer eye corners lie under the brows' outer parts, not beyond them.
  const double reach = 0.18 * tf.eye_distance;
  if (f.to_face(er->outer).x < f.to_face(br.outer).x - reach || f.to_face(el->outer).x > f.to_face(bl.outer).x + reach)
    return why = "(c) an eye reaches past its brow", a;
  // The mouth level across the face and under the nose: a beard, a collar or the chin's
  // shadow taken for the mouth is askew or off to one side.
  {
    const cv::Point2d mr = f.to_face(mo->right), ml = f.to_face(mo->left);
    const double nose_s = f.to_face(0.5 * (low.nostril_r.centroid + low.nostril_l.centroid)).x;
    if (std::abs(ml.y - mr.y) > 0.35 * (ml.x - mr.x) || std::abs(0.5 * (ml.x + mr.x) - nose_s) > 0.3 * tf.eye_distance)
      return why = "the mouth is not level under the nose", a;
  }
  // Confidence: how alike the paired features are (area ratio), per group.
  auto pair_conf = [](const Blob& x, const Blob& y) { return static_cast<float>(std::clamp(1.5 - 0.5 * area_ratio(x, y), 0.2, 1.0)); };
  const float cb = pair_conf(tf.blobs[brow_r], tf.blobs[brow_l]);
  const float ce = pair_conf(tf.blobs[eye_r], tf.blobs[eye_l]);
  const float cn = low.nostrils_on_nose_base ? 0.3f : pair_conf(low.nostril_r, low.nostril_l);
  const double mouth_centre = f.to_face(0.5 * (mo->right + mo->left)).x;
  const float cm = static_cast<float>(std::clamp(1.0 - std::abs(mouth_centre) / (0.5 * tf.eye_distance), 0.2, 1.0));
  // The reported tails go on where the brow fades; the checks above used the objects' ends.
  br.outer = extend_brow_tail(br, tf.blobs[brow_r], luma, tf.colour.y, 0.15 * tf.eye_distance);
  bl.outer = extend_brow_tail(bl, tf.blobs[brow_l], luma, tf.colour.y, 0.15 * tf.eye_distance);
  pts.set(P::brow_r_outer, vec(br.outer), cb);
  pts.set(P::brow_r_mid, vec(br.mid), cb);
  pts.set(P::brow_r_inner, vec(br.inner), cb);
  pts.set(P::brow_l_outer, vec(bl.outer), cb);
  pts.set(P::brow_l_mid, vec(bl.mid), cb);
  pts.set(P::brow_l_inner, vec(bl.inner), cb);
  pts.set(P::eye_r_outer, vec(er->outer), ce);
  pts.set(P::eye_r_inner, vec(er->inner), ce);
  pts.set(P::eye_l_outer, vec(el->outer), ce);
  pts.set(P::eye_l_inner, vec(el->inner), ce);
  pts.set(P::lid_r_upper, vec(er->upper), ce);
  pts.set(P::lid_r_lower, vec(er->lower), ce);
  pts.set(P::lid_l_upper, vec(el->upper), ce);
  pts.set(P::lid_l_lower, vec(el->lower), ce);
  pts.set(P::nostril_r, vec(dark_centroid(low.nostril_r, luma, tf.colour.y)), cn);
  pts.set(P::nostril_l, vec(dark_centroid(low.nostril_l, luma, tf.colour.y)), cn);
  pts.set(P::mouth_r, vec(mo->right), cm);
  pts.set(P::mouth_l, vec(mo->left), cm);
  pts.set(P::lip_upper_r, vec(mo->upper_r), cm);
  pts.set(P::lip_upper_l, vec(mo->upper_l), cm);
  pts.set(P::lip_lower_r, vec(mo->lower_r), cm);
  pts.set(P::lip_lower_l, vec(mo->lower_l), cm);
  ok = true;
  return a;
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

}  // namespace

namespace {
// Where a periodic re-detection looks: the tracked face with a margin of a quarter of its
// size (a face moves little in the frames of a track that held).
cv::Rect redetection_crop(const cv::Rect& face_box, const cv::Size& size) {
  return grow(face_box, std::max(face_box.width, face_box.height) / 4, size);
}

// Features found in a crop, moved to the frame's coordinates (the crop's corner at `off`).
void offset_features(TrackedFeatures& tf, cv::Point off) {
  const cv::Point2d offd(off.x, off.y);
  tf.frame.origin += offd;
  tf.face_box += off;
  for (auto& b : tf.blobs) {
    for (auto& p : b.pixels) p += off;
    b.box += off;
    b.centroid += offd;
  }
}
}  // namespace

Result<FaceAnalysis> PfpeExtractor::analyze(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  const PfpeSettings& s = settings_;
  const cv::Size size = bgr.size();
  State& st = *state_;

  // A background re-detection that is done: a face found replaces the track's features (it
  // saw a frame or two ago: the tracking search's windows allow for that motion); none found
  // makes this frame a full detection.
  take_background_answer(false);
  // Time for the periodic re-detection, beside the tracking: on a crop around the tracked
  // face (as below), on the worker, while this frame is tracked.
  if (s.background_redetection && s.tracking && st.last && s.redetect_interval > 0 && !st.pending.valid() &&
      st.frames_since_detection >= s.redetect_interval) {
    const cv::Rect around = redetection_crop(st.last->face_box, size);
    if (around.width >= 64 && around.height >= 48) {
      if (!st.background) st.background = make_background_extractor(s);
      st.background->state_->region_tolerance = st.region_tolerance;
      st.frames_since_detection = 0;
      st.pending_stale = false;
      st.pending = std::async(std::launch::async, [crop = bgr(around).clone(), off = around.tl(), bg = st.background.get()]() {
        // Scheduled as idle work (SCHED_IDLE: it runs only when nothing else wants the CPU):
        // the tracking of the next frames, and on a shared machine the decoder's work, go
        // first; the detection takes the idle time between frames.
        const sched_param idle{};
        (void)::sched_setscheduler(0, SCHED_IDLE, &idle);
        std::optional<TrackedFeatures> out;
        if (bg->analyze(crop) && bg->state_->last) {
          out = *bg->state_->last;
          offset_features(*out, off);
        }
        return out;
      });
    }
  }

  // --- Tracking: the same searches, only in windows around the last features. ---
  // (A re-detection still running beside the tracking when the next one is due: tracked on,
  // the one running will answer.)
  if (s.tracking && st.last &&
      (s.redetect_interval <= 0 || st.frames_since_detection < s.redetect_interval || st.pending.valid())) {
    const TrackedFeatures& prev = *st.last;
    const int margin = static_cast<int>(std::lround(s.track_margin * prev.eye_distance)) + 2;
    cv::Rect all = grow(prev.face_box, 0, size);
    // Only the face's box is converted: the rest of the frame is never looked at.
    // Only the face is converted: every window of this frame's searches lies in `work`.
    const double d0 = prev.eye_distance;
    const cv::Rect work = grow(window_rect(prev.frame, -1.3 * d0, 1.3 * d0, -0.9 * d0, 2.4 * d0, size), margin, size);
    // Outside `work` the frame reads as white: neither dark, face- nor lip-coloured. The
    // buffers persist between frames; only the last frame's work area is whitened again.
    if (st.ycrcb.size() != size) {
      st.ycrcb = cv::Mat(size, CV_8UC3, cv::Scalar(255, 128, 128));
      st.luma = cv::Mat(size, CV_8UC1, cv::Scalar(255));
    } else {
      st.ycrcb(st.last_work).setTo(cv::Scalar(255, 128, 128));
      st.luma(st.last_work).setTo(cv::Scalar(255));
    }
    st.last_work = work;
    cv::Mat& ycrcb = st.ycrcb;
    cv::Mat& luma = st.luma;
    {
      cv::Mat roi = ycrcb(work), lroi = luma(work);
      cv::cvtColor(bgr(work), roi, cv::COLOR_BGR2YCrCb);
      cv::extractChannel(roi, lroi, 0);
    }
    TrackedFeatures tf = prev;
    // The face colour follows the lighting: the skin between the eyes and the nose.
    const cv::Rect bridge = window_rect(prev.frame, -0.12 * prev.eye_distance, 0.12 * prev.eye_distance, 0.12 * prev.eye_distance,
                                        0.3 * prev.eye_distance, size) & work;
    bool lost = bridge.area() < 4;
    if (!lost) {
      const FaceColour now = median_colour(ycrcb, bridge);
      if (std::abs(now.cr - prev.colour.cr) < s.chroma_tolerance && std::abs(now.cb - prev.colour.cb) < s.chroma_tolerance)
        tf.colour.y = now.y;
      else
        lost = true;
    }
    const int min_area = std::max(3, static_cast<int>(prev.eye_distance * prev.eye_distance * 0.0008));
    for (int k = brow_r; k <= eye_l && !lost; ++k) {
      const Blob& old = prev.blobs[static_cast<std::size_t>(k)];
      const cv::Rect win = grow(old.box, margin, size) & work;
      if (win.area() == 0) {
        lost = true;
        break;
      }
      // The mask over the window and half a black-hat kernel around it, so that the window's
      // border does not change what counts as dark inside it.
      const cv::Rect padded = grow(win, prev.blackhat_kernel / 2 + 1, size) & work;
      const cv::Mat objects = object_mask(ycrcb, luma, padded, tf.colour, s, prev.blackhat_kernel)(win - padded.tl());
      auto cands = blobs_of(objects, win.tl(), min_area);
      // The candidate nearest the old centroid with a similar size, not cut by the window.
      const Blob* best = nullptr;
      double best_d = 1e18;
      for (const auto& b : cands) {
        const double r = b.area() / static_cast<double>(old.area());
        if (r < 0.5 || r > 2.0) continue;
        const cv::Point2d dd = b.centroid - old.centroid;
        const double dist = std::hypot(dd.x, dd.y);
        if (dist < best_d) best_d = dist, best = &b;
      }
      if (!best || best_d > margin || (best->box & win) != best->box ||
          best->box.x == win.x || best->box.y == win.y || best->box.br().x == win.br().x || best->box.br().y == win.br().y) {
        lost = true;
        break;
      }
      tf.blobs[static_cast<std::size_t>(k)] = *best;
    }
    if (!lost) {
      tf.frame = frame_from_eyes(tf.blobs[eye_r], tf.blobs[eye_l]);
      const cv::Point2d de = tf.blobs[eye_l].centroid - tf.blobs[eye_r].centroid;
      tf.eye_distance = std::hypot(de.x, de.y);
      std::string why;
      const auto low = std::abs(tf.eye_distance / prev.eye_distance - 1) < 0.2
                           ? find_lower_face(ycrcb, tf.frame, tf.eye_distance, tf.colour, s, why)
                           : std::nullopt;
      if (low) {
        tf.blobs[nostrils] = low->nostrils_union;
        tf.blobs[mouth] = low->mouth;
        const cv::Point2d shift = tf.frame.origin - prev.frame.origin;
        tf.face_box = cv::Rect(all.x + static_cast<int>(shift.x), all.y + static_cast<int>(shift.y), all.width, all.height) &
                      cv::Rect(cv::Point(0, 0), size);
        bool ok = false;
        FaceAnalysis a = points_from(tf, *low, ycrcb, luma, s, why, ok);
        if (ok) {
          a.tracked = true;
          st.last = tf;
          ++st.frames_since_detection;
          return a;
        }
      }
    }
    // Lost: a full detection, below, unless the caller has a faster answer for this frame.
    if (!s.detect_when_track_lost) {
      st.last.reset();
      st.frames_since_detection = 0;
      st.pending_stale = st.pending.valid();
      return no_face("pfpe lost its track");
    }
  }
  // A periodic re-detection (the track still holds) looks only around the face it tracks:
  // the same steps on a crop with that face at its centre (a margin of a quarter of its size:
  // a face moves little in 60 frames of a track that held), a fraction of the work. When
  // that finds nothing, the whole frame.
  std::optional<cv::Rect> around;
  if (s.tracking && st.last && s.redetect_interval > 0 && st.frames_since_detection >= s.redetect_interval) {
    around = redetection_crop(st.last->face_box, size);
  }
  st.last.reset();
  st.frames_since_detection = 0;
  st.pending_stale = st.pending.valid();  // this detection is newer than a background one
  if (around && around->width >= 64 && around->height >= 48 && around->area() * 5 < size.area() * 4) {
    auto a = detect(bgr(*around));
    if (a) {
      const cv::Point off = around->tl();
      for (std::size_t k = 0; k < kFeaturePointCount; ++k)
        if (a->points.valid(static_cast<FeaturePointId>(k))) a->points.position[k] += Vec2(off.x, off.y);
      a->face_box += off;
      a->assumptions.face_area_fraction *= around->area() / static_cast<double>(size.area());
      offset_features(*st.last, off);
      return a;
    }
    st.last.reset();
  }
  return detect(bgr);
}

namespace {

struct DetectedFace {
  FaceAnalysis analysis;
  TrackedFeatures features;
};

// The brows (right, left) over a pair of eyes found first, each as the darkest band of skin
// above its eye (brow_above), in the eyes' own frame.
std::optional<std::pair<Blob, Blob>> brows_above_eyes(const cv::Mat& luma, const Blob& eye_r_blob, const Blob& eye_l_blob,
                                                      const cv::Size& size) {
  const FaceFrame ef = frame_from_eyes(eye_r_blob, eye_l_blob);
  const cv::Point2d between = eye_l_blob.centroid - eye_r_blob.centroid;
  const double d = std::hypot(between.x, between.y);
  auto br = brow_above(luma, ef, eye_r_blob, d, size), bl = brow_above(luma, ef, eye_l_blob, d, size);
  if (!br || !bl) return std::nullopt;
  return std::pair{std::move(*br), std::move(*bl)};
}

// The eye detector's boxes in a face region's upper part. One run a frame when it can: the
// stricter region tolerances' regions lie inside the paper's, and take the boxes inside theirs.
struct EyeDetector {
  cv::CascadeClassifier* cascade = nullptr;  // null: off
  struct Search {
    cv::Rect region;
    std::vector<cv::Rect> boxes;
  };
  std::vector<Search> searches;  // this frame's runs
  std::vector<cv::Rect> boxes(const cv::Mat& luma, const cv::Rect& face_box) {
    // The eyes lie in the upper 60% of a face region (one that took in the neck too); an
    // eye's box is an eighth to a third of the region's width.
    const cv::Rect upper = cv::Rect(face_box.x, face_box.y, face_box.width, face_box.height * 6 / 10) & cv::Rect(cv::Point(0, 0), luma.size());
    const int min_side = std::max(12, face_box.width / 8), max_side = std::max(min_side + 1, face_box.width / 3);
    std::vector<cv::Rect> found;
    for (const Search& earlier : searches)
      if ((earlier.region & upper) == upper) {
        for (const cv::Rect& b : earlier.boxes)
          if ((b & upper) == b && b.width >= min_side && b.width <= max_side) found.push_back(b);
        return found;
      }
    if (upper.area() > 0) cascade->detectMultiScale(luma(upper), found, 1.2, 3, 0, {min_side, min_side}, {max_side, max_side});
    for (auto& b : found) b += upper.tl();
    searches.push_back({upper, found});
    return found;
  }
};

// An eye's object inside the detector's box: the pixels of the box's middle (its top holds
// the brow, its sides skin) darker than halfway from the darkest of them to the face's luma,
// the component nearest the box's centre for its size.
std::optional<Blob> eye_in_box(const cv::Mat& luma, const cv::Rect& box, double face_luma) {
  const cv::Rect middle = cv::Rect(box.x + box.width * 15 / 100, box.y + box.height * 25 / 100, box.width * 70 / 100, box.height * 55 / 100) &
                          cv::Rect(cv::Point(0, 0), luma.size());
  if (middle.area() < 16) return std::nullopt;
  double darkest = 0;
  cv::minMaxLoc(luma(middle), &darkest);
  if (darkest >= face_luma) return std::nullopt;
  const cv::Mat dark = luma(middle) < darkest + 0.5 * (face_luma - darkest);
  auto parts = blobs_of(dark, middle.tl(), 4);
  const cv::Point2d c(box.x + 0.5 * box.width, box.y + 0.5 * box.height);
  std::optional<Blob> best;
  double best_score = 1e18;
  for (auto& b : parts) {
    const double score = std::hypot(b.centroid.x - c.x, b.centroid.y - c.y) / std::sqrt(static_cast<double>(b.area()));
    if (score < best_score) best_score = score, best = std::move(b);
  }
  return best;
}

// The eye pair among the detector's boxes (axis: the face's frame): side by side, alike in
// size, 1..3.5 box widths apart (an eye's box is about 1.5 eye widths; eye centres are 2.5
// eye widths apart) and 0.2..0.7 of the face region's width.
std::optional<std::array<cv::Rect, 2>> eye_box_pair(const std::vector<cv::Rect>& boxes, const FaceFrame& axis, const cv::Rect& face_box) {
  const auto centre = [&](const cv::Rect& r) { return axis.to_face(cv::Point2d(r.x + 0.5 * r.width, r.y + 0.5 * r.height)); };
  double best_score = 1e18;
  std::optional<std::array<cv::Rect, 2>> best;
  for (std::size_t i = 0; i < boxes.size(); ++i)
    for (std::size_t j = i + 1; j < boxes.size(); ++j) {
      const auto a = centre(boxes[i]), b = centre(boxes[j]);
      const double w = 0.5 * (boxes[i].width + boxes[j].width), ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y);
      const double ratio = std::max(boxes[i].width, boxes[j].width) / static_cast<double>(std::min(boxes[i].width, boxes[j].width));
      if (ds < 1.0 * w || ds > 3.5 * w || dt > 0.3 * ds || ratio > 1.6) continue;
      if (ds < 0.2 * face_box.width || ds > 0.7 * face_box.width) continue;
      const double score = std::abs(ds / w - 1.8) + 2.0 * dt / ds + 0.5 * (ratio - 1);
      if (score < best_score) best_score = score, best = a.x < b.x ? std::array{boxes[i], boxes[j]} : std::array{boxes[j], boxes[i]};
    }
  return best;
}

// The paper's steps 2-5 on one frame (converted to YCrCb, and its luma) whose `centre` has
// the face colour `colour`, with face-coloured meaning within `region_tolerance` of it.
Result<DetectedFace> detect_face(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& centre, const FaceColour& colour,
                                 const PfpeSettings& s, int region_tolerance, EyeDetector& eye_detector) {
  const cv::Size size = ycrcb.size();
  AssumptionReport rep;
  // 2. Chrominance threshold, then the largest face-coloured region at the centre.
  cv::Mat skin = skin_mask(ycrcb, colour, region_tolerance);
  cv::morphologyEx(skin, skin, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(skin, labels, stats, centroids, 8, CV_32S);
  int face_label = -1, face_area = 0;
  for (int k = 1; k < n; ++k) {
    const cv::Rect box(stats.at<int>(k, cv::CC_STAT_LEFT), stats.at<int>(k, cv::CC_STAT_TOP), stats.at<int>(k, cv::CC_STAT_WIDTH),
                       stats.at<int>(k, cv::CC_STAT_HEIGHT));
    const int area = stats.at<int>(k, cv::CC_STAT_AREA);
    if ((box & centre).area() > 0 && area > face_area) face_area = area, face_label = k;
  }
  if (face_label < 0) return no_face("(a) no face-coloured region at the image centre");
  const cv::Rect face_box(stats.at<int>(face_label, cv::CC_STAT_LEFT), stats.at<int>(face_label, cv::CC_STAT_TOP),
                          stats.at<int>(face_label, cv::CC_STAT_WIDTH), stats.at<int>(face_label, cv::CC_STAT_HEIGHT));
  rep.face_centred = true;
  // Holes and the hollows of the contour filled, the outline smoothed (inside the box only).
  cv::Mat region = (labels(face_box) == face_label);
  cv::Mat filled = region.clone();
  fill_holes(filled);
  const int k = std::max(3, (std::min(face_box.width, face_box.height) / 10) | 1);
  cv::morphologyEx(filled, filled, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  fill_holes(filled);
  rep.face_area_fraction = cv::countNonZero(filled) / static_cast<double>(size.area());
  rep.face_large_enough = rep.face_area_fraction >= 1.0 / 16.0;
  if (!rep.face_large_enough) return no_face("(b) the face covers less than 1/16 of the image");
  // The face's axis from the region's second moments (the neck, when seen, lies on it too).
  const cv::Moments mom = cv::moments(filled, true);
  const double theta = 0.5 * std::atan2(2 * mom.mu11, mom.mu20 - mom.mu02);  // major axis from +x
  cv::Point2d up(std::cos(theta), std::sin(theta));
  if (up.y > 0) up = -up;  // (e): the axis points up, within 90 degrees of vertical
  FaceFrame axis;
  axis.origin = cv::Point2d(face_box.x + mom.m10 / mom.m00, face_box.y + mom.m01 / mom.m00);
  axis.y = -up;
  axis.x = cv::Point2d(-axis.y.y, axis.y.x);
  if (axis.x.x < 0) axis.x = -axis.x;  // keep x toward the image's right
  // 3. Special objects: inside the face, not face-coloured or darker than the face.
  cv::Mat inner;
  cv::erode(filled, inner, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  const int kb = std::max(5, (std::min(face_box.width, face_box.height) / 9) | 1);
  const int min_area = std::max(4, static_cast<int>(face_area * 0.0004));
  std::vector<Blob> blobs;
  std::size_t ibr = 0, ibl = 0, ier = 0, iel = 0;
  // 4. Eyebrows: the highest pair of long special objects, side by side, with an eye below
  // each (wrinkles and shadows above the brows have none). Returns whether it found them.
  auto collect_candidates = [&](const std::vector<Blob>& objects) {
    blobs = objects;
    // Brows fused with their eyes: both halves join the candidates (the whole stays too).
    for (std::size_t i = 0; i < blobs.size(); ++i) blobs[i].id = static_cast<int>(i);
    for (std::size_t i = 0, n_before = blobs.size(); i < n_before; ++i)
      if (auto parts = split_brow_and_eye(blobs[i], axis)) {
        parts->first.parent_id = parts->second.parent_id = blobs[i].id;
        parts->first.id = static_cast<int>(blobs.size());
        parts->second.id = static_cast<int>(blobs.size() + 1);
        blobs.push_back(std::move(parts->first));
        blobs.push_back(std::move(parts->second));
      }
    std::sort(blobs.begin(), blobs.end(), [&](const Blob& x, const Blob& y) { return axis.to_face(x.centroid).y < axis.to_face(y.centroid).y; });
  };
  auto find_brows_and_eyes = [&](const std::vector<Blob>& objects) {
    collect_candidates(objects);
    std::vector<Extent> ext;
    for (const auto& b : blobs) ext.push_back(extent_of(b, axis));
    // The eye below a brow: the largest object not farther below than the brow's width (not
    // the brow's own whole or part).
    auto eye_below = [&](std::size_t brow, std::size_t other) -> std::optional<std::size_t> {
      const auto c = axis.to_face(blobs[brow].centroid);
      const double w = ext[brow].width();
      std::optional<std::size_t> best;
      for (std::size_t j = 0; j < blobs.size(); ++j) {
        if (j == brow || j == other || blobs[j].id == blobs[brow].parent_id || blobs[j].parent_id == blobs[brow].id) continue;
        const auto q = axis.to_face(blobs[j].centroid);
        if (q.y <= c.y + 0.1 * w || q.y > c.y + 1.0 * w || std::abs(q.x - c.x) > 0.5 * w) continue;
        if (ext[j].width() < 0.4 * w || ext[j].width() > 1.6 * w) continue;
        if (!best || blobs[j].area() > blobs[*best].area()) best = j;
      }
      return best;
    };
    for (std::size_t i = 0; i < blobs.size(); ++i) {
      if (ext[i].width() < 1.5 * ext[i].height()) continue;  // a brow is long and thin
      for (std::size_t j = i + 1; j < blobs.size(); ++j) {
        if (ext[j].width() < 1.3 * ext[j].height()) continue;
        const auto a = axis.to_face(blobs[i].centroid), b = axis.to_face(blobs[j].centroid);
        const double ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y), w = std::max(ext[i].width(), ext[j].width());
        if (ds < 1.1 * w || ds > 4.0 * w || dt > 0.35 * ds || area_ratio(blobs[i], blobs[j]) > 3.5) continue;
        std::size_t r = i, l = j;
        if (a.x > b.x) std::swap(r, l);  // the subject's right is on the image's left
        const auto er = eye_below(r, l), el = eye_below(l, r);
        if (!er || !el || *er == *el) continue;
        ibr = r, ibl = l, ier = *er, iel = *el;
        return true;
      }
    }
    return false;
  };
  // The paper's one threshold first; then milder contrast (faint brows), then stricter
  // (brows, eyes and the shadows between them merged into one object: the junctions are
  // fainter than the features).
  constexpr std::array<double, 5> kContrastScales{1.0, 0.7, 0.5, 1.5, 2.2};
  // Each rung's objects (not larger than an eighth of the face), found when first needed and
  // kept for the second axis.
  std::array<std::optional<std::vector<Blob>>, kContrastScales.size()> rungs;
  const ObjectEvidence evidence = object_evidence(ycrcb, luma, face_box, colour, s, kb);
  const auto rung_objects = [&](std::size_t r) -> const std::vector<Blob>& {
    if (!rungs[r]) {
      rungs[r] = blobs_of(inner & evidence.objects(s.dark_contrast * kContrastScales[r], colour), face_box.tl(), min_area);
      std::erase_if(*rungs[r], [&](const Blob& b) { return b.area() > face_area / 8; });
    }
    return *rungs[r];
  };
  const std::vector<Blob>& paper_objects = rung_objects(0);
  // Faint brows (light, thin or sparse hair) make no special object, or one too weak to pair:
  // then the eyes first, as the paper's brow test would have them (a similar pair side by
  // side), and each brow as the darkest band of skin above its eye.
  auto eyes_first = [&](const std::vector<Blob>& objects) {
    collect_candidates(objects);
    std::vector<Extent> ext;
    for (const auto& b : blobs) ext.push_back(extent_of(b, axis));
    double best_score = 1e18;
    std::optional<std::array<std::size_t, 2>> eyes;
    for (std::size_t i = 0; i < blobs.size(); ++i) {
      if (ext[i].width() < 1.2 * ext[i].height()) continue;
      for (std::size_t j = i + 1; j < blobs.size(); ++j) {
        if (ext[j].width() < 1.2 * ext[j].height()) continue;
        const auto a = axis.to_face(blobs[i].centroid), b = axis.to_face(blobs[j].centroid);
        const double ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y), w = 0.5 * (ext[i].width() + ext[j].width());
        const double sizes = area_ratio(blobs[i], blobs[j]);
        const double width_ratio = std::max(ext[i].width(), ext[j].width()) / std::min(ext[i].width(), ext[j].width());
        // Eye centres are about 2.5 eye widths apart, and a face box holds about 3.5 of them.
        if (ds < 1.6 * w || ds > 4.0 * w || dt > 0.3 * ds || sizes > 3.0 || width_ratio > 1.8) continue;
        if (ds < 0.2 * face_box.width || ds > 0.7 * face_box.width) continue;
        const double score = std::abs(ds / w - 2.5) + 0.5 * (sizes - 1) + 2.0 * dt / ds;
        if (score < best_score) best_score = score, eyes = std::array<std::size_t, 2>{i, j};
      }
    }
    if (eyes) {
      std::size_t r = (*eyes)[0], l = (*eyes)[1];
      if (axis.to_face(blobs[r].centroid).x > axis.to_face(blobs[l].centroid).x) std::swap(r, l);
      if (auto brows = brows_above_eyes(luma, blobs[r], blobs[l], size)) {
        ier = r, iel = l;
        blobs.push_back(std::move(brows->first));
        ibr = blobs.size() - 1;
        blobs.push_back(std::move(brows->second));
        ibl = blobs.size() - 1;
        return true;
      }
    }
    return false;
  };
  // No eyes among the special objects: the eye detector's pair, then each brow as in the
  // eyes-first search.
  bool eyes_by_detector = false;
  auto eyes_from_detector = [&]() {
    if (!eye_detector.cascade) return false;
    const auto pair = eye_box_pair(eye_detector.boxes(luma, face_box), axis, face_box);
    if (!pair) return false;
    auto er = eye_in_box(luma, (*pair)[0], colour.y), el = eye_in_box(luma, (*pair)[1], colour.y);
    if (!er || !el) return false;
    auto brows = brows_above_eyes(luma, *er, *el, size);
    if (!brows) return false;
    for (auto* b : {&*er, &*el, &brows->first, &brows->second}) blobs.push_back(std::move(*b));
    ier = blobs.size() - 4, iel = blobs.size() - 3, ibr = blobs.size() - 2, ibl = blobs.size() - 1;
    return eyes_by_detector = true;
  };
  // The region's axis first. A region that took in hair, a neck or background beside the
  // face has its major axis anywhere (across the face when the region is wider than tall):
  // then the image's vertical, as a speaker sits in front of a camera.
  std::vector<FaceFrame> axes{axis};
  if (std::abs(axis.y.x) > std::sin(10.0 * M_PI / 180.0)) {
    FaceFrame upright = axis;
    upright.x = {1, 0};
    upright.y = {0, 1};
    axes.push_back(upright);
  }
  bool found = false;
  for (const FaceFrame& candidate : axes) {
    axis = candidate;
    for (std::size_t r = 0; r < kContrastScales.size() && !found; ++r) found = find_brows_and_eyes(rung_objects(r));
    if (!found) found = eyes_first(paper_objects);
    if (!found) found = eyes_from_detector();
    if (found) break;
  }
  if (!found) return no_face("(c) no eyebrows with eyes below them");
  rep.features_visible = true;
  // (d): an eye's box as dark as a brow is a lens, not an eye. The box, not the object: a
  // narrowed eye's object is its iris and lashes, dark, with the sclera and lid beside them.
  // Its upper quartile, not its mean: a deep-set eye in the socket's shade is dark on the
  // whole, but its sclera and lid are not (a lens: the quartile at 0.14 of the face's luma,
  // eyes from 0.45).
  const auto box_upper_quartile = [&](const Blob& b) {
    const cv::Mat box = luma(b.box & cv::Rect(cv::Point(0, 0), size));
    std::array<int, 256> hist{};
    for (int y = 0; y < box.rows; ++y)
      for (int x = 0; x < box.cols; ++x) ++hist[box.at<std::uint8_t>(y, x)];
    int v = 0;
    for (int acc = 0; v < 255 && (acc += hist[static_cast<std::size_t>(v)]) < 3 * box.rows * box.cols / 4;) ++v;
    return v;
  };
  rep.no_dark_glasses = box_upper_quartile(blobs[ier]) > 0.3 * colour.y && box_upper_quartile(blobs[iel]) > 0.3 * colour.y;
  if (!rep.no_dark_glasses) return no_face("(d) the eyes are hidden (dark glasses?)");

  TrackedFeatures tf;
  tf.colour = colour;
  tf.blobs[brow_r] = blobs[ibr];
  tf.blobs[brow_l] = blobs[ibl];
  tf.blobs[eye_r] = blobs[ier];
  tf.blobs[eye_l] = blobs[iel];
  tf.frame = frame_from_eyes(tf.blobs[eye_r], tf.blobs[eye_l]);
  const cv::Point2d de = tf.blobs[eye_l].centroid - tf.blobs[eye_r].centroid;
  tf.eye_distance = std::hypot(de.x, de.y);
  rep.axis_angle_deg = std::atan2(tf.frame.x.y, tf.frame.x.x) * 180.0 / M_PI;
  rep.axis_upright = std::abs(rep.axis_angle_deg) < 90.0;
  if (!rep.axis_upright) return no_face("(e) the face is upside down");
  // 5. Nostrils and mouth by facial proportions.
  std::string why;
  // The region a little grown: on a turned head the far mouth corner lies at its edge.
  cv::Mat face_region(size, CV_8U, cv::Scalar(0));
  filled.copyTo(face_region(face_box));
  const int grow_px = std::max(3, static_cast<int>(0.15 * tf.eye_distance) | 1);
  cv::dilate(face_region, face_region, cv::getStructuringElement(cv::MORPH_ELLIPSE, {grow_px, grow_px}));
  const auto low = find_lower_face(ycrcb, tf.frame, tf.eye_distance, colour, s, why, face_region);
  if (!low) return no_face(why);
  tf.blobs[nostrils] = low->nostrils_union;
  tf.blobs[mouth] = low->mouth;
  tf.face_box = face_box;
  tf.blackhat_kernel = kb;
  tf.assumptions = rep;
  bool ok = false;
  FaceAnalysis a = points_from(tf, *low, ycrcb, luma, s, why, ok);
  if (!ok) return no_face(why);
  a.eyes_from_eye_detector = eyes_by_detector;
  return DetectedFace{std::move(a), std::move(tf)};
}

}  // namespace

Result<FaceAnalysis> PfpeExtractor::detect(const cv::Mat& bgr) {
  const PfpeSettings& s = settings_;
  const cv::Size size = bgr.size();
  // --- Full detection, the paper's steps. ---
  cv::Mat ycrcb, luma;
  cv::cvtColor(bgr, ycrcb, cv::COLOR_BGR2YCrCb);
  cv::extractChannel(ycrcb, luma, 0);
  // 1. The face's colour: the centre 1/16 of the image (median: robust to the eyes in it).
  const cv::Rect centre(size.width * 3 / 8, size.height * 3 / 8, size.width / 4, size.height / 4);
  const FaceColour colour = median_colour(ycrcb, centre);
  if (!plausible_skin(colour)) return no_face("(a) the image centre is not face-coloured");
  // A background, neck or neighbour of nearly the face's colour that touches the face joins
  // its region, and the region's box and axis are then not the face's: when the paper's
  // tolerance finds no face, stricter ones may cut the face free. The answer reported is the
  // paper's tolerance's.
  // The tolerance that found the face last time goes first (the periodic re-detections of a
  // face against such a background would otherwise pay for every try each time).
  std::vector<int> tolerances;
  if (state_->region_tolerance > 0) tolerances.push_back(state_->region_tolerance);
  for (const double scale : {1.0, 0.6, 0.4}) {
    const int t = std::max(3, static_cast<int>(std::lround(scale * s.chroma_tolerance)));
    if (std::find(tolerances.begin(), tolerances.end(), t) == tolerances.end()) tolerances.push_back(t);
  }
  std::optional<Error> paper_failure;
  EyeDetector eye_detector;
  if (!state_->eye_cascade.empty()) eye_detector.cascade = &state_->eye_cascade;
  for (const int tolerance : tolerances) {
    auto found = detect_face(ycrcb, luma, centre, colour, s, tolerance, eye_detector);
    if (found) {
      state_->last = std::move(found->features);
      state_->region_tolerance = tolerance;
      return std::move(found->analysis);
    }
    if (found.error().code != ErrorCode::no_face) return found.error();
    if (tolerance == s.chroma_tolerance || !paper_failure) paper_failure = found.error();
  }
  state_->region_tolerance = 0;
  return *paper_failure;
}

}  // namespace mbasic::encoder
