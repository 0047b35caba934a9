#include "mbasic/decoder/muscles.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

using P = FeaturePointId;

// A point's full-contraction displacement for one muscle, from the model's Jacobian at rest.
Vec3 unit_displacement(const std::array<std::array<Vec3, kParamCount>, kFeaturePointCount>& jac, P point, Param m) {
  return jac[index(point)][index(m)];
}

double contraction_along(const Vec2& translation, const Vec3& unit) {
  const Vec2 u(unit.x, unit.y);
  const double len2 = glm::dot(u, u);
  if (len2 < 1e-9) return 0.0;
  return glm::dot(translation, u) / len2;  // |t| / w along the muscle's pull, signed
}

}  // namespace

Result<SynthesisParams> invert_paper(const FaceModel& model, const FeaturePointSet& image) {
  if (auto v = validate(image); !v) return make_error(ErrorCode::invalid_argument, "muscles: " + v.error().message);
  for (std::size_t i = 0; i < kCorePointCount; ++i)
    if (!image.valid(static_cast<P>(i)))
      return make_error(ErrorCode::degenerate, "muscles: the paper's method needs all 22 points; " +
                                                   std::string(feature_point_table()[i].name) + " is missing");
  const auto& neutral = model.neutral_feature_points();
  std::array<std::array<Vec3, kParamCount>, kFeaturePointCount> jac;
  model.feature_points(SynthesisParams{}, jac);

  // The 2D basis: A'B' and M'N' in the image, AB and MN in the model.
  const Vec2 a_img = image.at(P::brow_r_outer), b_img = image.at(P::brow_l_outer);
  const Vec2 m_img = 0.5 * (a_img + b_img);
  const Vec2 n_img = 0.5 * (image.at(P::nostril_r) + image.at(P::nostril_l));
  const Vec3 a3 = neutral[index(P::brow_r_outer)], b3 = neutral[index(P::brow_l_outer)];
  const Vec3 m3 = 0.5 * (a3 + b3), n3 = 0.5 * (neutral[index(P::nostril_r)] + neutral[index(P::nostril_l)]);
  const Vec2 e1 = b_img - a_img, e2 = n_img - m_img;
  const double det = e1.x * e2.y - e1.y * e2.x;
  if (std::abs(det) < 1e-6 * glm::dot(e1, e1))
    return make_error(ErrorCode::degenerate, "muscles: A'B' and M'N' are parallel");
  // Front-view model point (X, Y) of an image point.
  auto front_view = [&](const Vec2& p) {
    const Vec2 d = p - m_img;
    const double u = (d.x * e2.y - d.y * e2.x) / det, v = (e1.x * d.y - e1.y * d.x) / det;
    const Vec3 x = m3 + u * (b3 - a3) + v * (n3 - m3);
    return Vec2(x.x, x.y);
  };
  auto translation = [&](P id) { return front_view(image.at(id)) - Vec2(neutral[index(id)].x, neutral[index(id)].y); };

  SynthesisParams out;
  auto set_max = [&](Param m, double v) { out[m] = std::max(out[m], v); };
  auto single = [&](P point, Param m) {
    set_max(m, contraction_along(translation(point), unit_displacement(jac, point, m)));
  };
  // The paper's table (../shared/paper/NOTES.md).
  for (auto [pt, side] : {std::pair{P::brow_r_outer, 0}, {P::brow_l_outer, 1}, {P::brow_r_mid, 0}, {P::brow_l_mid, 1}})
    single(pt, static_cast<Param>(index(Param::frontalis_r) + side));
  single(P::brow_r_inner, Param::corrugator_r);
  single(P::brow_l_inner, Param::corrugator_l);
  single(P::nostril_r, Param::levator_labii_alaeque_nasi_r);
  single(P::nostril_l, Param::levator_labii_alaeque_nasi_l);
  single(P::lip_upper_r, Param::levator_labii_superioris_r);
  single(P::lip_upper_l, Param::levator_labii_superioris_l);
  single(P::lip_lower_r, Param::depressor_anguli_oris_r);
  single(P::lip_lower_l, Param::depressor_anguli_oris_l);
  // Mouth corners: moved by two muscles, the translation is split into the directions of
  // the two pulls (zygomaticus and buccinator when the corner rises, depressor labii
  // inferioris and buccinator when it falls), and each part inverted alone.
  for (int side = 0; side < 2; ++side) {
    const P corner = side == 0 ? P::mouth_r : P::mouth_l;
    const Vec2 t = translation(corner);
    const Param first =
        static_cast<Param>(index(t.y >= 0 ? Param::zygomaticus_major_r : Param::depressor_labii_inferioris_r) + side);
    const Param second = static_cast<Param>(index(Param::buccinator_r) + side);
    const Vec3 d1 = unit_displacement(jac, corner, first), d2 = unit_displacement(jac, corner, second);
    const double dd = d1.x * d2.y - d1.y * d2.x;
    if (std::abs(dd) > 1e-9) {
      set_max(first, (t.x * d2.y - t.y * d2.x) / dd);
      set_max(second, (d1.x * t.y - d1.y * t.x) / dd);
    } else {
      set_max(first, contraction_along(t, d1));
    }
  }
  // The eyelids are not in the paper's table; the closing upper lid drives its own parameter.
  single(P::lid_r_upper, Param::lid_r);
  single(P::lid_l_upper, Param::lid_l);
  // The jaw: the chin's (or the lower lip's) vertical distance to MN, against its travel.
  const P jaw_point = image.valid(P::chin) ? P::chin : P::lip_lower_r;
  set_max(Param::jaw, contraction_along(translation(jaw_point), unit_displacement(jac, jaw_point, Param::jaw)));
  return out.clamped();
}

// Long on purpose: one bounded Gauss-Newton solve whose state (step, damping, active set) the
// iterations share.
Result<JointResult> invert_joint(const FaceModel& model, const PinholeCamera& cam, const HeadPose& pose,
                                 const FeaturePointSet& image, const SynthesisParams& prior, const JointOptions& opt) {
  if (auto v = validate(image); !v) return make_error(ErrorCode::invalid_argument, "muscles: " + v.error().message);
  if (auto v = validate(pose); !v) return make_error(ErrorCode::invalid_argument, "muscles: " + v.error().message);
  if (auto v = validate(prior); !v)
    return make_error(ErrorCode::invalid_argument, "muscles: prior " + v.error().message);
  // One residual row per coordinate of each valid point, and one per lip contour place: its
  // distance across the lips' image contour (the normal of its neighbours' chord), since where
  // a place sits along the contour is the tracker's and the head's convention, not the face's.
  struct Row {
    std::size_t point;
    Vec2 direction;
  };
  std::vector<Row> rows;
  std::size_t points_used = 0;
  for (std::size_t i = 0; i < kFeaturePointCount; ++i)
    if (image.valid(static_cast<P>(i))) rows.push_back({i, Vec2(1, 0)}), rows.push_back({i, Vec2(0, 1)}), ++points_used;
  if (points_used < 6) return make_error(ErrorCode::degenerate, "muscles: fewer than six valid points");
  if (image.lip_contour_complete()) {
    for (std::size_t k = 0; k < kLipContourCount; ++k) {
      const std::size_t place = k % kLipContourPerLip, first = k - place;
      const auto neighbour = [&](bool before) -> std::optional<Vec2> {
        if (before ? place > 0 : place + 1 < kLipContourPerLip) return image.at(lip_contour_id(before ? k - 1 : k + 1));
        const P corner = before ? P::mouth_r : P::mouth_l;
        if (image.valid(corner)) return image.at(corner);
        return std::nullopt;
      };
      const Vec2 here = image.at(lip_contour_id(k));
      const Vec2 a = neighbour(true).value_or(here), b = neighbour(false).value_or(here);
      const Vec2 t = b - a;
      const double len = glm::length(t);
      if (len < 1e-6) continue;
      rows.push_back({index(lip_contour_id(first + place)), Vec2(-t.y / len, t.x / len)});
      ++points_used;
    }
  }
  const std::size_t n = rows.size();
  constexpr int kP = static_cast<int>(kParamCount);
  const int unknowns = kP + (opt.refine_pose ? 6 : 0);

  struct State {
    SynthesisParams params;
    RigidTransform pose;
  };
  State x{prior, pose.head_to_camera};
  PointJacobian<kShapePointCount> jac;
  const bool anchored = opt.refine_pose && opt.pose_prior > 0;
  const Eigen::Index anchor_rows = anchored ? 3 : 0;
  Eigen::VectorXd res(static_cast<Eigen::Index>(n) + kP + anchor_rows);
  Eigen::MatrixXd j = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(n) + kP + anchor_rows, unknowns);
  const double sw = std::sqrt(opt.prior_weight);
  const Mat3 given_inverse = glm::transpose(pose.head_to_camera.rotation);
  const double anchor_per_rad = opt.pose_prior * 180.0 / kPi;
  auto evaluate = [&](const State& s, bool with_jacobian, double& cost) -> bool {
    const auto pts = with_jacobian ? model.all_points(s.params, jac) : model.all_points(s.params);
    const Mat3& r = s.pose.rotation;
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = rows[k].point;
      const Vec2 d = rows[k].direction;
      const Vec3 pc = r * pts[i] + s.pose.translation;
      if (pc.z <= 1e-6) return false;
      const double iz = 1.0 / pc.z;
      const Vec2 seen(cam.fx() * pc.x * iz + cam.cx(), cam.fy() * pc.y * iz + cam.cy());
      res(k) = glm::dot(d, seen - image.position[i]);
      if (!with_jacobian) continue;
      auto put = [&](int col, const Vec3& dpc) {
        j(k, col) = d.x * cam.fx() * (dpc.x * iz - pc.x * dpc.z * iz * iz) +
                    d.y * cam.fy() * (dpc.y * iz - pc.y * dpc.z * iz * iz);
      };
      for (int m = 0; m < kP; ++m) put(m, r * jac[i][m]);
      if (opt.refine_pose) {
        // pc = exp([w]) R X + t: d/dw = -[R X]x, d/dt = I.
        const Vec3 rx = r * pts[i];
        put(kP + 0, Vec3(0, rx.z, -rx.y));
        put(kP + 1, Vec3(-rx.z, 0, rx.x));
        put(kP + 2, Vec3(rx.y, -rx.x, 0));
        put(kP + 3, Vec3(1, 0, 0));
        put(kP + 4, Vec3(0, 1, 0));
        put(kP + 5, Vec3(0, 0, 1));
      }
    }
    for (int m = 0; m < kP; ++m) {
      res(static_cast<Eigen::Index>(n) + m) = sw * (s.params.value[m] - prior.value[m]);
      if (with_jacobian) j(static_cast<Eigen::Index>(n) + m, m) = sw;
    }
    if (anchored) {
      // The rotation from the given pose, as a small-angle vector (the skew part of R R0^T);
      // a step d moves it by d, to first order.
      const Mat3 rd = s.pose.rotation * given_inverse;
      const Vec3 w(0.5 * (rd[1][2] - rd[2][1]), 0.5 * (rd[2][0] - rd[0][2]), 0.5 * (rd[0][1] - rd[1][0]));
      for (int a = 0; a < 3; ++a) {
        const Eigen::Index row = static_cast<Eigen::Index>(n) + kP + a;
        res(row) = anchor_per_rad * w[a];
        if (with_jacobian) j(row, kP + a) = anchor_per_rad;
      }
    }
    cost = res.squaredNorm();
    // Most muscles rest most of the time: a cost linear in each contraction (an L1 prior on
    // parameters that cannot go below zero), so a muscle the points do not ask for stays at 0.
    for (std::size_t m = 0; m < kMuscleCount; ++m) cost += opt.rest_l1 * s.params.value[m];
    return true;
  };
  double cost = 0;
  if (!evaluate(x, true, cost))
    return make_error(ErrorCode::degenerate, "muscles: the posed model is behind the camera");
  double lambda = 1e-3;
  JointResult out;
  for (int it = 0; it < opt.max_iterations; ++it) {
    out.iterations = it + 1;
    Eigen::VectorXd g = j.transpose() * res;
    for (std::size_t m = 0; m < kMuscleCount; ++m)
      g(static_cast<Eigen::Index>(m)) += 0.5 * opt.rest_l1;  // half of d(cost)/dp, as J^T r
    // Active set: a parameter at a bound whose gradient pushes it further out stays put.
    std::vector<bool> free(unknowns, true);
    for (int m = 0; m < kP; ++m)
      free[m] = !((x.params.value[m] <= param_table()[m].min && g(m) > 0) ||
                  (x.params.value[m] >= param_table()[m].max && g(m) < 0));
    const Eigen::MatrixXd h = j.transpose() * j;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::MatrixXd a = h;
      Eigen::VectorXd rhs = -g;
      for (int m = 0; m < unknowns; ++m) {
        a(m, m) = a(m, m) * (1.0 + lambda) + 1e-12;
        if (!free[m]) {
          a.row(m).setZero();
          a.col(m).setZero();
          a(m, m) = 1.0;
          rhs(m) = 0;
        }
      }
      const Eigen::VectorXd step = a.ldlt().solve(rhs);
      if (!step.allFinite()) break;
      State next = x;
      for (int m = 0; m < kP; ++m)
        next.params.value[m] = std::clamp(x.params.value[m] + step(m), param_table()[m].min, param_table()[m].max);
      if (opt.refine_pose) {
        next.pose.rotation = rotation_from_vector(Vec3(step(kP), step(kP + 1), step(kP + 2))) * x.pose.rotation;
        next.pose.translation = x.pose.translation + Vec3(step(kP + 3), step(kP + 4), step(kP + 5));
      }
      double next_cost = 0;
      const Eigen::VectorXd saved_res = res;
      if (evaluate(next, false, next_cost) && next_cost < cost) {
        const bool converged = cost - next_cost < 1e-10 * (1 + cost);
        x = next;
        lambda = std::max(lambda * 0.3, 1e-9);
        improved = true;
        evaluate(x, true, cost);
        if (converged) it = opt.max_iterations;
      } else {
        res = saved_res;
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  out.params = x.params;
  out.pose.head_to_camera = RigidTransform{orthonormalize(x.pose.rotation), x.pose.translation};
  double reproj = 0;
  for (std::size_t k = 0; k < n; ++k) reproj += res(k) * res(k);
  out.rms_reprojection_px = std::sqrt(reproj / points_used);
  if (auto v = validate(out.pose); !v)
    return make_error(ErrorCode::degenerate, "muscles: the joint refinement diverged");
  return out;
}

PointMotion expression_motion(const FaceModel& model, double rms) {
  std::array<std::array<Vec3, kParamCount>, kFeaturePointCount> jacobian;
  model.feature_points(SynthesisParams::neutral(), jacobian);
  PointMotion out;
  for (std::size_t p = 0; p < kFeaturePointCount; ++p)
    for (std::size_t m = 0; m < kParamCount; ++m) out.mm[p][m] = rms * jacobian[p][m];
  return out;
}

}  // namespace mbasic::decoder
