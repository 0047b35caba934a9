// PFPE: the brow and eye points of their objects, and a brow found above an eye (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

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
  for (const auto& p : q)
    column[static_cast<std::size_t>(std::clamp(static_cast<int>(p.x - e.s_min), 0, cols - 1))].push_back(p.y);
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

namespace {

// One end of a brow (side -1: the low-s end, +1: the high-s end). An arch slopes at its
// ends, so the end cut is slanted in face coordinates: the extreme in s is a corner of it,
// and the mean t near that extreme lies off the centre line. Instead: the centre line's
// direction just inside the end (a least-squares line through the middles of `reach`
// columns of lo/hi, which start at s0, after the `skip` outermost ones), then the extreme of
// the end's pixels (those within `reach` of it in s) along that direction, pushed out half a
// pixel, at the mean of their offsets across it within `band` of the extreme.
cv::Point2d brow_end(const std::vector<cv::Point2d>& q, const std::vector<double>& lo, const std::vector<double>& hi,
                     double s0, int side, double skip, double reach, double band) {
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

}  // namespace

// Eyebrow: outer end, middle (top of the arch), inner end, on the brow's centre line.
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
    if (lo[static_cast<std::size_t>(i)] <= hi[static_cast<std::size_t>(i)])
      thick.push_back(hi[static_cast<std::size_t>(i)] - lo[static_cast<std::size_t>(i)] + 1);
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
cv::Point2d extend_brow_tail(const BrowPoints& brow, const Blob& b, const cv::Mat& luma, double face_luma,
                             double max_px) {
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

namespace {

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
    const bool differs =
        !shaded_skin(v, c, 0.5 * s.chroma_tolerance) &&
        (std::max(std::abs(v[1] - c.cr), std::abs(v[2] - c.cb)) > 0.5 * s.chroma_tolerance || v[0] > 1.15 * c.y);
    if (!differs) break;
    last = q;
  }
  return last;
}

}  // namespace

std::optional<EyePoints> eye_points(const Blob& b, const FaceFrame& f, bool right, const cv::Mat& ycrcb,
                                    const FaceColour& c, const PfpeSettings& s) {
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

// A brow as the darkest band of skin above an eye (eye-aligned frame f, eye distance d).
// Row by row up from the eye, over the eye's columns, the luma falls into the brow and
// rises onto the forehead; below the brow the lid is lighter again before the eye (a
// lowered brow lies only a sixth of d above the eye's centre, the socket's shade beside
// it). The brow's rows: the deepest dip of that row profile with lighter rows on both sides;
// the brow: the pixels of those rows darker than halfway up the dip, their largest long
// component.
std::optional<Blob> brow_above(const cv::Mat& luma, const FaceFrame& f, const Blob& eye, double d,
                               const cv::Size& bounds) {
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
      if (inside(f.to_face(cv::Point2d(p)), s0, s1, ta, tb) && luma.at<std::uint8_t>(p) < level)
        dark.at<std::uint8_t>(y, x) = 255;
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

}  // namespace mbasic::encoder::pfpe
