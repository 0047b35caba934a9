// mbasic-bench synth, block "points": would more points pay? The Cramer-Rao bound on the 20
// parameters (as the synth block's cramer_rao_rmse_sigma05, sigma 0.5 px) for the 22 points
// and the chin, and for those with candidate sets of the default head's skin beside them: the lip contour,
// the lids' edges, the nasolabial folds, the cheeks, the jaw line, and all of them. Each
// candidate is the front-most skin vertex at a place on the neutral face, derived from the
// annotation's points (so the sets follow the head); a tracker would have to find those
// places (the learned tracker's 468 vertices cover each region).
#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "bench.hpp"
#include "cramer_rao.hpp"
#include "fidelity.hpp"
#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/geometry.hpp"

namespace mbasic::bench {
namespace {

constexpr double kSigmaPx = 0.5;
constexpr double kSnapRadiusMm = 4.0;  // a candidate takes the front-most skin vertex this near in x-y

struct Candidates {
  std::string name;
  std::vector<std::uint32_t> vertices;
};

// The front-most skin vertex near (x, y) on the neutral head.
std::uint32_t snap(const HeadModel& h, double x, double y) {
  std::uint32_t best = 0;
  double best_z = -1e30, nearest = 1e30;
  std::uint32_t nearest_v = 0;
  for (std::uint32_t v = 0; v < h.skin_vertices; ++v) {
    if (h.part[v] != MeshPart::skin) continue;
    const glm::vec3& p = h.positions[v];
    const double d = std::hypot(p.x - x, p.y - y);
    if (d < nearest) nearest = d, nearest_v = v;
    if (d <= kSnapRadiusMm && p.z > best_z) best_z = p.z, best = v;
  }
  return best_z > -1e30 ? best : nearest_v;
}

std::vector<Candidates> candidate_sets(const FaceModel& face) {
  const HeadModel& h = face.head();
  const auto& fp = face.neutral_feature_points();
  const auto at = [&](FeaturePointId id) { return fp[index(id)]; };
  std::vector<Candidates> sets;
  // The lip contour: 16 places around the lips' painted outline.
  Candidates lips{"lips_16", {}};
  for (const auto& r : h.annotation.regions) {
    if (r.region != SkinRegion::lip || r.polyline.size() < 3) continue;
    double perimeter = 0;
    for (std::size_t i = 0; i < r.polyline.size(); ++i)
      perimeter += glm::length(Vec2(r.polyline[(i + 1) % r.polyline.size()]) - Vec2(r.polyline[i]));
    for (int k = 0; k < 16; ++k) {
      double want = perimeter * k / 16, walked = 0;
      for (std::size_t i = 0; i < r.polyline.size(); ++i) {
        const Vec2 a(r.polyline[i]), b(r.polyline[(i + 1) % r.polyline.size()]);
        const double len = glm::length(b - a);
        if (walked + len >= want) {
          const Vec2 q = a + (b - a) * ((want - walked) / std::max(len, 1e-9));
          lips.vertices.push_back(snap(h, q.x, q.y));
          break;
        }
        walked += len;
      }
    }
  }
  sets.push_back(lips);
  // The lids' edges: two more places on each lid, either side of the lid point.
  Candidates lids{"lids_8", {}};
  for (const auto& [outer, inner, upper, lower] :
       {std::array{FeaturePointId::eye_r_outer, FeaturePointId::eye_r_inner, FeaturePointId::lid_r_upper,
                   FeaturePointId::lid_r_lower},
        std::array{FeaturePointId::eye_l_outer, FeaturePointId::eye_l_inner, FeaturePointId::lid_l_upper,
                   FeaturePointId::lid_l_lower}}) {
    const double w = at(outer).x - at(inner).x;
    for (const double t : {-0.25, 0.25})
      for (const auto lid : {upper, lower}) lids.vertices.push_back(snap(h, at(lid).x + t * w, at(lid).y));
  }
  sets.push_back(lids);
  // The nasolabial folds: from beside the nostril to beside the mouth corner, 6 mm outward.
  Candidates folds{"folds_6", {}};
  for (const auto& [nostril, corner] : {std::pair{FeaturePointId::nostril_r, FeaturePointId::mouth_r},
                                        std::pair{FeaturePointId::nostril_l, FeaturePointId::mouth_l}}) {
    const double out = at(nostril).x < 0 ? -1.0 : 1.0;
    for (const double t : {0.25, 0.5, 0.75}) {
      const Vec3 q = at(nostril) + (at(corner) - at(nostril)) * t;
      folds.vertices.push_back(snap(h, q.x + out * (8.0 + 4.0 * t), q.y));
    }
  }
  sets.push_back(folds);
  // The cheeks: under the eye, beside the nose, beside the mouth.
  Candidates cheeks{"cheeks_6", {}};
  for (const auto& [eye, corner] : {std::pair{FeaturePointId::eye_r_outer, FeaturePointId::mouth_r},
                                    std::pair{FeaturePointId::eye_l_outer, FeaturePointId::mouth_l}}) {
    cheeks.vertices.push_back(snap(h, 0.8 * at(eye).x, at(eye).y - 20.0));
    cheeks.vertices.push_back(snap(h, 0.85 * at(eye).x, at(FeaturePointId::nostril_r).y - 5.0));
    cheeks.vertices.push_back(snap(h, 1.6 * at(corner).x, at(corner).y));
  }
  sets.push_back(cheeks);
  // The jaw line: beside the chin and along the jaw.
  Candidates jaw{"jaw_4", {}};
  const Vec3 chin = h.annotation.feature_points[index(FeaturePointId::chin)];
  for (const double x : {-40.0, -20.0, 20.0, 40.0})
    jaw.vertices.push_back(snap(h, chin.x + x, chin.y + (std::abs(x) > 30 ? 25.0 : 8.0)));
  sets.push_back(jaw);
  // Profile 1's lip contour as the head places it (each place's heaviest triangle corner).
  Candidates profile1{"profile_1_lip_contour_16", {}};
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const SurfacePoint& sp = h.feature_points[index(lip_contour_id(k))];
    const auto heaviest =
        static_cast<std::size_t>(std::max_element(sp.weights.begin(), sp.weights.end()) - sp.weights.begin());
    profile1.vertices.push_back(h.triangles[sp.triangle][heaviest]);
  }
  Candidates all{"all_40", {}};
  for (const auto& s : sets) all.vertices.insert(all.vertices.end(), s.vertices.begin(), s.vertices.end());
  sets.push_back(all);
  sets.push_back(profile1);
  return sets;
}

struct Sample {
  SynthesisParams params;
  HeadPose pose;
};

}  // namespace

cv::Mat cramer_rao_covariance(const FaceModel& face, const PinholeCamera& cam, const SynthesisParams& params,
                              const HeadPose& pose, const std::vector<std::uint32_t>& extra, bool pose_known,
                              double sigma_px) {
  const int unknowns = static_cast<int>(kParamCount) + (pose_known ? 0 : 6);
  const int rows = 2 * static_cast<int>(kFeaturePointCount + extra.size());
  std::vector<glm::vec3> deformed;
  const auto project_all = [&](const SynthesisParams& p, const RigidTransform& t, std::vector<double>& coords) {
    coords.clear();
    const auto pts = face.feature_points(p);
    if (!extra.empty()) face.deform(p, deformed);
    const auto put = [&](const Vec3& x) {
      const auto px = cam.project(t.apply(x));
      coords.push_back(px ? px->x : 0.0);
      coords.push_back(px ? px->y : 0.0);
    };
    for (std::size_t i = 0; i < kFeaturePointCount; ++i) put(pts[i]);
    for (auto v : extra) put(Vec3(deformed[v].x, deformed[v].y, deformed[v].z));
  };
  cv::Mat a(rows, unknowns, CV_64F);
  std::vector<double> plus, minus;
  for (int u = 0; u < unknowns; ++u) {
    const double h = u < static_cast<int>(kParamCount) ? 1e-4 : 1e-5;
    for (const double sign : {1.0, -1.0}) {
      SynthesisParams p = params;
      RigidTransform t = pose.head_to_camera;
      if (u < static_cast<int>(kParamCount)) {
        p.value[static_cast<std::size_t>(u)] += sign * h;
      } else if (u < static_cast<int>(kParamCount) + 3) {
        Vec3 r(0.0);
        r[u - static_cast<int>(kParamCount)] = sign * h;
        t.rotation = rotation_from_vector(r) * t.rotation;
      } else {
        t.translation[u - static_cast<int>(kParamCount) - 3] += sign * h * 1e3;  // mm
      }
      project_all(p, t, sign > 0 ? plus : minus);
    }
    const double step = u < static_cast<int>(kParamCount) + 3 ? 2 * h : 2 * h * 1e3;
    for (int row = 0; row < rows; ++row)
      a.at<double>(row, u) = (plus[static_cast<std::size_t>(row)] - minus[static_cast<std::size_t>(row)]) / step;
  }
  cv::Mat fisher = a.t() * a / (sigma_px * sigma_px), cov;
  if (cv::invert(fisher, cov, cv::DECOMP_CHOLESKY) == 0) return cv::Mat();
  return cov;
}

namespace {

// sqrt(trace / 20) of the bound's parameter block at one sample, or NaN where the points do not
// identify the unknowns.
double bound_rmse(const FaceModel& face, const PinholeCamera& cam, const Sample& s,
                  const std::vector<std::uint32_t>& extra, bool pose_known) {
  const cv::Mat cov = cramer_rao_covariance(face, cam, s.params, s.pose, extra, pose_known, kSigmaPx);
  if (cov.empty()) return std::nan("");
  double trace = 0;
  for (int m = 0; m < static_cast<int>(kParamCount); ++m) trace += cov.at<double>(m, m);
  return std::sqrt(trace / kParamCount);
}

// The median over the samples where the bound exists.
double median_of(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  return testing::quantile(std::move(v), 0.5);
}

}  // namespace

Result<nlohmann::json> run_points_block(const Options& opt) {
  auto head = load_default_head_model();
  if (!head) return head.error();
  const FaceModel face(*head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  // Samples as the synth block's: random poses and expressions (each muscle active with
  // probability 0.35); fewer, since every derivative deforms the whole head.
  std::mt19937 rng(opt.seed);
  std::uniform_real_distribution<double> yaw(-30, 30), pitch(-20, 20), roll(-15, 15), depth(400, 900),
      contraction(0.0, 1.0), jaw(0.0, 0.8), coin(0.0, 1.0);
  std::vector<Sample> samples(opt.quick ? 8 : 60);
  for (auto& s : samples) {
    const double z = depth(rng);
    s.pose = HeadPose::from_euler_deg(yaw(rng), pitch(rng), roll(rng), Vec3(0, 0, z));
    for (std::size_t m = 0; m < kMuscleCount; ++m) s.params.value[m] = coin(rng) < 0.35 ? contraction(rng) : 0.0;
    s.params[Param::jaw] = jaw(rng);
  }
  nlohmann::json out;
  out["head"] = kDefaultHead;
  out["samples"] = samples.size();
  std::vector<Candidates> sets = candidate_sets(face);
  sets.insert(sets.begin(), Candidates{"points_23", {}});
  for (const auto& c : sets) {
    std::vector<double> known, unknown;
    for (const auto& s : samples) {
      known.push_back(bound_rmse(face, cam, s, c.vertices, true));
      unknown.push_back(bound_rmse(face, cam, s, c.vertices, false));
    }
    out["profiles"][c.name] = {{"points", kFeaturePointCount + c.vertices.size()},
                               {"cramer_rao_rmse_median_pose_known", median_of(known)},
                               {"cramer_rao_rmse_median_pose_unknown", median_of(unknown)}};
  }
  return out;
}

}  // namespace mbasic::bench
