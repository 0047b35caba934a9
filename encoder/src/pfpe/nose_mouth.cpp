// PFPE: the nostrils and the mouth below the eyes, by facial proportions (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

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

namespace {

// Real lips are often barely redder than the skin (Cr 8-17 above it; the lip test wants
// more), and the lip mask is then empty or in pieces. What a closed or open mouth always
// shows is the dark line between the lips: the deepest valley of the luma's row profile over
// the midline below the nose, with lighter rows above (the upper lip, the philtrum) and below.
// The mouth's object: the pixels of the mouth's window darker than halfway from the valley
// to the face's luma, the component on the valley at the midline.
std::optional<Blob> mouth_from_dark_line(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                         double mid_s, double t0, double t1, const cv::Rect& window, int min_area) {
  const auto rows = median_row_profile(ycrcb, f, mid_s - 0.25 * d, mid_s + 0.25 * d, t0, t1, 4);
  if (!rows || rows->size() < 5) return std::nullopt;
  const std::vector<double>& profile = *rows;
  const auto valley =
      static_cast<std::size_t>(std::min_element(profile.begin() + 1, profile.end() - 1) - profile.begin());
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
      if (ds < lim.min_apart || ds > lim.max_apart || dt > lim.max_dt || std::abs(a.x + b.x) > lim.max_off_midline)
        continue;
      if (area_ratio(cands[i], cands[j]) > lim.max_area_ratio) continue;
      const double score = 0.5 * (a.y + b.y) + std::abs(a.x + b.x) + 2.0 * dt;
      if (score < best) best = score, pair = std::make_pair(i, j);
    }
  return pair;
}
std::optional<NostrilPair> soft_nostril_pair(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                             int min_area) {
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

// The nostril pair below the eyes (why: none).
std::optional<NostrilPair> find_nostrils(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                         std::string& why) {
  const cv::Size bounds = ycrcb.size();
  const int min_area = min_object_area(d);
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
  if (window_rect(f, -0.45 * d, 0.45 * d, nt0, nt1, bounds).area() == 0)
    return why = "nose outside the image", std::nullopt;
  auto nostrils = nostril_pair(0.45 * d, 4);
  // A head turned beyond about 25 degrees: its far nostril is a thin crescent (a fifth of the
  // near one's area) beyond 0.45 d of the eyes' midpoint, and the window above pairs the near
  // nostril with a milder shade below the nose. A pair in a wider window wins when it is
  // darker (found at a darker threshold) and keeps one of the nostrils (not a moustache's
  // two ends below them).
  if (nostrils && nostrils->rung > 0)
    if (auto wide = nostril_pair(0.6 * d, 8); wide && wide->rung < nostrils->rung) {
      const auto within = [](const Blob& a, const Blob& b) { return b.box.contains(cv::Point(a.centroid)); };
      if (within(wide->r, nostrils->r) || within(wide->r, nostrils->l) || within(wide->l, nostrils->r) ||
          within(wide->l, nostrils->l))
        nostrils = std::move(wide);
    }
  // A small, softly lit face's nostrils are soft shades no darker than three quarters of the
  // face's luma, but darker than the skin around them: the luma's black-hat at about a
  // nostril pair's size. Only a frontal pair, symmetric about the eyes' midline (a turned
  // head's shaded nose side and cheek make pairs there too).
  if (!nostrils) nostrils = soft_nostril_pair(ycrcb, f, d, c, min_area);
  if (!nostrils) nostrils = nostrils_on_nose_base(ycrcb, f, d);
  if (!nostrils) why = "no nostrils below the eyes";
  return nostrils;
}

// The mouth below the nostrils (at t_nose; mid_s: their midpoint across the face): the
// largest lip-red (or dark, for an open mouth) object, or the dark line between the lips.
std::optional<Blob> find_mouth(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                               const PfpeSettings& s, double t_nose, double mid_s, const cv::Mat& face_region,
                               std::string& why) {
  const cv::Size bounds = ycrcb.size();
  const int min_area = min_object_area(d);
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
  const auto largest =
      std::max_element(mouths.begin(), mouths.end(), [](const Blob& a, const Blob& b) { return a.area() < b.area(); });
  // No lip object, or one too narrow for a mouth: the dark line between the lips.
  std::optional<Blob> line_mouth;
  if (largest == mouths.end() || extent_of(*largest, f).width() < 0.35 * d) {
    line_mouth = mouth_from_dark_line(ycrcb, f, d, c, mid_s, t_nose + 0.15 * d, t_nose + 0.9 * d, mr, min_area * 4);
  }
  if (!line_mouth && largest == mouths.end()) return why = "no mouth below the nose", std::nullopt;
  Blob mouth_blob = line_mouth ? *line_mouth : *largest;
  // A smile shows teeth between the lips: the other lip objects over the largest one's span,
  // close above or below it, are the same mouth.
  {
    const Extent le = extent_of(mouth_blob, f);
    const cv::Point2d lc = f.to_face(mouth_blob.centroid);
    for (auto it = mouths.begin(); it != mouths.end() && !line_mouth; ++it) {
      if (it == largest) continue;
      const cv::Point2d q = f.to_face(it->centroid);
      if (q.x < le.s_min - 0.1 * d || q.x > le.s_max + 0.1 * d || std::abs(q.y - lc.y) > 0.4 * d) continue;
      mouth_blob.pixels.insert(mouth_blob.pixels.end(), it->pixels.begin(), it->pixels.end());
      mouth_blob.box |= it->box;
    }
    summarise(mouth_blob);
  }
  return mouth_blob;
}

}  // namespace

// `face_region` (detection: the face's filled region over the whole frame; empty when
// tracking) bounds the mouth's objects: beside or below a small face's chin the window takes
// in background, a neck in shade or a collar, none of them face-coloured.
std::optional<LowerFace> find_lower_face(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                         const PfpeSettings& s, std::string& why, const cv::Mat& face_region) {
  auto nostrils = find_nostrils(ycrcb, f, d, c, why);
  if (!nostrils) return std::nullopt;
  LowerFace out;
  out.nostrils_on_nose_base = nostrils->rung == kNoseBaseRung;
  out.nostril_r = std::move(nostrils->r);
  out.nostril_l = std::move(nostrils->l);
  out.nostrils_union = out.nostril_r;
  out.nostrils_union.pixels.insert(out.nostrils_union.pixels.end(), out.nostril_l.pixels.begin(),
                                   out.nostril_l.pixels.end());
  out.nostrils_union.box |= out.nostril_l.box;
  const double t_nose = 0.5 * (f.to_face(out.nostril_r.centroid).y + f.to_face(out.nostril_l.centroid).y);

  const double mid_s = 0.5 * (f.to_face(out.nostril_r.centroid).x + f.to_face(out.nostril_l.centroid).x);
  auto mouth_blob = find_mouth(ycrcb, f, d, c, s, t_nose, mid_s, face_region, why);
  if (!mouth_blob) return std::nullopt;
  out.mouth = std::move(*mouth_blob);
  const Extent me = extent_of(out.mouth, f);
  if (me.width() < 0.35 * d || me.width() > 1.6 * d) return why = "the mouth's width is not a mouth's", std::nullopt;
  return out;
}

}  // namespace mbasic::encoder::pfpe
