// PFPE: a full detection, the paper's steps 1-5 (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

namespace {

// The brows (right, left) over a pair of eyes found first, each as the darkest band of skin
// above its eye (brow_above), in the eyes' own frame.
std::optional<std::pair<Blob, Blob>> brows_above_eyes(const cv::Mat& luma, const Blob& eye_r_blob,
                                                      const Blob& eye_l_blob, const cv::Size& size) {
  const FaceFrame ef = frame_from_eyes(eye_r_blob, eye_l_blob);
  const cv::Point2d between = eye_l_blob.centroid - eye_r_blob.centroid;
  const double d = std::hypot(between.x, between.y);
  auto br = brow_above(luma, ef, eye_r_blob, d, size), bl = brow_above(luma, ef, eye_l_blob, d, size);
  if (!br || !bl) return std::nullopt;
  return std::pair{std::move(*br), std::move(*bl)};
}

// An eye's object inside the detector's box: the pixels of the box's middle (its top holds
// the brow, its sides skin) darker than halfway from the darkest of them to the face's luma,
// the component nearest the box's centre for its size.
std::optional<Blob> eye_in_box(const cv::Mat& luma, const cv::Rect& box, double face_luma) {
  const cv::Rect middle = cv::Rect(box.x + box.width * 15 / 100, box.y + box.height * 25 / 100, box.width * 70 / 100,
                                   box.height * 55 / 100) &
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
std::optional<std::array<cv::Rect, 2>> eye_box_pair(const std::vector<cv::Rect>& boxes, const FaceFrame& axis,
                                                    const cv::Rect& face_box) {
  const auto centre = [&](const cv::Rect& r) {
    return axis.to_face(cv::Point2d(r.x + 0.5 * r.width, r.y + 0.5 * r.height));
  };
  double best_score = 1e18;
  std::optional<std::array<cv::Rect, 2>> best;
  for (std::size_t i = 0; i < boxes.size(); ++i)
    for (std::size_t j = i + 1; j < boxes.size(); ++j) {
      const auto a = centre(boxes[i]), b = centre(boxes[j]);
      const double w = 0.5 * (boxes[i].width + boxes[j].width), ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y);
      const double ratio =
          std::max(boxes[i].width, boxes[j].width) / static_cast<double>(std::min(boxes[i].width, boxes[j].width));
      if (ds < 1.0 * w || ds > 3.5 * w || dt > 0.3 * ds || ratio > 1.6) continue;
      if (ds < 0.2 * face_box.width || ds > 0.7 * face_box.width) continue;
      const double score = std::abs(ds / w - 1.8) + 2.0 * dt / ds + 0.5 * (ratio - 1);
      if (score < best_score)
        best_score = score, best = a.x < b.x ? std::array{boxes[i], boxes[j]} : std::array{boxes[j], boxes[i]};
    }
  return best;
}

}  // namespace

std::vector<cv::Rect> EyeDetector::boxes(const cv::Mat& luma, const cv::Rect& face_box) {
  // The eyes lie in the upper 60% of a face region (one that took in the neck too); an
  // eye's box is an eighth to a third of the region's width.
  const cv::Rect upper = cv::Rect(face_box.x, face_box.y, face_box.width, face_box.height * 6 / 10) &
                         cv::Rect(cv::Point(0, 0), luma.size());
  const int min_side = std::max(12, face_box.width / 8), max_side = std::max(min_side + 1, face_box.width / 3);
  std::vector<cv::Rect> found;
  for (const Search& earlier : searches)
    if ((earlier.region & upper) == upper) {
      for (const cv::Rect& b : earlier.boxes)
        if ((b & upper) == b && b.width >= min_side && b.width <= max_side) found.push_back(b);
      return found;
    }
  if (upper.area() > 0)
    cascade->detectMultiScale(luma(upper), found, 1.2, 3, 0, {min_side, min_side}, {max_side, max_side});
  for (auto& b : found) b += upper.tl();
  searches.push_back({upper, found});
  return found;
}

namespace {

// Step 2's region: the largest face-coloured component at the image centre, its holes and
// the hollows of its contour filled, the outline smoothed (inside its box only).
struct FaceRegion {
  cv::Rect box;
  int area = 0;    // the component's pixels before filling: the scale of its special objects
  cv::Mat filled;  // over box
};

// Special-object sizes as fractions of the region: the smallest object (0.04% of its area,
// at least 4 px; noise below), and the largest (an eighth: a feature, not the face's half).
constexpr double kMinObjectFraction = 0.0004;
constexpr int kMaxObjectDivisor = 8;
// The outline's closing kernel (a tenth of the box's smaller side) and the black-hat's (a
// ninth: about a brow's or an eye's height), both odd.
constexpr int kOutlineKernelDivisor = 10, kBlackhatKernelDivisor = 9;
// Assumption (b): the face covers at least this much of the image.
constexpr double kMinFaceFraction = 1.0 / 16.0;

Result<FaceRegion> find_face_region(const cv::Mat& ycrcb, const cv::Rect& centre, const FaceColour& colour,
                                    int region_tolerance, AssumptionReport& rep) {
  cv::Mat skin = skin_mask(ycrcb, colour, region_tolerance);
  cv::morphologyEx(skin, skin, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(skin, labels, stats, centroids, 8, CV_32S);
  const auto box_of = [&](int k) {
    return cv::Rect(stats.at<int>(k, cv::CC_STAT_LEFT), stats.at<int>(k, cv::CC_STAT_TOP),
                    stats.at<int>(k, cv::CC_STAT_WIDTH), stats.at<int>(k, cv::CC_STAT_HEIGHT));
  };
  int face_label = -1;
  FaceRegion r;
  for (int k = 1; k < n; ++k) {
    const int area = stats.at<int>(k, cv::CC_STAT_AREA);
    if ((box_of(k) & centre).area() > 0 && area > r.area) r.area = area, face_label = k;
  }
  if (face_label < 0) return no_face("(a) no face-coloured region at the image centre");
  r.box = box_of(face_label);
  rep.face_centred = true;
  r.filled = (labels(r.box) == face_label);
  fill_holes(r.filled);
  const int k = std::max(3, (std::min(r.box.width, r.box.height) / kOutlineKernelDivisor) | 1);
  cv::morphologyEx(r.filled, r.filled, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  fill_holes(r.filled);
  rep.face_area_fraction = cv::countNonZero(r.filled) / static_cast<double>(ycrcb.size().area());
  rep.face_large_enough = rep.face_area_fraction >= kMinFaceFraction;
  if (!rep.face_large_enough) return no_face("(b) the face covers less than 1/16 of the image");
  return r;
}

// The face's axis from the region's second moments (the neck, when seen, lies on it too):
// y down the face, x toward the image's right; (e) the axis points up, within 90 degrees of
// vertical.
FaceFrame region_axis(const FaceRegion& region) {
  const cv::Moments mom = cv::moments(region.filled, true);
  const double theta = 0.5 * std::atan2(2 * mom.mu11, mom.mu20 - mom.mu02);  // major axis from +x
  cv::Point2d up(std::cos(theta), std::sin(theta));
  if (up.y > 0) up = -up;
  FaceFrame axis;
  axis.origin = cv::Point2d(region.box.x + mom.m10 / mom.m00, region.box.y + mom.m01 / mom.m00);
  axis.y = -up;
  axis.x = cv::Point2d(-axis.y.y, axis.y.x);
  if (axis.x.x < 0) axis.x = -axis.x;
  return axis;
}

// Steps 3 and 4: the special objects inside the face region, then the brows (the highest
// pair of long objects side by side, with an eye below each: wrinkles and shadows above the
// brows have none), at the paper's contrast and then at milder and stricter ones; failing
// that the eyes first (a similar pair side by side) with each brow as the darkest band of
// skin above its eye; failing that the eye detector's pair. On the region's axis, then on
// the image's vertical when the region's axis leans.
class BrowEyeSearch {
 public:
  BrowEyeSearch(const cv::Mat& ycrcb, const cv::Mat& luma, const FaceRegion& region, const FaceColour& colour,
                const PfpeSettings& s, EyeDetector& eye_detector)
      : luma_(luma),
        region_(region),
        colour_(colour),
        s_(s),
        eye_detector_(eye_detector),
        blackhat_kernel_(std::max(5, (std::min(region.box.width, region.box.height) / kBlackhatKernelDivisor) | 1)),
        min_area_(std::max(4, static_cast<int>(region.area * kMinObjectFraction))),
        evidence_(object_evidence(ycrcb, luma, region.box, colour, s, blackhat_kernel_)) {
    cv::erode(region.filled, inner_, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  }

  bool run(const FaceFrame& region_axis) {
    std::vector<FaceFrame> axes{region_axis};
    // A region that took in hair, a neck or background beside the face has its major axis
    // anywhere (across the face when it is wider than tall): then the image's vertical, as a
    // speaker sits in front of a camera.
    if (std::abs(region_axis.y.x) > std::sin(kAxisLeanDeg * M_PI / 180.0)) {
      FaceFrame upright = region_axis;
      upright.x = {1, 0};
      upright.y = {0, 1};
      axes.push_back(upright);
    }
    const std::vector<Blob>& paper_objects = rung_objects(0);
    for (const FaceFrame& candidate : axes) {
      axis_ = candidate;
      bool found = false;
      for (std::size_t r = 0; r < kContrastScales.size() && !found; ++r) found = brows_with_eyes_below(rung_objects(r));
      if (!found) found = eyes_first(paper_objects);
      if (!found) found = eyes_from_detector();
      if (found) return true;
    }
    return false;
  }

  const Blob& brow_r() const { return blobs_[ibr_]; }
  const Blob& brow_l() const { return blobs_[ibl_]; }
  const Blob& eye_r() const { return blobs_[ier_]; }
  const Blob& eye_l() const { return blobs_[iel_]; }
  bool eyes_by_detector() const { return eyes_by_detector_; }
  int blackhat_kernel() const { return blackhat_kernel_; }

 private:
  // The paper's one threshold first; then milder contrast (faint brows), then stricter
  // (brows, eyes and the shadows between them merged into one object: the junctions are
  // fainter than the features).
  static constexpr std::array<double, 5> kContrastScales{1.0, 0.7, 0.5, 1.5, 2.2};
  static constexpr double kAxisLeanDeg = 10;  // beyond this the image's vertical is tried too

  // Each rung's objects (not larger than an eighth of the face), found when first needed and
  // kept for the second axis.
  const std::vector<Blob>& rung_objects(std::size_t r) {
    if (!rungs_[r]) {
      rungs_[r] = blobs_of(inner_ & evidence_.objects(s_.dark_contrast * kContrastScales[r], colour_), region_.box.tl(),
                           min_area_);
      std::erase_if(*rungs_[r], [&](const Blob& b) { return b.area() > region_.area / kMaxObjectDivisor; });
    }
    return *rungs_[r];
  }

  // The candidates, top to bottom along the axis. Brows fused with their eyes: both halves
  // join the candidates (the whole stays too).
  void collect_candidates(const std::vector<Blob>& objects) {
    blobs_ = objects;
    for (std::size_t i = 0; i < blobs_.size(); ++i) blobs_[i].id = static_cast<int>(i);
    for (std::size_t i = 0, n_before = blobs_.size(); i < n_before; ++i)
      if (auto parts = split_brow_and_eye(blobs_[i], axis_)) {
        parts->first.parent_id = parts->second.parent_id = blobs_[i].id;
        parts->first.id = static_cast<int>(blobs_.size());
        parts->second.id = static_cast<int>(blobs_.size() + 1);
        blobs_.push_back(std::move(parts->first));
        blobs_.push_back(std::move(parts->second));
      }
    std::sort(blobs_.begin(), blobs_.end(),
              [&](const Blob& x, const Blob& y) { return axis_.to_face(x.centroid).y < axis_.to_face(y.centroid).y; });
    extents_.clear();
    for (const auto& b : blobs_) extents_.push_back(extent_of(b, axis_));
  }

  // The eye below a brow: the largest object not farther below than the brow's width, about
  // as wide (not the brow's own whole or part, nor the other brow).
  std::optional<std::size_t> eye_below(std::size_t brow, std::size_t other) const {
    const auto c = axis_.to_face(blobs_[brow].centroid);
    const double w = extents_[brow].width();
    std::optional<std::size_t> best;
    for (std::size_t j = 0; j < blobs_.size(); ++j) {
      if (j == brow || j == other || blobs_[j].id == blobs_[brow].parent_id || blobs_[j].parent_id == blobs_[brow].id)
        continue;
      const auto q = axis_.to_face(blobs_[j].centroid);
      if (q.y <= c.y + 0.1 * w || q.y > c.y + 1.0 * w || std::abs(q.x - c.x) > 0.5 * w) continue;
      if (extents_[j].width() < 0.4 * w || extents_[j].width() > 1.6 * w) continue;
      if (!best || blobs_[j].area() > blobs_[*best].area()) best = j;
    }
    return best;
  }

  // The paper's step 4: the highest pair of long objects (a brow is long and thin), side by
  // side, 1.1..4 widths apart, alike in size, each with an eye below it.
  bool brows_with_eyes_below(const std::vector<Blob>& objects) {
    collect_candidates(objects);
    for (std::size_t i = 0; i < blobs_.size(); ++i) {
      if (extents_[i].width() < 1.5 * extents_[i].height()) continue;
      for (std::size_t j = i + 1; j < blobs_.size(); ++j) {
        if (extents_[j].width() < 1.3 * extents_[j].height()) continue;
        const auto a = axis_.to_face(blobs_[i].centroid), b = axis_.to_face(blobs_[j].centroid);
        const double ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y),
                     w = std::max(extents_[i].width(), extents_[j].width());
        if (ds < 1.1 * w || ds > 4.0 * w || dt > 0.35 * ds || area_ratio(blobs_[i], blobs_[j]) > 3.5) continue;
        std::size_t r = i, l = j;
        if (a.x > b.x) std::swap(r, l);  // the subject's right is on the image's left
        const auto er = eye_below(r, l), el = eye_below(l, r);
        if (!er || !el || *er == *el) continue;
        ibr_ = r, ibl_ = l, ier_ = *er, iel_ = *el;
        return true;
      }
    }
    return false;
  }

  // Faint brows (light, thin or sparse hair) make no special object, or one too weak to
  // pair: then the eyes first, as the paper's brow test would have them (a similar pair side
  // by side; eye centres are about 2.5 eye widths apart, and a face box holds about 3.5 of
  // them), and each brow as the darkest band of skin above its eye.
  bool eyes_first(const std::vector<Blob>& objects) {
    collect_candidates(objects);
    double best_score = 1e18;
    std::optional<std::array<std::size_t, 2>> eyes;
    for (std::size_t i = 0; i < blobs_.size(); ++i) {
      if (extents_[i].width() < 1.2 * extents_[i].height()) continue;
      for (std::size_t j = i + 1; j < blobs_.size(); ++j) {
        if (extents_[j].width() < 1.2 * extents_[j].height()) continue;
        const auto a = axis_.to_face(blobs_[i].centroid), b = axis_.to_face(blobs_[j].centroid);
        const double ds = std::abs(b.x - a.x), dt = std::abs(b.y - a.y),
                     w = 0.5 * (extents_[i].width() + extents_[j].width());
        const double sizes = area_ratio(blobs_[i], blobs_[j]);
        const double width_ratio =
            std::max(extents_[i].width(), extents_[j].width()) / std::min(extents_[i].width(), extents_[j].width());
        if (ds < 1.6 * w || ds > 4.0 * w || dt > 0.3 * ds || sizes > 3.0 || width_ratio > 1.8) continue;
        if (ds < 0.2 * region_.box.width || ds > 0.7 * region_.box.width) continue;
        const double score = std::abs(ds / w - 2.5) + 0.5 * (sizes - 1) + 2.0 * dt / ds;
        if (score < best_score) best_score = score, eyes = std::array<std::size_t, 2>{i, j};
      }
    }
    if (!eyes) return false;
    std::size_t r = (*eyes)[0], l = (*eyes)[1];
    if (axis_.to_face(blobs_[r].centroid).x > axis_.to_face(blobs_[l].centroid).x) std::swap(r, l);
    auto brows = brows_above_eyes(luma_, blobs_[r], blobs_[l], luma_.size());
    if (!brows) return false;
    ier_ = r, iel_ = l;
    blobs_.push_back(std::move(brows->first));
    ibr_ = blobs_.size() - 1;
    blobs_.push_back(std::move(brows->second));
    ibl_ = blobs_.size() - 1;
    return true;
  }

  // No eyes among the special objects: the eye detector's pair, then each brow as in the
  // eyes-first search.
  bool eyes_from_detector() {
    if (!eye_detector_.cascade) return false;
    const auto pair = eye_box_pair(eye_detector_.boxes(luma_, region_.box), axis_, region_.box);
    if (!pair) return false;
    auto er = eye_in_box(luma_, (*pair)[0], colour_.y), el = eye_in_box(luma_, (*pair)[1], colour_.y);
    if (!er || !el) return false;
    auto brows = brows_above_eyes(luma_, *er, *el, luma_.size());
    if (!brows) return false;
    for (auto* b : {&*er, &*el, &brows->first, &brows->second}) blobs_.push_back(std::move(*b));
    ier_ = blobs_.size() - 4, iel_ = blobs_.size() - 3, ibr_ = blobs_.size() - 2, ibl_ = blobs_.size() - 1;
    return eyes_by_detector_ = true;
  }

  const cv::Mat& luma_;
  const FaceRegion& region_;
  const FaceColour& colour_;
  const PfpeSettings& s_;
  EyeDetector& eye_detector_;
  const int blackhat_kernel_, min_area_;
  const ObjectEvidence evidence_;
  cv::Mat inner_;  // the region eroded: objects touching its outline are background
  std::array<std::optional<std::vector<Blob>>, kContrastScales.size()> rungs_;
  FaceFrame axis_;
  std::vector<Blob> blobs_;
  std::vector<Extent> extents_;
  std::size_t ibr_ = 0, ibl_ = 0, ier_ = 0, iel_ = 0;
  bool eyes_by_detector_ = false;
};

// (d): an eye's box as dark as a brow is a lens, not an eye. The box, not the object: a
// narrowed eye's object is its iris and lashes, dark, with the sclera and lid beside them.
// Its upper quartile, not its mean: a deep-set eye in the socket's shade is dark on the
// whole, but its sclera and lid are not (a lens: the quartile at 0.14 of the face's luma,
// eyes from 0.45).
constexpr double kLensQuartileFraction = 0.3;
int box_upper_quartile(const cv::Mat& luma, const Blob& b) {
  const cv::Mat box = luma(b.box & cv::Rect(cv::Point(0, 0), luma.size()));
  std::array<int, 256> hist{};
  for (int y = 0; y < box.rows; ++y)
    for (int x = 0; x < box.cols; ++x) ++hist[box.at<std::uint8_t>(y, x)];
  int v = 0;
  for (int acc = 0; v < 255 && (acc += hist[static_cast<std::size_t>(v)]) < 3 * box.rows * box.cols / 4;) ++v;
  return v;
}

}  // namespace

Result<DetectedFace> detect_face(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& centre,
                                 const FaceColour& colour, const PfpeSettings& s, int region_tolerance,
                                 EyeDetector& eye_detector) {
  const cv::Size size = ycrcb.size();
  AssumptionReport rep;
  // 2. Chrominance threshold, then the largest face-coloured region at the centre.
  auto region = find_face_region(ycrcb, centre, colour, region_tolerance, rep);
  if (!region) return region.error();
  // 3-4. Special objects; the eyebrows and the eyes below them.
  BrowEyeSearch search(ycrcb, luma, *region, colour, s, eye_detector);
  if (!search.run(region_axis(*region))) return no_face("(c) no eyebrows with eyes below them");
  rep.features_visible = true;
  rep.no_dark_glasses = box_upper_quartile(luma, search.eye_r()) > kLensQuartileFraction * colour.y &&
                        box_upper_quartile(luma, search.eye_l()) > kLensQuartileFraction * colour.y;
  if (!rep.no_dark_glasses) return no_face("(d) the eyes are hidden (dark glasses?)");

  TrackedFeatures tf;
  tf.colour = colour;
  tf.blobs[brow_r] = search.brow_r();
  tf.blobs[brow_l] = search.brow_l();
  tf.blobs[eye_r] = search.eye_r();
  tf.blobs[eye_l] = search.eye_l();
  tf.frame = frame_from_eyes(tf.blobs[eye_r], tf.blobs[eye_l]);
  const cv::Point2d de = tf.blobs[eye_l].centroid - tf.blobs[eye_r].centroid;
  tf.eye_distance = std::hypot(de.x, de.y);
  rep.axis_angle_deg = std::atan2(tf.frame.x.y, tf.frame.x.x) * 180.0 / M_PI;
  rep.axis_upright = std::abs(rep.axis_angle_deg) < 90.0;
  if (!rep.axis_upright) return no_face("(e) the face is upside down");
  // 5. Nostrils and mouth by facial proportions, inside the region a little grown (on a
  // turned head the far mouth corner lies at its edge).
  std::string why;
  cv::Mat face_region(size, CV_8U, cv::Scalar(0));
  region->filled.copyTo(face_region(region->box));
  const int grow_px = std::max(3, static_cast<int>(0.15 * tf.eye_distance) | 1);
  cv::dilate(face_region, face_region, cv::getStructuringElement(cv::MORPH_ELLIPSE, {grow_px, grow_px}));
  const auto low = find_lower_face(ycrcb, tf.frame, tf.eye_distance, colour, s, why, face_region);
  if (!low) return no_face(why);
  tf.blobs[nostrils] = low->nostrils_union;
  tf.blobs[mouth] = low->mouth;
  tf.face_box = region->box;
  tf.blackhat_kernel = search.blackhat_kernel();
  tf.assumptions = rep;
  bool ok = false;
  FaceAnalysis a = points_from(tf, *low, ycrcb, luma, s, why, ok);
  if (!ok) return no_face(why);
  a.eyes_from_eye_detector = search.eyes_by_detector();
  return DetectedFace{std::move(a), std::move(tf)};
}

}  // namespace mbasic::encoder::pfpe

namespace mbasic::encoder {

using namespace pfpe;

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
