#include "mbasic/decoder/speaker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

using P = FeaturePointId;

double smooth(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// A bump: 1 inside [lo, hi], fading to 0 over `fade` on both sides.
double band(double v, double lo, double hi, double fade) {
  return smooth((v - (lo - fade)) / fade) * smooth(((hi + fade) - v) / fade);
}

}  // namespace

Result<void> validate(const SpeakerShape& s) {
  for (double v : {s.eye_spacing, s.nose_length, s.mouth_width})
    if (!(v >= 0.7 && v <= 1.4))
      return make_error(ErrorCode::invalid_argument, "speaker shape: a scale outside [0.7, 1.4]");
  if (!(std::abs(s.brow_height_mm) <= 15.0))
    return make_error(ErrorCode::invalid_argument, "speaker shape: brow height beyond 15 mm");
  return {};
}

Vec3 warp_point(const SpeakerShape& s, const HeadAnnotation& g, const Vec3& p) {
  const auto& fp = g.feature_points;
  const double nostril_y = fp[index(P::nostril_r)].y;  // below the eye line (< 0)
  const double mouth_y = fp[index(P::mouth_r)].y;
  const double brow_y = fp[index(P::brow_r_mid)].y;
  const double front = smooth((p.z + 40.0) / 30.0);  // the face, not the back of the head
  Vec3 q = p;
  // Eye spacing: X around the eye line.
  q.x += (s.eye_spacing - 1.0) * p.x * band(p.y, -12.0, 12.0, 12.0) * front;
  // Mouth width: X around the mouth.
  q.x += (s.mouth_width - 1.0) * p.x * band(p.y, mouth_y - 12.0, mouth_y + 10.0, 12.0) * front;
  // Brow height: the brows move, the eyes and the hairline stay.
  q.y += s.brow_height_mm * band(p.y, brow_y - 4.0, brow_y + 4.0, 10.0) * front;
  // Nose length: the band from the eye line to the nostrils stretches; below it, everything
  // (mouth, chin, jaw) moves down with the nostrils.
  q.y += (s.nose_length - 1.0) * std::clamp(p.y, nostril_y, 0.0) * smooth((p.z + 80.0) / 40.0);
  return q;
}

Result<HeadModel> adapt_head_model(const HeadModel& generic, const SpeakerShape& shape) {
  if (auto v = validate(shape); !v) return v.error();
  const auto& g = generic.annotation;
  RawMesh mesh = generic.source_in_head_frame;
  for (auto& p : mesh.positions) p = warp_point(shape, g, p);
  HeadAnnotation a = g;
  a.scale_mm_per_unit = 1.0;
  a.axis_source = {0, 1, 2};
  a.axis_sign = {1, 1, 1};
  a.origin_mesh = Vec3(0.0);
  auto w = [&](const Vec3& p) { return warp_point(shape, g, p); };
  for (auto& p : a.feature_points) p = w(p);
  for (auto& m : a.linear_muscles) {
    m.attachment = w(m.attachment);
    m.insertion = w(m.insertion);
  }
  for (auto& m : a.sphincters) m.centre = w(m.centre);
  for (auto& e : a.eyes) e.centre = w(e.centre);
  for (auto& r : a.regions)
    for (auto& p : r.polyline) p = w(p);
  a.jaw.pivot = w(a.jaw.pivot);
  const double lips_z = g.feature_points[index(P::lip_upper_r)].z;
  a.lip_line_y_mm = w(Vec3(0, g.lip_line_y_mm, lips_z)).y;
  a.jaw.top_y = w(Vec3(0, g.jaw.top_y, lips_z)).y;
  a.jaw.bottom_y = w(Vec3(0, g.jaw.bottom_y, lips_z)).y;
  a.mouth_corner_x_mm *= shape.mouth_width;
  // The source was cut at the neck already: the warp may move the cut's edge, not cut again.
  a.keep_above_y_mm = -std::numeric_limits<double>::infinity();
  a.teeth.front = w(a.teeth.front);
  a.teeth.half_width_mm *= shape.mouth_width;
  return build_head_model(mesh, a);
}

Result<SpeakerShape> fit_speaker_shape(const FaceModel& generic, const PinholeCamera& cam,
                                       const FeaturePointSet& image) {
  if (auto v = validate(image); !v) return make_error(ErrorCode::invalid_argument, "speaker: " + v.error().message);
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    if (!image.valid(static_cast<P>(i)))
      return make_error(ErrorCode::degenerate, "speaker: the neutral frame must have all 22 points; " +
                                                   std::string(feature_point_table()[i].name) + " is missing");
  const auto& g = generic.head().annotation;
  const auto& neutral = generic.neutral_feature_points();
  auto start = solve_pose_refined(cam, image, neutral);
  if (!start) return start.error();

  // Gauss-Newton on 10 unknowns (the shape's 4, a rotation increment, the translation): the
  // reprojection of the 22 warped neutral points, plus a weak pull of the shape toward the
  // generic head, since overall size trades against distance and nose length against pitch.
  constexpr int kUnknowns = 10;
  constexpr double kPrior = 3.0;  // px per unit of scale (and per 10 mm of brow)
  struct X {
    SpeakerShape shape;
    RigidTransform pose;
  };
  auto residuals = [&](const X& x, std::array<double, 2 * kCorePointCount + 4>& r) {
    for (std::size_t i = 0; i < kCorePointCount; ++i) {
      const auto q = cam.project(x.pose.apply(warp_point(x.shape, g, neutral[i])));
      if (!q) return false;
      r[2 * i] = q->x - image.position[i].x;
      r[2 * i + 1] = q->y - image.position[i].y;
    }
    const std::size_t o = 2 * kCorePointCount;
    r[o] = kPrior * (x.shape.eye_spacing - 1);
    r[o + 1] = kPrior * (x.shape.nose_length - 1);
    r[o + 2] = kPrior * (x.shape.mouth_width - 1);
    r[o + 3] = kPrior * x.shape.brow_height_mm / 10.0;
    return true;
  };
  auto apply = [](const X& x, const std::array<double, kUnknowns>& d) {
    X y = x;
    y.shape.eye_spacing += d[0];
    y.shape.nose_length += d[1];
    y.shape.mouth_width += d[2];
    y.shape.brow_height_mm += d[3] * 10.0;
    y.pose.rotation = rotation_from_vector(Vec3(d[4], d[5], d[6])) * x.pose.rotation;
    y.pose.translation += Vec3(d[7], d[8], d[9]) * 10.0;
    return y;
  };
  X x{SpeakerShape{}, start->pose.head_to_camera};
  std::array<double, 2 * kCorePointCount + 4> r0{}, r1{};
  if (!residuals(x, r0)) return make_error(ErrorCode::degenerate, "speaker: the model projects behind the camera");
  for (int it = 0; it < 12; ++it) {
    Eigen::Matrix<double, 2 * kCorePointCount + 4, kUnknowns> j;
    for (int k = 0; k < kUnknowns; ++k) {
      std::array<double, kUnknowns> d{};
      d[k] = 1e-6;
      if (!residuals(apply(x, d), r1))
        return make_error(ErrorCode::degenerate, "speaker: the fit left the camera's view");
      for (std::size_t m = 0; m < r0.size(); ++m) j(static_cast<int>(m), k) = (r1[m] - r0[m]) / 1e-6;
    }
    Eigen::Matrix<double, 2 * kCorePointCount + 4, 1> rv;
    for (std::size_t m = 0; m < r0.size(); ++m) rv(static_cast<int>(m)) = r0[m];
    const Eigen::Matrix<double, kUnknowns, 1> step = (j.transpose() * j).ldlt().solve(-(j.transpose() * rv));
    if (!step.allFinite()) break;
    std::array<double, kUnknowns> d{};
    for (int k = 0; k < kUnknowns; ++k) d[k] = step(k);
    const X next = apply(x, d);
    if (!residuals(next, r1)) break;
    double before = 0, after = 0;
    for (std::size_t m = 0; m < r0.size(); ++m) {
      before += r0[m] * r0[m];
      after += r1[m] * r1[m];
    }
    if (after >= before) break;
    x = next;
    r0 = r1;
    if (before - after < 1e-10 * (1 + before)) break;
  }
  x.shape.eye_spacing = std::clamp(x.shape.eye_spacing, 0.7, 1.4);
  x.shape.nose_length = std::clamp(x.shape.nose_length, 0.7, 1.4);
  x.shape.mouth_width = std::clamp(x.shape.mouth_width, 0.7, 1.4);
  x.shape.brow_height_mm = std::clamp(x.shape.brow_height_mm, -15.0, 15.0);
  return x.shape;
}

}  // namespace mbasic::decoder
