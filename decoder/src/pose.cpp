// The pose solvers (pose.hpp): the paper's P3P on three points, Grunert's and Lambda Twist's
// P3P, the rigid fit and the refined, expression-weighted Gauss-Newton fit. Over 600 lines
// on purpose: they share this file's numerical helpers (the quartic and cubic roots, the law
// of cosines, the projection's Jacobian) and are read side by side against
// docs/head-model.md; the reference and the fast path of each step sit together.
#include "mbasic/decoder/pose.hpp"

#include <algorithm>
#include <cmath>
#include <span>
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

// Fixed-capacity matrices: at most every feature point, no heap in the solver's loop.
constexpr int kMaxRows = 2 * static_cast<int>(kFeaturePointCount);
constexpr int kParams = static_cast<int>(kParamCount);
using ResidualVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRows, 1>;
using PoseJacobian = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor, kMaxRows, 6>;

Eigen::Matrix<double, 2, 3> projection_jacobian(const PinholeCamera& cam, const Vec3& pc) {
  const double iz = 1.0 / pc.z;
  Eigen::Matrix<double, 2, 3> dp;
  dp << cam.fx() * iz, 0, -cam.fx() * pc.x * iz * iz, 0, cam.fy() * iz, -cam.fy() * pc.y * iz * iz;
  return dp;
}

// Image residuals (2 per point) and their Jacobian over the 6 DoF: the rotation as a small
// rotation vector applied on the left, and the translation. False when a point is behind the
// camera.
bool residuals(const PinholeCamera& cam, const RigidTransform& t, const std::vector<Vec3>& world,
               const std::vector<Vec2>& image, ResidualVector& r, PoseJacobian* jac) {
  const auto n = static_cast<Eigen::Index>(world.size());
  r.resize(2 * n);
  if (jac) jac->resize(2 * n, 6);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vec3 pc = t.apply(world[i]);
    if (pc.z <= 1e-6) return false;
    r(2 * i) = cam.fx() * pc.x / pc.z + cam.cx() - image[i].x;
    r(2 * i + 1) = cam.fy() * pc.y / pc.z + cam.cy() - image[i].y;
    if (!jac) continue;
    const auto dp = projection_jacobian(cam, pc);
    // d(pc)/d(omega) for pc = exp([omega]) R X + t is -[R X]x; d(pc)/d(t) = I.
    const Vec3 rx = pc - t.translation;
    Eigen::Matrix3d skew;
    skew << 0, rx.z, -rx.y, -rx.z, 0, rx.x, rx.y, -rx.x, 0;
    jac->block<2, 3>(2 * i, 0) = dp * skew;
    jac->block<2, 3>(2 * i, 3) = dp;
  }
  return true;
}

// Residuals whose covariance is sigma^2 I + U U' : pixel noise plus how expressions move the
// points (U: image px per unit of each parameter, seen from a fixed pose). By Woodbury's
// identity sigma^2 S^-1 = I - U (sigma^2 I + U'U)^-1 U', so the generalised least-squares
// terms need a 20x20 system, not a (2n)x(2n) one; in px^2.
class ExpressionWeighting {
 public:
  using Whitened = std::array<std::array<double, 6>, kParams>;  // L^-1 U' J
  using WhitenedVector = std::array<double, kParams>;           // L^-1 U' r

  // False when a point is behind the camera or the system is not positive definite.
  bool build(const PinholeCamera& cam, const RigidTransform& t, const std::vector<Vec3>& world,
             std::span<const FeaturePointId> ids, const PointMotion& motion, double pixel_sigma) {
    count_ = 0;
    Eigen::Matrix<double, kParams, kParams> inner = Eigen::Matrix<double, kParams, kParams>::Zero();
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Vec3 pc = t.apply(world[i]);
      if (pc.z <= 1e-6) return false;
      const auto dp = projection_jacobian(cam, pc);
      const std::size_t first = count_;
      for (int m = 0; m < kParams; ++m) {
        const Vec3 d0 = motion.mm[index(ids[i])][static_cast<std::size_t>(m)];
        if (glm::dot(d0, d0) < 1e-12) continue;
        const Vec3 d = t.rotation * d0;
        const Eigen::Vector2d seen = dp * Eigen::Vector3d(d.x, d.y, d.z);
        entries_[count_++] = {2 * static_cast<int>(i), m, seen.x(), seen.y()};
      }
      // U'U, point by point: a point's entries only meet each other.
      for (std::size_t e = first; e < count_; ++e)
        for (std::size_t f = first; f < count_; ++f)
          inner(entries_[e].param, entries_[f].param) +=
              entries_[e].u0 * entries_[f].u0 + entries_[e].u1 * entries_[f].u1;
    }
    inner.diagonal().array() += pixel_sigma * pixel_sigma;
    const Eigen::LLT<Eigen::Matrix<double, kParams, kParams>> llt(inner);
    if (llt.info() != Eigen::Success) return false;
    const Eigen::Matrix<double, kParams, kParams> l = llt.matrixL();
    for (int i = 0; i < kParams; ++i) {
      for (int k = 0; k < i; ++k) l_[i][k] = l(i, k);
      inv_diag_[i] = 1.0 / l(i, i);
    }
    return true;
  }

  // L^-1 U' J, and L^-1 U' r: the few entries of U, then the triangle.
  Whitened whiten_jacobian(const PoseJacobian& j) const {
    Whitened ut{};
    for (std::size_t e = 0; e < count_; ++e) {
      const Entry& en = entries_[e];
      for (int c = 0; c < 6; ++c) ut[en.param][c] += en.u0 * j(en.row, c) + en.u1 * j(en.row + 1, c);
    }
    // Forward substitution: L out = ut.
    for (int i = 0; i < kParams; ++i) {
      for (int k = 0; k < i; ++k)
        for (int c = 0; c < 6; ++c) ut[i][c] -= l_[i][k] * ut[k][c];
      for (int c = 0; c < 6; ++c) ut[i][c] *= inv_diag_[i];
    }
    return ut;
  }
  WhitenedVector whiten_residual(const ResidualVector& r) const {
    WhitenedVector ut{};
    for (std::size_t e = 0; e < count_; ++e)
      ut[entries_[e].param] += entries_[e].u0 * r(entries_[e].row) + entries_[e].u1 * r(entries_[e].row + 1);
    for (int i = 0; i < kParams; ++i) {
      for (int k = 0; k < i; ++k) ut[i] -= l_[i][k] * ut[k];
      ut[i] *= inv_diag_[i];
    }
    return ut;
  }
  // J' S^-1 J sigma^2 with a = whiten_jacobian(J).
  static Eigen::Matrix<double, 6, 6> normal_matrix(const PoseJacobian& j, const Whitened& a) {
    Eigen::Matrix<double, 6, 6> h = j.transpose().lazyProduct(j);
    for (int r = 0; r < 6; ++r)
      for (int c = r; c < 6; ++c) {
        double sum = 0;
        for (int i = 0; i < kParams; ++i) sum += a[i][r] * a[i][c];
        h(r, c) -= sum;
        if (c != r) h(c, r) -= sum;
      }
    return h;
  }
  // r' S^-1 r sigma^2 = |r|^2 - |L^-1 U' r|^2, with b = whiten_residual(r).
  static double cost(const ResidualVector& r, const WhitenedVector& b) {
    double c = r.squaredNorm();
    for (double v : b) c -= v * v;
    return c;
  }
  // J' S^-1 r sigma^2, with a = whiten_jacobian(J) and b = whiten_residual(r).
  static Eigen::Matrix<double, 6, 1> gradient(const ResidualVector& r, const PoseJacobian& j, const Whitened& a,
                                              const WhitenedVector& b) {
    Eigen::Matrix<double, 6, 1> g = j.transpose().lazyProduct(r);
    for (int i = 0; i < kParams; ++i)
      for (int c = 0; c < 6; ++c) g(c) -= a[i][c] * b[i];
    return g;
  }

 private:
  struct Entry {
    int row;  // the point's first residual row (x; y is row + 1)
    int param;
    double u0, u1;  // U(row, param), U(row + 1, param)
  };
  // Each point moves with a few parameters only (a brow with two, a nostril with five): 72
  // of the 440 entries of U for the 22 points of the default head.
  std::array<Entry, kFeaturePointCount * kParamCount> entries_;
  std::size_t count_ = 0;
  // L L' = sigma^2 I + U'U: the strict lower triangle, and 1 / the diagonal.
  std::array<std::array<double, kParams>, kParams> l_;
  std::array<double, kParams> inv_diag_;
};

// The pull toward a previous pose: prior_weight * (1e4 |rotation difference (rad)|^2 +
// |translation difference (mm)|^2), in px^2 like the reprojection cost; none without a pose.
struct PosePrior {
  const std::optional<RigidTransform>& pose;
  double weight;
  double cost(const RigidTransform& x) const {
    if (!pose) return 0.0;
    const Vec3 dr = rotation_to_vector(x.rotation * glm::transpose(pose->rotation));
    const Vec3 dt = x.translation - pose->translation;
    return weight * (glm::dot(dr, dr) * 1e4 + glm::dot(dt, dt));
  }
  void add_gradient(const RigidTransform& x, Eigen::Matrix<double, 6, 1>& g) const {
    if (!pose) return;
    const Vec3 dr = rotation_to_vector(x.rotation * glm::transpose(pose->rotation));
    const Vec3 dt = x.translation - pose->translation;
    for (int k = 0; k < 3; ++k) {
      g(k) += weight * 1e4 * dr[k];
      g(3 + k) += weight * dt[k];
    }
  }
  void add_hessian(Eigen::Matrix<double, 6, 6>& h) const {
    if (!pose) return;
    for (int k = 0; k < 3; ++k) {
      h(k, k) += weight * 1e4;
      h(3 + k, 3 + k) += weight;
    }
  }
};

// Levenberg-Marquardt on the reprojection error over 6 DoF,
// with an optional pull toward a prior pose.
RigidTransform refine_lm(const PinholeCamera& cam, RigidTransform t, const std::vector<Vec3>& world,
                         const std::vector<Vec2>& image, int iterations, const std::optional<RigidTransform>& prior,
                         double prior_weight) {
  double lambda = 1e-3;
  ResidualVector r;
  PoseJacobian jac;
  const PosePrior pull{prior, prior_weight};
  auto cost_of = [&](const RigidTransform& x) {
    if (!residuals(cam, x, world, image, r, nullptr)) return std::numeric_limits<double>::infinity();
    return r.squaredNorm() + pull.cost(x);
  };
  double cost = cost_of(t);
  for (int it = 0; it < iterations; ++it) {
    residuals(cam, t, world, image, r, &jac);
    Eigen::Matrix<double, 6, 6> jtj = jac.transpose().lazyProduct(jac);
    Eigen::Matrix<double, 6, 1> jtr = jac.transpose().lazyProduct(r);
    pull.add_hessian(jtj);
    pull.add_gradient(t, jtr);
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> a = jtj;
      for (int k = 0; k < 6; ++k) a(k, k) *= 1.0 + lambda;
      const Eigen::Matrix<double, 6, 1> step = a.ldlt().solve(-jtr);
      if (!step.allFinite()) break;
      // At the minimum rounding decides whether a step "improves": stop on a step far below
      // the noise (1e-7 rad, 1e-5 mm) rather than damp it eight times.
      if (step.head<3>().squaredNorm() < 1e-14 && step.tail<3>().squaredNorm() < 1e-10) {
        t.rotation = orthonormalize(t.rotation);
        return t;
      }
      RigidTransform next;
      next.rotation = rotation_from_vector(Vec3(step(0), step(1), step(2))) * t.rotation;
      next.translation = t.translation + Vec3(step(3), step(4), step(5));
      const double next_cost = cost_of(next);
      if (next_cost < cost) {
        t = next;
        // A relative decrease of 1e-9 is a pose change far below what the noise allows.
        const bool converged = cost - next_cost < 1e-9 * (1 + cost);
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

// The expression-weighted fit from a start near the minimum (the rigid fit): Gauss-Newton
// whose Jacobian and normal matrix are kept for several steps (the chord method) and formed
// again only when a step stops paying, since near the minimum they barely change while
// forming them is most of the cost.
RigidTransform refine_weighted(const PinholeCamera& cam, RigidTransform t, const std::vector<Vec3>& world,
                               const std::vector<Vec2>& image, const ExpressionWeighting& weighting, int refreshes,
                               const std::optional<RigidTransform>& prior, double prior_weight) {
  ResidualVector r, r_next;
  PoseJacobian jac;
  const PosePrior pull{prior, prior_weight};
  if (!residuals(cam, t, world, image, r, &jac)) return t;
  ExpressionWeighting::WhitenedVector b = weighting.whiten_residual(r), b_next;
  double cost = ExpressionWeighting::cost(r, b) + pull.cost(t);
  for (int refresh = 0; refresh < refreshes; ++refresh) {
    if (refresh > 0) residuals(cam, t, world, image, r, &jac);
    const auto a = weighting.whiten_jacobian(jac);
    Eigen::Matrix<double, 6, 6> h = ExpressionWeighting::normal_matrix(jac, a);
    pull.add_hessian(h);
    const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> solver(h);
    if (solver.info() != Eigen::Success) break;
    bool progressed = false;
    for (int step_count = 0; step_count < 10; ++step_count) {
      Eigen::Matrix<double, 6, 1> g = ExpressionWeighting::gradient(r, jac, a, b);
      pull.add_gradient(t, g);
      const Eigen::Matrix<double, 6, 1> step = solver.solve(-g);
      if (!step.allFinite()) break;
      RigidTransform next;
      next.rotation = rotation_from_vector(Vec3(step(0), step(1), step(2))) * t.rotation;
      next.translation = t.translation + Vec3(step(3), step(4), step(5));
      if (!residuals(cam, next, world, image, r_next, nullptr)) break;
      b_next = weighting.whiten_residual(r_next);
      const double next_cost = ExpressionWeighting::cost(r_next, b_next) + pull.cost(next);
      if (!(next_cost < cost)) break;
      // Done when the cost stops falling or the step is far below what the noise allows
      // (1e-5 rad and 1e-3 mm against errors of 1e-2 rad and millimetres).
      const bool converged = cost - next_cost < 1e-7 * (1 + cost) ||
                             (step.head<3>().squaredNorm() < 1e-10 && step.tail<3>().squaredNorm() < 1e-6);
      t = next;
      r = r_next;
      b = b_next;
      cost = next_cost;
      progressed = true;
      if (converged) return t;
    }
    if (!progressed) break;
  }
  t.rotation = orthonormalize(t.rotation);
  return t;
}

Vec3 bearing(const PinholeCamera& cam, const Vec2& px) { return glm::normalize(cam.ray(px)); }

Error degenerate(const std::string& what) { return make_error(ErrorCode::degenerate, "pose: " + what); }

}  // namespace

namespace {

// The three law-of-cosines equations of P3P on the depths s along unit bearings, in
// Haralick's naming: a2 = |X1 - X2|^2 (the side opposite point 0) with ca the cosine between
// bearings 1 and 2; b2 and cb opposite point 1; c2 and cg opposite point 2.
struct LawOfCosines {
  double a2, b2, c2, ca, cb, cg;
  static LawOfCosines of(const std::array<Vec3, 3>& world, const std::array<Vec3, 3>& j) {
    return {glm::dot(world[1] - world[2], world[1] - world[2]),
            glm::dot(world[0] - world[2], world[0] - world[2]),
            glm::dot(world[0] - world[1], world[0] - world[1]),
            glm::dot(j[1], j[2]),
            glm::dot(j[0], j[2]),
            glm::dot(j[0], j[1])};
  }
  Eigen::Vector3d residual(const std::array<double, 3>& s) const {
    return {s[1] * s[1] + s[2] * s[2] - 2 * s[1] * s[2] * ca - a2,
            s[0] * s[0] + s[2] * s[2] - 2 * s[0] * s[2] * cb - b2,
            s[0] * s[0] + s[1] * s[1] - 2 * s[0] * s[1] * cg - c2};
  }
};

// A few Gauss-Newton steps on the three equations (a closed form's roots carry rounding),
// then the acceptance test: positive depths that satisfy the equations.
bool polish_depths(const LawOfCosines& law, std::array<double, 3>& s) {
  for (int it = 0; it < 3; ++it) {
    const Eigen::Vector3d f = law.residual(s);
    Eigen::Matrix3d jac;
    jac << 0, 2 * s[1] - 2 * s[2] * law.ca, 2 * s[2] - 2 * s[1] * law.ca, 2 * s[0] - 2 * s[2] * law.cb, 0,
        2 * s[2] - 2 * s[0] * law.cb, 2 * s[0] - 2 * s[1] * law.cg, 2 * s[1] - 2 * s[0] * law.cg, 0;
    const Eigen::Vector3d step = jac.fullPivLu().solve(-f);
    if (!step.allFinite()) break;
    for (int k = 0; k < 3; ++k) s[k] += step(k);
  }
  const double tolerance = 1e-6 * (law.a2 + law.b2 + law.c2);
  return law.residual(s).cwiseAbs().sum() <= tolerance && s[0] > 0 && s[1] > 0 && s[2] > 0;
}

// Double roots give the same pose twice.
void add_unique(std::vector<RigidTransform>& out, const RigidTransform& t) {
  for (const auto& o : out)
    if (rotation_angle_between(o.rotation, t.rotation) < 1e-9 && glm::length(o.translation - t.translation) < 1e-6)
      return;
  out.push_back(t);
}

// Real roots of c3 x^3 + c2 x^2 + c1 x + c0 (c3 != 0): Cardano / the trigonometric form,
// polished by Newton.
std::vector<double> cubic_real_roots(double c3, double c2, double c1, double c0) {
  const double a = c2 / c3, b = c1 / c3, c = c0 / c3;
  const double q = (a * a - 3 * b) / 9, r = (2 * a * a * a - 9 * a * b + 27 * c) / 54;
  std::vector<double> roots;
  if (r * r < q * q * q) {
    const double theta = std::acos(std::clamp(r / std::sqrt(q * q * q), -1.0, 1.0));
    const double m = -2 * std::sqrt(q);
    for (int k = 0; k < 3; ++k) roots.push_back(m * std::cos((theta + 2 * k * kPi) / 3) - a / 3);
  } else {
    const double big = -std::copysign(std::cbrt(std::abs(r) + std::sqrt(r * r - q * q * q)), r);
    const double small = big != 0 ? q / big : 0;
    roots.push_back(big + small - a / 3);
  }
  for (double& x : roots)
    for (int k = 0; k < 2; ++k) {
      const double f = ((x + a) * x + b) * x + c, df = (3 * x + 2 * a) * x + b;
      if (std::abs(df) > 1e-300) x -= f / df;
    }
  return roots;
}

// det(A + g B) = k0 + k1 g + k2 g^2 + k3 g^3, by columns (multilinearity of the determinant).
std::array<double, 4> pencil_determinant(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  auto det3 = [](const Eigen::Vector3d& x, const Eigen::Vector3d& y, const Eigen::Vector3d& z) {
    return x.dot(y.cross(z));
  };
  const auto a0 = a.col(0), a1 = a.col(1), a2 = a.col(2), b0 = b.col(0), b1 = b.col(1), b2 = b.col(2);
  return {a.determinant(), det3(b0, a1, a2) + det3(a0, b1, a2) + det3(a0, a1, b2),
          det3(a0, b1, b2) + det3(b0, a1, b2) + det3(b0, b1, a2), b.determinant()};
}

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
  const LawOfCosines law = LawOfCosines::of(world, j);
  const auto [a2, b2, c2, ca, cb, cg] = law;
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
    std::array<double, 3> s = {std::sqrt(s1sq), u * std::sqrt(s1sq), v * std::sqrt(s1sq)};
    if (!polish_depths(law, s)) continue;
    const std::vector<Vec3> cam_pts = {j[0] * s[0], j[1] * s[1], j[2] * s[2]};
    auto t = fit_rigid_transform({world[0], world[1], world[2]}, cam_pts);
    if (t) add_unique(out, *t);
  }
  return out;
}

// Long on purpose: Persson and Nordberg's algorithm step by step, as their paper numbers it; the
// reference (solve_p3p) checks it.
std::vector<RigidTransform> solve_p3p_lambda_twist(const std::array<Vec3, 3>& world, const std::array<Vec3, 3>& y) {
  std::vector<RigidTransform> out;
  if (!usable_triangle(world[0], world[1], world[2])) return out;
  const LawOfCosines law = LawOfCosines::of(world, y);
  // In Lambda Twist's naming: aij = |Xi - Xj|^2, cij = yi . yj.
  const double a12 = law.c2, a13 = law.b2, a23 = law.a2, c12 = law.cg, c13 = law.cb, c23 = law.ca;
  // The depths L = (l1, l2, l3) satisfy L' Mij L = aij, three quadrics. Two homogeneous
  // combinations, L' D1 L = 0 and L' D2 L = 0, are conics through every solution.
  Eigen::Matrix3d m12, m13, m23;
  m12 << 1, -c12, 0, -c12, 1, 0, 0, 0, 0;
  m13 << 1, 0, -c13, 0, 0, 0, -c13, 0, 1;
  m23 << 0, 0, 0, 0, 1, -c23, 0, -c23, 1;
  const Eigen::Matrix3d d1 = a23 * m12 - a12 * m23, d2 = a23 * m13 - a13 * m23;
  // A degenerate member D0 = D1 + g D2 of their pencil is a pair of planes through the
  // origin; a real pair (eigenvalues of opposite sign) holds every real solution, so one
  // plane pair and one more quadric give them all: the cubic replaces Grunert's quartic.
  const auto k = pencil_determinant(d1, d2);
  std::vector<Eigen::Matrix3d> members;
  const double scale = std::abs(k[0]) + std::abs(k[1]) + std::abs(k[2]) + std::abs(k[3]);
  if (!(scale > 0)) return out;
  if (std::abs(k[3]) > 1e-12 * scale) {
    for (double g : cubic_real_roots(k[3], k[2], k[1], k[0])) members.push_back(d1 + g * d2);
  } else {
    members.push_back(d2);  // the root at infinity: D2 itself is degenerate
    if (std::abs(k[2]) > 1e-12 * scale) {
      const double disc = k[1] * k[1] - 4 * k[2] * k[0];
      if (disc >= 0)
        for (double sign : {-1.0, 1.0}) members.push_back(d1 + (-k[1] + sign * std::sqrt(disc)) / (2 * k[2]) * d2);
    } else if (std::abs(k[1]) > 1e-12 * scale) {
      members.push_back(d1 - k[0] / k[1] * d2);
    }
  }
  // The best-conditioned real plane pair: the largest smaller eigenvalue against the null one.
  Eigen::Matrix3d e;
  double sigma_p = 0, sigma_n = 0, quality = 0;
  for (const auto& d0 : members) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(d0);
    const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
    // The null eigenvalue is the one nearest zero; the other two must straddle it.
    int null = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(ev(i)) < std::abs(ev(null))) null = i;
    const int lo = null == 0 ? 1 : 0, hi = null == 2 ? 1 : 2;
    if (!(ev(lo) < 0 && ev(hi) > 0)) continue;
    const double q = std::min(-ev(lo), ev(hi)) / (std::abs(ev(null)) + 1e-300);
    if (q > quality) {
      quality = q;
      e.col(0) = eig.eigenvectors().col(hi);
      e.col(1) = eig.eigenvectors().col(lo);
      sigma_p = ev(hi);
      sigma_n = -ev(lo);
    }
  }
  if (quality < 10) return out;
  // The world triangle's frame, for the pose in closed form: R X = Y.
  Eigen::Matrix3d x;
  const Eigen::Vector3d w0(world[0].x, world[0].y, world[0].z), w1(world[1].x, world[1].y, world[1].z),
      w2(world[2].x, world[2].y, world[2].z);
  x.col(0) = w0 - w1;
  x.col(1) = w0 - w2;
  x.col(2) = x.col(0).cross(x.col(1));
  const Eigen::Matrix3d x_inv = x.inverse();
  const Eigen::Vector3d y0(y[0].x, y[0].y, y[0].z), y1(y[1].x, y[1].y, y[1].z), y2(y[2].x, y[2].y, y[2].z);
  for (double sign : {-1.0, 1.0}) {
    // sigma_p (e0.L)^2 = sigma_n (e1.L)^2: the plane (e0 - sign ratio e1) . L = 0.
    const Eigen::Vector3d normal = (e.col(0) * std::sqrt(sigma_p) - sign * std::sqrt(sigma_n) * e.col(1)).normalized();
    Eigen::Index axis;
    normal.cwiseAbs().minCoeff(&axis);
    const Eigen::Vector3d u = normal.cross(Eigen::Vector3d::Unit(axis)).normalized(), v = normal.cross(u);
    // L = alpha u + beta v on the plane; the quadric D2 (or D1, whichever is not flat on
    // the plane) fixes the direction, M23 the scale.
    auto restricted = [&](const Eigen::Matrix3d& m) {
      return Eigen::Vector3d(u.dot(m * u), 2 * u.dot(m * v), v.dot(m * v));
    };
    Eigen::Vector3d abc = restricted(d2);
    if (const Eigen::Vector3d alt = restricted(d1); alt.cwiseAbs().sum() > abc.cwiseAbs().sum()) abc = alt;
    const double disc = abc(1) * abc(1) - 4 * abc(0) * abc(2);
    if (disc < 0) continue;
    std::array<Eigen::Vector3d, 2> dirs;
    const double root = std::sqrt(disc);
    if (std::abs(abc(0)) >= std::abs(abc(2))) {
      if (abc(0) == 0) continue;
      for (int r = 0; r < 2; ++r) dirs[r] = (-abc(1) + (r ? root : -root)) / (2 * abc(0)) * u + v;
    } else {
      for (int r = 0; r < 2; ++r) dirs[r] = u + (-abc(1) + (r ? root : -root)) / (2 * abc(2)) * v;
    }
    for (const auto& dir : dirs) {
      const double norm = dir.dot(m23 * dir);
      if (!(norm > 0)) continue;
      Eigen::Vector3d l = dir * std::sqrt(a23 / norm);
      if (l.sum() < 0) l = -l;
      std::array<double, 3> s = {l(0), l(1), l(2)};
      if (!polish_depths(law, s)) continue;
      Eigen::Matrix3d cam;
      cam.col(0) = s[0] * y0 - s[1] * y1;
      cam.col(1) = s[0] * y0 - s[2] * y2;
      cam.col(2) = cam.col(0).cross(cam.col(1));
      const Eigen::Matrix3d r = cam * x_inv;
      RigidTransform t;
      for (int c = 0; c < 3; ++c)
        for (int row = 0; row < 3; ++row) t.rotation[c][row] = r(row, c);
      t.rotation = orthonormalize(t.rotation);
      t.translation = Vec3(y[0] * s[0]) - t.rotation * world[0];
      if (is_finite(t.translation)) add_unique(out, t);
    }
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
  const std::array<std::pair<FeaturePointId, FeaturePointId>, 2> pairs = {
      {{P::brow_r_outer, P::brow_l_outer}, {P::eye_r_outer, P::eye_l_outer}}};
  for (const auto& [ida, idb] : pairs) {
    const Vec2 a_img = image.at(ida), b_img = image.at(idb), m_img = 0.5 * (a_img + b_img);
    const Vec3 a_model = model[index(ida)], b_model = model[index(idb)], m_model = 0.5 * (a_model + b_model);
    const auto solutions =
        solve_p3p({b_model, n_model, m_model}, {bearing(cam, b_img), bearing(cam, n_img), bearing(cam, m_img)});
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

// Long on purpose: the start, the weights and the Gauss-Newton loop share the normal equations'
// state.
Result<PoseResult> solve_pose_refined(const PinholeCamera& cam, const FeaturePointSet& image, const ModelPoints& model,
                                      const std::optional<HeadPose>& previous, const RefineOptions& options) {
  std::vector<FeaturePointId> used;
  for (auto id : kRigidPoints)
    if (image.valid(id)) used.push_back(id);
  if (used.size() < 4) return degenerate("fewer than four rigid points are valid");
  if (auto ok = check_pose_input(cam, image, used); !ok) return ok.error();
  std::vector<Vec3> world;
  std::vector<Vec2> pixels;
  used.reserve(kFeaturePointCount);
  world.reserve(kFeaturePointCount);
  pixels.reserve(kFeaturePointCount);
  for (auto id : used) {
    world.push_back(model[index(id)]);
    pixels.push_back(image.at(id));
  }
  // Starts: P3P on well-spread triples of what is valid, plus the previous pose.
  PoseResult result;
  std::vector<RigidTransform> starts;
  auto add_triple = [&](FeaturePointId a, FeaturePointId b, FeaturePointId c) {
    if (!image.valid(a) || !image.valid(b) || !image.valid(c)) return;
    const auto s =
        solve_p3p_lambda_twist({model[index(a)], model[index(b)], model[index(c)]},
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
  // With the expression motion: every point (when asked), weighted by how expressions move
  // it, seen from the best start (a few degrees off at worst; the weights barely change with
  // that). Otherwise, or when the weighting cannot be formed: the plain fit.
  std::optional<RigidTransform> weighted;
  const std::size_t rigid_count = used.size();
  if (options.expression) {
    if (options.all_points) {
      for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
        const auto id = static_cast<FeaturePointId>(i);
        if (!image.valid(id) || std::find(used.begin(), used.end(), id) != used.end()) continue;
        used.push_back(id);
        world.push_back(model[i]);
        pixels.push_back(image.at(id));
      }
    }
    ExpressionWeighting weighting;
    if (weighting.build(cam, *best, world, used, *options.expression, options.pixel_sigma))
      weighted =
          refine_weighted(cam, *best, world, pixels, weighting, options.max_iterations, prior, options.previous_weight);
  }
  if (!weighted) {
    used.resize(rigid_count);
    world.resize(rigid_count);
    pixels.resize(rigid_count);
  }
  const RigidTransform refined =
      weighted ? *weighted
               : refine_lm(cam, *best, world, pixels, options.max_iterations, prior, options.previous_weight);
  result.pose.head_to_camera = refined;
  result.rms_reprojection_px = reprojection_rms(cam, refined, world, pixels);
  if (auto v = validate(result.pose); !v || !std::isfinite(result.rms_reprojection_px))
    return degenerate("the refinement diverged");
  return result;
}

}  // namespace mbasic::decoder
