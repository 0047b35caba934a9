#include "mbasic/decoder/pose.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Dense>
#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

namespace mbasic::decoder {
namespace {

using P = FeaturePointId;

Eigen::Vector3d to_eigen(const Vec3& v) { return {v.x, v.y, v.z}; }
Vec3 from_eigen(const Eigen::Vector3d& v) { return Vec3(v.x(), v.y(), v.z()); }

// Real roots of a4 x^4 + ... + a0 (a4 != 0), from the companion matrix, polished by Newton.
std::vector<double> quartic_real_roots(const std::array<double, 5>& a) {
  std::vector<double> roots;
  if (!(std::abs(a[4]) > 1e-14)) return roots;
  Eigen::Matrix4d companion = Eigen::Matrix4d::Zero();
  for (int i = 0; i < 4; ++i) companion(0, i) = -a[3 - i] / a[4];
  companion(1, 0) = companion(2, 1) = companion(3, 2) = 1.0;
  const Eigen::EigenSolver<Eigen::Matrix4d> solver(companion, false);
  for (int i = 0; i < 4; ++i) {
    const auto z = solver.eigenvalues()[i];
    if (std::abs(z.imag()) > 1e-6 * std::max(1.0, std::abs(z.real()))) continue;
    double x = z.real();
    for (int k = 0; k < 3; ++k) {  // Newton polish
      const double f = (((a[4] * x + a[3]) * x + a[2]) * x + a[1]) * x + a[0];
      const double df = ((4 * a[4] * x + 3 * a[3]) * x + 2 * a[2]) * x + a[1];
      if (std::abs(df) < 1e-300) break;
      x -= f / df;
    }
    roots.push_back(x);
  }
  return roots;
}

bool usable_triangle(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double area2 = glm::length(glm::cross(b - a, c - a));
  const double scale = std::max({glm::length(b - a), glm::length(c - a), glm::length(c - b)});
  return scale > 1e-9 && area2 > 1e-6 * scale * scale;
}

double reprojection_rms(const PinholeCamera& cam, const RigidTransform& t, const std::vector<Vec3>& world,
                        const std::vector<Vec2>& image) {
  double sum = 0;
  for (std::size_t i = 0; i < world.size(); ++i) {
    const auto p = cam.project(t.apply(world[i]));
    if (!p) return std::numeric_limits<double>::infinity();
    const Vec2 d = *p - image[i];
    sum += glm::dot(d, d);
  }
  return std::sqrt(sum / world.size());
}

// Gauss-Newton / Levenberg-Marquardt on the reprojection error over 6 DoF: the rotation as
// a small rotation vector applied on the left, and the translation.
RigidTransform refine_lm(const PinholeCamera& cam, RigidTransform t, const std::vector<Vec3>& world,
                         const std::vector<Vec2>& image, int iterations, const std::optional<RigidTransform>& prior,
                         double prior_weight) {
  double lambda = 1e-3;
  auto cost_of = [&](const RigidTransform& x) {
    double c = 0;
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Vec3 pc = x.apply(world[i]);
      if (pc.z <= 1e-6) return std::numeric_limits<double>::infinity();
      const Vec2 d = *cam.project(pc) - image[i];
      c += glm::dot(d, d);
    }
    if (prior) {
      const Vec3 dr = rotation_to_vector(x.rotation * glm::transpose(prior->rotation));
      const Vec3 dt = x.translation - prior->translation;
      c += prior_weight * (glm::dot(dr, dr) * 1e4 + glm::dot(dt, dt));
    }
    return c;
  };
  double cost = cost_of(t);
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix<double, 6, 6> jtj = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> jtr = Eigen::Matrix<double, 6, 1>::Zero();
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Vec3 pc = t.apply(world[i]);
      const double iz = 1.0 / pc.z;
      const Vec2 proj(cam.fx() * pc.x * iz + cam.cx(), cam.fy() * pc.y * iz + cam.cy());
      const Vec2 r = proj - image[i];
      // d(proj)/d(pc)
      Eigen::Matrix<double, 2, 3> dp;
      dp << cam.fx() * iz, 0, -cam.fx() * pc.x * iz * iz, 0, cam.fy() * iz, -cam.fy() * pc.y * iz * iz;
      // d(pc)/d(omega) for pc = exp([omega]) R X + t: -[R X]x ; d(pc)/d(t) = I
      const Vec3 rx = pc - t.translation;
      Eigen::Matrix3d skew;
      skew << 0, rx.z, -rx.y, -rx.z, 0, rx.x, rx.y, -rx.x, 0;
      Eigen::Matrix<double, 2, 6> j;
      j.leftCols<3>() = dp * skew;
      j.rightCols<3>() = dp;
      jtj += j.transpose() * j;
      jtr += j.transpose() * Eigen::Vector2d(r.x, r.y);
    }
    if (prior) {
      const Vec3 dr = rotation_to_vector(t.rotation * glm::transpose(prior->rotation));
      const Vec3 dt = t.translation - prior->translation;
      for (int k = 0; k < 3; ++k) {
        jtj(k, k) += prior_weight * 1e4;
        jtr(k) += prior_weight * 1e4 * dr[k];
        jtj(3 + k, 3 + k) += prior_weight;
        jtr(3 + k) += prior_weight * dt[k];
      }
    }
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> a = jtj;
      for (int k = 0; k < 6; ++k) a(k, k) *= 1.0 + lambda;
      const Eigen::Matrix<double, 6, 1> step = a.ldlt().solve(-jtr);
      if (!step.allFinite()) break;
      RigidTransform next;
      next.rotation = rotation_from_vector(Vec3(step(0), step(1), step(2))) * t.rotation;
      next.translation = t.translation + Vec3(step(3), step(4), step(5));
      const double next_cost = cost_of(next);
      if (next_cost < cost) {
        t = next;
        const bool converged = cost - next_cost < 1e-12 * (1 + cost);
        cost = next_cost;
        lambda = std::max(lambda * 0.3, 1e-9);
        improved = true;
        if (converged) return t;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  t.rotation = orthonormalize(t.rotation);
  return t;
}

Vec3 bearing(const PinholeCamera& cam, const Vec2& px) { return glm::normalize(cam.ray(px)); }

Error degenerate(const std::string& what) { return make_error(ErrorCode::degenerate, "pose: " + what); }

}  // namespace

std::optional<RigidTransform> fit_rigid_transform(const std::vector<Vec3>& from, const std::vector<Vec3>& to) {
  if (from.size() != to.size() || from.size() < 3) return std::nullopt;
  Eigen::Vector3d cf = Eigen::Vector3d::Zero(), ct = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < from.size(); ++i) {
    cf += to_eigen(from[i]);
    ct += to_eigen(to[i]);
  }
  cf /= double(from.size());
  ct /= double(from.size());
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < from.size(); ++i) h += (to_eigen(from[i]) - cf) * (to_eigen(to[i]) - ct).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (svd.singularValues()(1) < 1e-9 * std::max(1.0, svd.singularValues()(0))) return std::nullopt;  // collinear
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  RigidTransform out;
  for (int c = 0; c < 3; ++c)
    for (int row = 0; row < 3; ++row) out.rotation[c][row] = r(row, c);
  out.translation = from_eigen(ct - r * cf);
  return out;
}

std::vector<RigidTransform> solve_p3p(const std::array<Vec3, 3>& world, const std::array<Vec3, 3>& j) {
  std::vector<RigidTransform> out;
  if (!usable_triangle(world[0], world[1], world[2])) return out;
  const double a2 = glm::dot(world[1] - world[2], world[1] - world[2]);
  const double b2 = glm::dot(world[0] - world[2], world[0] - world[2]);
  const double c2 = glm::dot(world[0] - world[1], world[0] - world[1]);
  const double ca = glm::dot(j[1], j[2]), cb = glm::dot(j[0], j[2]), cg = glm::dot(j[0], j[1]);
  // Grunert's quartic in v = s3 / s1 (Haralick et al. 1994, section 2.1).
  const double amc = (a2 - c2) / b2, apc = (a2 + c2) / b2;
  std::array<double, 5> coef;
  coef[4] = (amc - 1) * (amc - 1) - 4 * c2 / b2 * ca * ca;
  coef[3] = 4 * (amc * (1 - amc) * cb - (1 - apc) * ca * cg + 2 * c2 / b2 * ca * ca * cb);
  coef[2] = 2 * (amc * amc - 1 + 2 * amc * amc * cb * cb + 2 * (b2 - c2) / b2 * ca * ca - 4 * apc * ca * cb * cg +
                 2 * (b2 - a2) / b2 * cg * cg);
  coef[1] = 4 * (-amc * (1 + amc) * cb + 2 * a2 / b2 * cg * cg * cb - (1 - apc) * ca * cg);
  coef[0] = (1 + amc) * (1 + amc) - 4 * a2 / b2 * cg * cg;
  for (double v : quartic_real_roots(coef)) {
    if (!(v > 0)) continue;
    const double den = 2 * (cg - v * ca);
    if (std::abs(den) < 1e-12) continue;
    const double u = ((-1 + amc) * v * v - 2 * amc * cb * v + 1 + amc) / den;
    if (!(u > 0)) continue;
    const double s1sq = c2 / (1 + u * u - 2 * u * cg);
    if (!(s1sq > 0)) continue;
    double s[3] = {std::sqrt(s1sq), u * std::sqrt(s1sq), v * std::sqrt(s1sq)};
    // Polish the distances on the three law-of-cosines equations (Gauss-Newton).
    for (int it = 0; it < 3; ++it) {
      Eigen::Vector3d f(s[1] * s[1] + s[2] * s[2] - 2 * s[1] * s[2] * ca - a2, s[0] * s[0] + s[2] * s[2] - 2 * s[0] * s[2] * cb - b2,
                        s[0] * s[0] + s[1] * s[1] - 2 * s[0] * s[1] * cg - c2);
      Eigen::Matrix3d jac;
      jac << 0, 2 * s[1] - 2 * s[2] * ca, 2 * s[2] - 2 * s[1] * ca, 2 * s[0] - 2 * s[2] * cb, 0, 2 * s[2] - 2 * s[0] * cb,
          2 * s[0] - 2 * s[1] * cg, 2 * s[1] - 2 * s[0] * cg, 0;
      const Eigen::Vector3d step = jac.fullPivLu().solve(-f);
      if (!step.allFinite()) break;
      for (int k = 0; k < 3; ++k) s[k] += step(k);
    }
    const double tolerance = 1e-6 * (a2 + b2 + c2);
    const double e1 = s[1] * s[1] + s[2] * s[2] - 2 * s[1] * s[2] * ca - a2;
    const double e2 = s[0] * s[0] + s[2] * s[2] - 2 * s[0] * s[2] * cb - b2;
    const double e3 = s[0] * s[0] + s[1] * s[1] - 2 * s[0] * s[1] * cg - c2;
    if (std::abs(e1) + std::abs(e2) + std::abs(e3) > tolerance || s[0] <= 0 || s[1] <= 0 || s[2] <= 0) continue;
    const std::vector<Vec3> cam_pts = {j[0] * s[0], j[1] * s[1], j[2] * s[2]};
    auto t = fit_rigid_transform({world[0], world[1], world[2]}, cam_pts);
    if (!t) continue;
    // Skip duplicates (double roots).
    bool dup = false;
    for (const auto& o : out) dup |= rotation_angle_between(o.rotation, t->rotation) < 1e-9 && glm::length(o.translation - t->translation) < 1e-6;
    if (!dup) out.push_back(*t);
  }
  return out;
}

Result<void> check_pose_input(const PinholeCamera& camera, const FeaturePointSet& image,
                              std::span<const FeaturePointId> needed) {
  if (auto v = validate(image); !v) return make_error(ErrorCode::invalid_argument, "pose: " + v.error().message);
  std::vector<Vec2> pts;
  for (auto id : needed) {
    if (!image.valid(id)) return degenerate(std::string(info(id).name) + " is not valid");
    const Vec2 p = image.at(id);
    if (p.x < -camera.width() || p.y < -camera.height() || p.x > 2.0 * camera.width() || p.y > 2.0 * camera.height())
      return degenerate(std::string(info(id).name) + " lies far outside the image");
    pts.push_back(p);
  }
  for (std::size_t i = 0; i < pts.size(); ++i)
    for (std::size_t k = i + 1; k < pts.size(); ++k)
      if (glm::length(pts[i] - pts[k]) < 0.5) return degenerate("coincident points");
  // Not all on one line.
  double best_area = 0, span = 0;
  for (std::size_t i = 0; i < pts.size(); ++i)
    for (std::size_t k = i + 1; k < pts.size(); ++k) {
      span = std::max(span, glm::length(pts[i] - pts[k]));
      for (std::size_t m = k + 1; m < pts.size(); ++m) {
        const Vec2 u = pts[k] - pts[i], w = pts[m] - pts[i];
        best_area = std::max(best_area, std::abs(u.x * w.y - u.y * w.x));
      }
    }
  if (best_area < 0.01 * span * span) return degenerate("the points are (nearly) collinear");
  return {};
}

// ---- The paper's method -----------------------------------------------------------------

Result<PoseResult> solve_pose_paper(const PinholeCamera& cam, const FeaturePointSet& image, const ModelPoints& model) {
  static constexpr std::array<FeaturePointId, 6> needed = {P::brow_r_outer, P::brow_l_outer, P::eye_r_outer,
                                                           P::eye_l_outer,  P::nostril_r,    P::nostril_l};
  if (auto ok = check_pose_input(cam, image, needed); !ok) return ok.error();
  const Vec2 n_img = 0.5 * (image.at(P::nostril_r) + image.at(P::nostril_l));
  const Vec3 n_model = 0.5 * (model[index(P::nostril_r)] + model[index(P::nostril_l)]);
  PoseResult result;
  std::vector<RigidTransform> chosen;
  std::vector<double> chosen_err;
  // Two triples: outer brow ends (B, N, M with A as the judge) and outer eye corners (D, N,
  // M_CD with C as the judge).
  const std::array<std::pair<FeaturePointId, FeaturePointId>, 2> pairs = {{{P::brow_r_outer, P::brow_l_outer},
                                                                           {P::eye_r_outer, P::eye_l_outer}}};
  for (const auto& [ida, idb] : pairs) {
    const Vec2 a_img = image.at(ida), b_img = image.at(idb), m_img = 0.5 * (a_img + b_img);
    const Vec3 a_model = model[index(ida)], b_model = model[index(idb)], m_model = 0.5 * (a_model + b_model);
    const auto solutions = solve_p3p({b_model, n_model, m_model}, {bearing(cam, b_img), bearing(cam, n_img), bearing(cam, m_img)});
    result.candidates += static_cast<int>(solutions.size());
    // The paper's choice by AM against BM: the candidates differ in which brow end is
    // nearer the camera, which shows in the image as AM against BM. In its measurable form:
    // the candidate whose A (the fourth point, A = 2M - B in the model) lands where A is
    // seen, which makes the image's AM and BM come out as observed.
    const RigidTransform* best = nullptr;
    double best_err = std::numeric_limits<double>::max();
    for (const auto& s : solutions) {
      // A face the analyzer found looks at the camera (assumption (e) and a visible face):
      // the mirrored branches that turn it more than about 70 degrees away are out.
      const Vec3 forward = s.rotation * Vec3(0, 0, 1);
      if (forward.z > -0.35) continue;
      const auto a_pred = cam.project(s.apply(a_model));
      if (!a_pred) continue;
      const double err = glm::length(*a_pred - a_img);
      if (err < best_err) {
        best_err = err;
        best = &s;
      }
    }
    (void)b_img;
    if (best) {
      chosen.push_back(*best);
      chosen_err.push_back(best_err);
    }
  }
  if (chosen.empty()) return degenerate("no real P3P solution for the brow or eye triple");
  // The average, when the two triples agree; when one picked another branch (more than 10
  // degrees apart), the one whose fourth point fits better.
  if (chosen.size() == 2 && rotation_angle_between(chosen[0].rotation, chosen[1].rotation) > deg_to_rad(10.0)) {
    const std::size_t keep = chosen_err[0] <= chosen_err[1] ? 0 : 1;
    chosen = {chosen[keep]};
  }
  // The average: mean translation, and the rotation nearest to the mean matrix.
  Mat3 sum(0.0);
  Vec3 t(0.0);
  for (const auto& c : chosen) {
    sum += c.rotation;
    t += c.translation;
  }
  RigidTransform avg{orthonormalize(sum * (1.0 / chosen.size())), t / double(chosen.size())};
  if (!is_rotation(avg.rotation, 1e-6) || !is_finite(avg.translation) || avg.translation.z <= 0)
    return degenerate("the triples disagree (no consistent pose)");
  result.pose.head_to_camera = avg;
  std::vector<Vec3> w;
  std::vector<Vec2> im;
  for (auto id : {P::brow_r_outer, P::brow_l_outer, P::eye_r_outer, P::eye_l_outer, P::nostril_r, P::nostril_l}) {
    w.push_back(model[index(id)]);
    im.push_back(image.at(id));
  }
  result.rms_reprojection_px = reprojection_rms(cam, avg, w, im);
  return result;
}

// ---- The refined method -----------------------------------------------------------------

Result<PoseResult> solve_pose_refined(const PinholeCamera& cam, const FeaturePointSet& image, const ModelPoints& model,
                                      const std::optional<HeadPose>& previous, const RefineOptions& options) {
  std::vector<FeaturePointId> used;
  for (auto id : kRigidPoints)
    if (image.valid(id)) used.push_back(id);
  if (used.size() < 4) return degenerate("fewer than four rigid points are valid");
  if (auto ok = check_pose_input(cam, image, used); !ok) return ok.error();
  std::vector<Vec3> world;
  std::vector<Vec2> pixels;
  for (auto id : used) {
    world.push_back(model[index(id)]);
    pixels.push_back(image.at(id));
  }
  // Starts: P3P on well-spread triples of what is valid, plus the previous pose.
  PoseResult result;
  std::vector<RigidTransform> starts;
  auto add_triple = [&](FeaturePointId a, FeaturePointId b, FeaturePointId c) {
    if (!image.valid(a) || !image.valid(b) || !image.valid(c)) return;
    const auto s = solve_p3p({model[index(a)], model[index(b)], model[index(c)]},
                             {bearing(cam, image.at(a)), bearing(cam, image.at(b)), bearing(cam, image.at(c))});
    result.candidates += static_cast<int>(s.size());
    starts.insert(starts.end(), s.begin(), s.end());
  };
  auto best_start_rms = [&] {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& s : starts) best = std::min(best, reprojection_rms(cam, s, world, pixels));
    return best;
  };
  add_triple(P::eye_r_outer, P::eye_l_outer, P::nostril_r);
  // A second triple only when the first left no good start (P3P's branches can all be off
  // when a point of the triple is noisy).
  if (best_start_rms() > 4.0) add_triple(P::eye_l_outer, P::eye_r_outer, P::nostril_l);
  if (starts.empty()) {
    add_triple(P::eye_r_inner, P::eye_l_inner, P::nostril_r);
    add_triple(P::brow_r_inner, P::eye_l_outer, P::nostril_l);
  }
  if (previous && validate(*previous).ok()) starts.push_back(previous->head_to_camera);
  if (starts.empty()) return degenerate("no P3P solution and no previous pose");
  // The best start by reprojection over all used points (this settles P3P's ambiguity).
  const RigidTransform* best = nullptr;
  double best_rms = std::numeric_limits<double>::infinity();
  for (const auto& s : starts) {
    const double rms = reprojection_rms(cam, s, world, pixels);
    if (rms < best_rms) {
      best_rms = rms;
      best = &s;
    }
  }
  if (!best || !std::isfinite(best_rms)) return degenerate("every start puts the head behind the camera");
  std::optional<RigidTransform> prior;
  if (previous && options.previous_weight > 0) prior = previous->head_to_camera;
  const RigidTransform refined = refine_lm(cam, *best, world, pixels, options.max_iterations, prior, options.previous_weight);
  result.pose.head_to_camera = refined;
  result.rms_reprojection_px = reprojection_rms(cam, refined, world, pixels);
  if (auto v = validate(result.pose); !v || !std::isfinite(result.rms_reprojection_px))
    return degenerate("the refinement diverged");
  return result;
}

}  // namespace mbasic::decoder
