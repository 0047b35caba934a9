// mbasic-bench synth: the synthesizer's mathematics against ground truth made by the
// forward model, and against OpenCV's PnP solvers on the same points in the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <tuple>

#include <glm/geometric.hpp>
#include <opencv2/calib3d.hpp>

#include "bench.hpp"
#include "cramer_rao.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/vertex_error.hpp"
#include "mbasic/decoder/muscles.hpp"
#include "mbasic/decoder/pose.hpp"

namespace mbasic::bench {
namespace {

using Clock = std::chrono::steady_clock;
using decoder::kRigidPoints;

struct Sample {
  HeadPose pose;
  SynthesisParams params;
  FeaturePointSet clean, noisy;
  FeaturePointSet clean_lips, noisy_lips;  // profile 1: the same, with the lip contour
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))];
}

struct Stats {
  std::vector<double> rot, trans, us;
  int failures = 0;
  nlohmann::json json() const {
    return {{"rot_err_deg_median", percentile(rot, 0.5)},
            {"rot_err_deg_p95", percentile(rot, 0.95)},
            {"trans_err_mm_median", percentile(trans, 0.5)},
            {"trans_err_mm_p95", percentile(trans, 0.95)},
            {"us_per_call", percentile(us, 0.5)},
            {"failures", failures}};
  }
  void add(const HeadPose& truth, const RigidTransform& est, double us_call) {
    rot.push_back(rad_to_deg(rotation_angle_between(est.rotation, truth.head_to_camera.rotation)));
    trans.push_back(glm::length(est.translation - truth.head_to_camera.translation));
    us.push_back(us_call);
  }
};

template <typename F>
double time_us(F&& f, int reps) {
  const auto t0 = Clock::now();
  for (int i = 0; i < reps; ++i) f();
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count() / reps;
}

RigidTransform from_cv(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat rm;
  cv::Rodrigues(rvec, rm);
  RigidTransform t;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) t.rotation[c][r] = rm.at<double>(r, c);
  t.translation = Vec3(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  return t;
}

}  // namespace

// Long: the bench's measurements one after the other over shared samples (pose solvers, P3P,
// inversion, deformation); each block is one table of docs/benchmarks.md.
Result<nlohmann::json> run_synth_bench(const Options& opt) {
  auto head = load_built_in_head("cgal");  // the figures of docs/benchmarks.md are on CGAL's head
  if (!head) return head.error();
  const FaceModel face(*head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const auto& model = face.neutral_feature_points();
  const int n = opt.quick ? 60 : 400;
  const int reps = opt.quick ? 3 : 20;

  std::mt19937 rng(opt.seed);
  std::uniform_real_distribution<double> yaw(-30, 30), pitch(-20, 20), roll(-15, 15), depth(400, 900), off(-0.08, 0.08);
  // Expressions as faces make them: each muscle active with probability 0.35, then at a
  // contraction uniform in [0, 1]; the jaw anywhere in [0, 0.8].
  std::uniform_real_distribution<double> contraction(0.0, 1.0), jaw(0.0, 0.8), coin(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::mt19937 lips_rng(opt.seed + 1);  // the contour's noise apart, so profile 0's samples stay as they were
  std::vector<Sample> samples;
  while (static_cast<int>(samples.size()) < n) {
    Sample s;
    const double z = depth(rng);
    s.pose = HeadPose::from_euler_deg(yaw(rng), pitch(rng), roll(rng), Vec3(off(rng) * z, off(rng) * z, z));
    for (std::size_t m = 0; m < kMuscleCount; ++m) s.params.value[m] = coin(rng) < 0.35 ? contraction(rng) : 0.0;
    s.params[Param::jaw] = jaw(rng);
    const auto pts = face.feature_points(s.params);
    bool inside = true;
    for (std::size_t i = 0; i < kFeaturePointCount; ++i) {
      const auto p = cam.project(s.pose.head_to_camera.apply(pts[i]));
      if (!p || !cam.in_image(*p)) {
        inside = false;
        break;
      }
      s.clean.set(static_cast<FeaturePointId>(i), *p);
      s.noisy.set(static_cast<FeaturePointId>(i), *p + Vec2(noise(rng), noise(rng)));
    }
    if (!inside) continue;
    s.clean_lips = s.clean;
    s.noisy_lips = s.noisy;
    const auto all = face.all_points(s.params);
    for (std::size_t i = kFeaturePointCount; i < kShapePointCount && inside; ++i) {
      const auto p = cam.project(s.pose.head_to_camera.apply(all[i]));
      if (!p || !cam.in_image(*p)) {
        inside = false;
        break;
      }
      s.clean_lips.set(static_cast<FeaturePointId>(i), *p);
      s.noisy_lips.set(static_cast<FeaturePointId>(i), *p + Vec2(noise(lips_rng), noise(lips_rng)));
    }
    if (inside) samples.push_back(s);
  }

  // ---- Pose, sigma 0.5 px ----
  // refined: Lambda Twist + LM on the rigid points, then the fit over every point weighted
  // by how expressions move each (RefineOptions::expression with all_points).
  // refined_rigid: the unweighted fit on the 8 rigid points alone (what SQPnP and EPnP get;
  // what the decoder's pipeline runs before its joint pose-and-expression solve).
  // OpenCV's SQPnP also runs on all 22 points of the neutral model: the same points.
  Stats refined, refined_rigid, paper, sqpnp, epnp, sqpnp_all;
  const auto motion = decoder::expression_motion(face);
  decoder::RefineOptions weighted;
  weighted.expression = &motion;
  weighted.all_points = true;
  const cv::Matx33d k(cam.fx(), 0, cam.cx(), 0, cam.fy(), cam.cy(), 0, 0, 1);
  std::vector<cv::Point3d> object, object_all;
  for (auto id : kRigidPoints) object.emplace_back(model[index(id)].x, model[index(id)].y, model[index(id)].z);
  for (std::size_t i = 0; i < kCorePointCount; ++i) object_all.emplace_back(model[i].x, model[i].y, model[i].z);
  for (const auto& s : samples) {
    auto run = [&](Stats& stats, auto&& solve) {
      decoder::PoseResult pr;
      bool ok = true;
      const double us = time_us(
          [&] {
            auto r = solve();
            ok = r.ok();
            if (ok) pr = *r;
          },
          reps);
      if (ok) stats.add(s.pose, pr.pose.head_to_camera, us);
      else ++stats.failures;
    };
    run(refined, [&] { return decoder::solve_pose_refined(cam, s.noisy, model, std::nullopt, weighted); });
    run(refined_rigid, [&] { return decoder::solve_pose_refined(cam, s.noisy, model); });
    run(paper, [&] { return decoder::solve_pose_paper(cam, s.noisy, model); });
    std::vector<cv::Point2d> image, image_all;
    for (auto id : kRigidPoints) image.emplace_back(s.noisy.at(id).x, s.noisy.at(id).y);
    for (std::size_t i = 0; i < kCorePointCount; ++i)
      image_all.emplace_back(s.noisy.position[i].x, s.noisy.position[i].y);
    for (auto [method, stats, all] :
         {std::tuple{cv::SOLVEPNP_SQPNP, &sqpnp, false}, std::tuple{cv::SOLVEPNP_EPNP, &epnp, false},
          std::tuple{cv::SOLVEPNP_SQPNP, &sqpnp_all, true}}) {
      cv::Mat rvec, tvec;
      bool cv_ok = false;
      const double us = time_us(
          [&] {
            cv_ok = cv::solvePnP(all ? object_all : object, all ? image_all : image, k, cv::noArray(), rvec, tvec,
                                 false, method);
          },
          reps);
      if (cv_ok) stats->add(s.pose, from_cv(rvec, tvec), us);
      else ++stats->failures;
    }
  }
  nlohmann::json out;
  out["samples"] = samples.size();
  out["seed"] = opt.seed;
  out["pose"] = {{"refined", refined.json()},  {"refined_rigid", refined_rigid.json()},
                 {"paper", paper.json()},      {"opencv_sqpnp", sqpnp.json()},
                 {"opencv_epnp", epnp.json()}, {"opencv_sqpnp_all_points", sqpnp_all.json()}};
  const double sq_rot = percentile(sqpnp.rot, 0.5), sq_us = percentile(sqpnp.us, 0.5);
  out["pose"]["refined_vs_sqpnp"] = {{"rot_err_ratio", percentile(refined.rot, 0.5) / sq_rot},
                                     {"time_ratio", percentile(refined.us, 0.5) / sq_us}};
  out["pose"]["refined_vs_sqpnp_all_points"] = {
      {"rot_err_ratio", percentile(refined.rot, 0.5) / percentile(sqpnp_all.rot, 0.5)},
      {"time_ratio", percentile(refined.us, 0.5) / percentile(sqpnp_all.us, 0.5)}};
  out["pose"]["paper_vs_sqpnp"] = {{"rot_err_ratio", percentile(paper.rot, 0.5) / sq_rot},
                                   {"time_ratio", percentile(paper.us, 0.5) / sq_us}};

  // ---- P3P alone: exact bearings of a face triple (outer eye corners, right nostril) ----
  // Our reference (Grunert's quartic) and fast path (Lambda Twist) against OpenCV's P3P
  // (Gao et al.) and AP3P (Ke and Roumeliotis) on the same triples: time per call, and how
  // often the true pose is among the solutions (1e-6 rad and 1e-3 mm).
  {
    const std::array<FeaturePointId, 3> triple = {FeaturePointId::eye_r_outer, FeaturePointId::eye_l_outer,
                                                  FeaturePointId::nostril_r};
    struct P3PStats {
      std::vector<double> us, best_err;  // best_err: the solution nearest the truth, rad + mm/1000
      int found = 0, solutions = 0;
      nlohmann::json json(std::size_t n) const {
        return {{"us_per_call", percentile(us, 0.5)},
                {"true_pose_found", double(found) / n},
                {"solutions_mean", double(solutions) / n},
                {"best_err_median", percentile(best_err, 0.5)},
                {"best_err_max", percentile(best_err, 1.0)}};
      }
    } grunert, lambda, cv_p3p, cv_ap3p;
    std::array<Vec3, 3> world;
    std::vector<cv::Point3d> cv_world;
    for (int i = 0; i < 3; ++i) {
      world[i] = model[index(triple[i])];
      cv_world.emplace_back(world[i].x, world[i].y, world[i].z);
    }
    auto count = [](P3PStats& st, const std::vector<RigidTransform>& sols, const HeadPose& truth, double us) {
      st.us.push_back(us);
      st.solutions += static_cast<int>(sols.size());
      double best = 1e9;
      bool found = false;
      for (const auto& t : sols) {
        const double rot = rotation_angle_between(t.rotation, truth.head_to_camera.rotation);
        const double mm = glm::length(t.translation - truth.head_to_camera.translation);
        best = std::min(best, rot + 1e-3 * mm);
        found |= rot < 1e-6 && mm < 1e-3;
      }
      st.found += found;
      st.best_err.push_back(best);
    };
    const int p3p_reps = reps * 20;
    for (const auto& s : samples) {
      std::array<Vec3, 3> bearings;
      std::vector<cv::Point2d> cv_image;
      for (int i = 0; i < 3; ++i) {
        const Vec3 pc = s.pose.head_to_camera.apply(world[i]);
        bearings[i] = glm::normalize(pc);
        const Vec2 px = *cam.project(pc);
        cv_image.emplace_back(px.x, px.y);
      }
      std::vector<RigidTransform> sols;
      double us = time_us([&] { sols = decoder::solve_p3p(world, bearings); }, p3p_reps);
      count(grunert, sols, s.pose, us);
      us = time_us([&] { sols = decoder::solve_p3p_lambda_twist(world, bearings); }, p3p_reps);
      count(lambda, sols, s.pose, us);
      for (auto [method, stats] : {std::pair{cv::SOLVEPNP_P3P, &cv_p3p}, std::pair{cv::SOLVEPNP_AP3P, &cv_ap3p}}) {
        std::vector<cv::Mat> rvecs, tvecs;
        us = time_us([&] { cv::solveP3P(cv_world, cv_image, k, cv::noArray(), rvecs, tvecs, method); }, p3p_reps);
        sols.clear();
        for (std::size_t i = 0; i < rvecs.size(); ++i) sols.push_back(from_cv(rvecs[i], tvecs[i]));
        count(*stats, sols, s.pose, us);
      }
    }
    const auto n_s = samples.size();
    out["p3p"] = {{"grunert", grunert.json(n_s)},
                  {"lambda_twist", lambda.json(n_s)},
                  {"opencv_p3p", cv_p3p.json(n_s)},
                  {"opencv_ap3p", cv_ap3p.json(n_s)},
                  {"lambda_twist_vs_grunert_time_ratio", percentile(lambda.us, 0.5) / percentile(grunert.us, 0.5)},
                  {"lambda_twist_vs_opencv_ap3p_time_ratio", percentile(lambda.us, 0.5) / percentile(cv_ap3p.us, 0.5)}};
  }

  // ---- Inversion ----
  // Besides the parameters' RMSE, the vertex error: the reconstructed face against the true
  // one over the moving skin, every vertex of every sample pooled (mm).
  const auto moving = moving_skin_vertices(face);
  auto rmse_of = [&](auto&& solve) {
    std::vector<double> errs, vertex_errs;
    int failures = 0;
    double us_total = 0;
    for (const auto& s : samples) {
      SynthesisParams est;
      bool ok = false;
      us_total += time_us([&] { ok = solve(s, est); }, 1);
      if (ok) {
        errs.push_back(rmse(est, s.params));
        append_vertex_errors(face, moving, est, s.params, vertex_errs);
      } else {
        ++failures;
      }
    }
    double mean_sq = 0;
    for (double e : errs) mean_sq += e * e;
    return nlohmann::json{{"rmse", errs.empty() ? 1.0 : std::sqrt(mean_sq / errs.size())},
                          {"rmse_median", percentile(errs, 0.5)},
                          {"vertex_error_mm_median", percentile(vertex_errs, 0.5)},
                          {"vertex_error_mm_p95", percentile(vertex_errs, 0.95)},
                          {"us_per_call", us_total / samples.size()},
                          {"failures", failures}};
  };
  Stats joint_pose, joint_pose_lips;
  auto joint = [&](const Sample& s, bool exact, SynthesisParams& est, bool lips = false) {
    HeadPose pose = s.pose;
    decoder::JointOptions jo;
    jo.refine_pose = !exact;  // exact: the true pose is given and kept
    const auto t0 = Clock::now();
    const FeaturePointSet& noisy = lips ? s.noisy_lips : s.noisy;
    if (!exact) {
      auto p = decoder::solve_pose_refined(cam, noisy, model, std::nullopt, weighted);
      if (!p) return false;
      pose = p->pose;
    }
    auto r = decoder::invert_joint(face, cam, pose, exact ? (lips ? s.clean_lips : s.clean) : noisy, {}, jo);
    if (!r) return false;
    if (!exact)
      (lips ? joint_pose_lips : joint_pose)
          .add(s.pose, r->pose.head_to_camera, std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    est = r->params;
    return true;
  };
  auto paper_inv = [&](const Sample& s, bool exact, SynthesisParams& est) {
    auto r = decoder::invert_paper(face, exact ? s.clean : s.noisy);
    if (!r) return false;
    est = *r;
    return true;
  };
  const auto j0 = rmse_of([&](const Sample& s, SynthesisParams& e) { return joint(s, true, e); });
  const auto j5 = rmse_of([&](const Sample& s, SynthesisParams& e) { return joint(s, false, e); });
  // The true pose kept, the noisy points: what the points carry at sigma 0.5 px, pose aside.
  auto true_pose = [&](const Sample& s, SynthesisParams& e, bool lips) {
    decoder::JointOptions jo;
    jo.refine_pose = false;
    auto r = decoder::invert_joint(face, cam, s.pose, lips ? s.noisy_lips : s.noisy, {}, jo);
    if (r) e = r->params;
    return r.ok();
  };
  const auto jt5 = rmse_of([&](const Sample& s, SynthesisParams& e) { return true_pose(s, e, false); });
  // Profile 1: the same samples with the lip contour's 16 places (their own noise).
  const auto j5_lips = rmse_of([&](const Sample& s, SynthesisParams& e) { return joint(s, false, e, true); });
  const auto jt5_lips = rmse_of([&](const Sample& s, SynthesisParams& e) { return true_pose(s, e, true); });
  // What the points can carry at all: the Cramer-Rao bound on the 20 parameters of an
  // unbiased estimator, from the Fisher information A'A / sigma^2 of the 46 image coordinates (the 22 points and the chin)
  // (A: their derivatives, by central differences of the forward model and the projection),
  // with the pose known (A over the 20 parameters) and unknown (20 + 6 pose unknowns: small
  // rotations about the camera axes and the translation). An estimator can only beat it with
  // knowledge from outside the points (bounds, priors): 65% of the parameters here are 0.
  // Per sample, sqrt(trace / 20) of the bound's parameter block.
  auto crb_rmse = [&](bool pose_known) {
    std::vector<double> per_sample;
    const double sigma = 0.5;
    std::array<std::vector<double>, kParamCount> per_param;
    for (const auto& s : samples) {
      const cv::Mat cov = cramer_rao_covariance(face, cam, s.params, s.pose, {}, pose_known, sigma);
      if (cov.empty()) continue;  // not identifiable here
      double trace = 0;
      for (int m = 0; m < static_cast<int>(kParamCount); ++m) {
        trace += cov.at<double>(m, m);
        per_param[static_cast<std::size_t>(m)].push_back(std::sqrt(cov.at<double>(m, m)));
      }
      per_sample.push_back(std::sqrt(trace / kParamCount));
    }
    nlohmann::json by_param;
    for (const auto& row : param_table())
      by_param[std::string(row.name)] = percentile(per_param[static_cast<std::size_t>(row.id)], 0.5);
    // The median: a few samples (a muscle's points hidden in a fold, two muscles pulling alike)
    // are nearly singular and would swamp a mean.
    return nlohmann::json{
        {"rmse_median", percentile(per_sample, 0.5)}, {"samples", per_sample.size()}, {"sd_median_by_param", by_param}};
  };
  const auto crb_known = crb_rmse(true), crb_unknown = crb_rmse(false);
  // The yardstick below which the prior, not the points, is doing the work: the neutral face
  // guessed for every sample.
  const auto neutral_guess = rmse_of([&](const Sample&, SynthesisParams& e) {
    e = SynthesisParams::neutral();
    return true;
  });
  const auto p0 = rmse_of([&](const Sample& s, SynthesisParams& e) { return paper_inv(s, true, e); });
  const auto p5 = rmse_of([&](const Sample& s, SynthesisParams& e) { return paper_inv(s, false, e); });
  out["pose"]["joint_with_expression"] = joint_pose.json();
  out["inversion"] = {{"joint",
                       {{"rmse_exact_sigma0", j0["rmse"]},
                        {"rmse_estimated_sigma05", j5["rmse"]},
                        {"rmse_true_pose_sigma05", jt5["rmse"]},
                        {"cramer_rao_rmse_sigma05", {{"pose_known", crb_known}, {"pose_unknown", crb_unknown}}},
                        {"rmse_neutral_guess", neutral_guess["rmse"]},
                        {"vertex_error_mm_median_estimated_sigma05", j5["vertex_error_mm_median"]},
                        {"vertex_error_mm_median_neutral_guess", neutral_guess["vertex_error_mm_median"]},
                        {"vertex_error_vs_neutral_guess", j5["vertex_error_mm_median"].get<double>() /
                                                              neutral_guess["vertex_error_mm_median"].get<double>()},
                        {"moving_skin_vertices", moving.size()},
                        {"exact_sigma0", j0},
                        {"estimated_sigma05", j5},
                        {"true_pose_sigma05", jt5}}},
                      {"joint_profile1",
                       {{"rmse_estimated_sigma05", j5_lips["rmse"]},
                        {"vertex_error_mm_median_estimated_sigma05", j5_lips["vertex_error_mm_median"]},
                        {"vertex_error_vs_profile0",
                         j5_lips["vertex_error_mm_median"].get<double>() / j5["vertex_error_mm_median"].get<double>()},
                        {"estimated_sigma05", j5_lips},
                        {"true_pose_sigma05", jt5_lips},
                        {"pose", joint_pose_lips.json()}}},
                      {"paper",
                       {{"rmse_exact_sigma0", p0["rmse"]},
                        {"rmse_estimated_sigma05", p5["rmse"]},
                        {"exact_sigma0", p0},
                        {"estimated_sigma05", p5}}}};

  // ---- Forward deformation of the whole head, all 20 parameters ----
  SynthesisParams all;
  for (auto& v : all.value) v = 0.5;
  std::vector<glm::vec3> buffer;
  face.deform(all, buffer);
  double best = 1e30;
  for (int rep = 0; rep < 5; ++rep)
    best = std::min(best, time_us([&] { face.deform(all, buffer); }, opt.quick ? 200 : 2000));
  out["deform_us"] = best;
  auto temporal = run_temporal_block(opt);
  if (!temporal) return temporal.error();
  out["temporal"] = *temporal;
  auto points = run_points_block(opt);
  if (!points) return points.error();
  out["points"] = *points;
  out["deform_influences"] = face.influence_count();
  return out;
}

}  // namespace mbasic::bench
