// PFPE: the 22 points from the found objects, their checks and confidences (steps.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder::pfpe {

// Everything from the found blobs: the points, their confidence, the assumptions.
FaceAnalysis points_from(const TrackedFeatures& tf, const LowerFace& low, const cv::Mat& ycrcb, const cv::Mat& luma,
                         const PfpeSettings& s, std::string& why, bool& ok) {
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
    if (above < 0.12 * tf.eye_distance || above > 0.9 * tf.eye_distance)
      return why = "(c) a brow is not above its eye", a;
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
  auto pair_conf = [](const Blob& x, const Blob& y) {
    return static_cast<float>(std::clamp(1.5 - 0.5 * area_ratio(x, y), 0.2, 1.0));
  };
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

}  // namespace mbasic::encoder::pfpe
