// mbasic-bench synth, block "temporal": the reconstruction's state across frames, on the
// synthetic camera's scripts without rendering: each frame's true points (the script's
// parameters and pose through the default head's forward model, projected) with Gaussian
// noise go through ReconstructionPipeline as the decoder runs it (calibrated on the first,
// neutral frame; timed at 30 fps). Variants of TemporalOptions side by side; scripts talk,
// expressions and blink are the ones the defaults were chosen on, asymmetry is held out.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "bench.hpp"
#include "fidelity.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/vertex_error.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"

namespace mbasic::bench {
namespace {

constexpr double kFps = 30.0;
constexpr int kMaxLagFrames = 5;

// The lag (frames the estimate trails the truth) at which they agree best (least squares).
int lag_of(const std::vector<double>& truth, const std::vector<double>& estimate) {
  int best = 0;
  double best_err = 1e300;
  for (int lag = -kMaxLagFrames; lag <= kMaxLagFrames; ++lag) {
    double err = 0;
    int n = 0;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      const long j = static_cast<long>(i) + lag;
      if (j < 0 || j >= static_cast<long>(estimate.size())) continue;
      err += (truth[i] - estimate[static_cast<std::size_t>(j)]) * (truth[i] - estimate[static_cast<std::size_t>(j)]);
      ++n;
    }
    if (n > 0 && err / n < best_err) best_err = err / n, best = lag;
  }
  return best;
}

// A variant of the decoder's state options: its defaults but the ones named.
decoder::TemporalOptions variant(double rest_l1, double prior_weight = 0.05, double velocity_keep = 0.0) {
  decoder::TemporalOptions t;
  t.rest_l1 = rest_l1;
  t.prior_weight = prior_weight;
  t.velocity_keep = velocity_keep;
  return t;
}
decoder::TemporalOptions with_neutral(decoder::TemporalOptions t, double percentile) {
  t.neutral.percentile = percentile;
  return t;
}
decoder::TemporalOptions with_pose_prior(decoder::TemporalOptions t, double pose_prior) {
  t.pose_prior = pose_prior;
  return t;
}

}  // namespace

Result<nlohmann::json> run_temporal_block(const Options& opt) {
  auto head = load_default_head_model();
  if (!head) return head.error();
  const FaceModel face(*head);
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  const auto moving = moving_skin_vertices(face);
  const int frames = opt.quick ? 60 : 300;
  struct Variant {
    const char* name;
    decoder::TemporalOptions options;
  };
  const Variant variants[] = {
      // The previous solution as start and a weak pull, no rest prior: each frame nearly alone.
      {"per_frame", variant(0.0)},
      {"rest_0.1", variant(0.1)},
      {"rest_0.3", variant(0.3)},
      {"rest_0.6", variant(0.6)},
      {"rest_1.0", variant(1.0)},
      {"rest_2.0", variant(2.0)},
      {"rest_4.0", variant(4.0)},
      {"rest_8.0", variant(8.0)},
      {"rest_16.0", variant(16.0)},
      {"prior_0.5", variant(0.0, 0.5)},
      {"prior_0.5_rest_0.3", variant(0.3, 0.5)},
      {"prior_0.5_rest_0.3_velocity", variant(0.3, 0.5, 0.7)},
      // The default with the neutral from the frames so far (decoder/neutral.hpp).
      {"rest_4.0_neutral_0.15", with_neutral(variant(4.0), 0.15)},
      // The joint fit's pose free, and held near the rigid points' pose (JointOptions::pose_prior).
      {"rest_4.0_pose_free", with_pose_prior(variant(4.0), 0.0)},
      {"rest_4.0_pose_prior_16", with_pose_prior(variant(4.0), 16.0)},
  };
  nlohmann::json out;
  for (const double sigma : {0.5, 1.5}) {
    const std::string noise_key = "sigma_" + std::string(sigma < 1 ? "0.5" : "1.5");
    for (const char* script_name : {"talk", "expressions", "blink", "asymmetry"}) {
      auto script = encoder::builtin_script(script_name, opt.seed);
      if (!script) return script.error();
      // The script's frames, their truth and noisy points (the same noise for every variant).
      std::mt19937 rng(opt.seed);
      std::normal_distribution<double> noise(0.0, sigma);
      std::vector<SynthesisParams> truth;
      std::vector<FeaturePointSet> seen;
      for (int i = 0; i < frames; ++i) {
        SynthesisParams p;
        HeadPose pose;
        Gaze gaze;
        script->at(i / kFps, p, pose, gaze);
        FeaturePointSet s;
        const auto pts = face.feature_points(p);
        for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
          const auto px = cam.project(pose.head_to_camera.apply(pts[k]));
          if (px) s.set(static_cast<FeaturePointId>(k), *px + Vec2(noise(rng), noise(rng)));
        }
        truth.push_back(p);
        seen.push_back(s);
      }
      for (const auto& v : variants) {
        decoder::ReconstructionPipeline pipeline(face, cam, v.options);
        if (auto c = pipeline.calibrate(seen.front()); !c) return c.error();
        double sq = 0, lid_sq = 0;
        int n = 0;
        std::vector<double> vertex_errs, jaw_truth, jaw_est, lid_truth, lid_est;
        for (int i = 0; i < frames; ++i) {
          auto r = pipeline.update(seen[static_cast<std::size_t>(i)], i / kFps);
          if (!r) continue;
          const SynthesisParams& t = truth[static_cast<std::size_t>(i)];
          for (std::size_t m = 0; m < kPaperParamCount; ++m)
            sq += (r->params.value[m] - t.value[m]) * (r->params.value[m] - t.value[m]);
          n += static_cast<int>(kPaperParamCount);
          lid_sq += lid_rmse(r->params, t) * lid_rmse(r->params, t);
          append_vertex_errors(face, moving, r->params, t, vertex_errs);
          jaw_truth.push_back(t[Param::jaw]), jaw_est.push_back(r->params[Param::jaw]);
          lid_truth.push_back(t[Param::lid_r]), lid_est.push_back(r->params[Param::lid_r]);
        }
        out[noise_key][script_name][v.name] = {
            {"param_rmse", n ? std::sqrt(sq / n) : std::nan("")},
            {"lid_param_rmse", n ? std::sqrt(lid_sq * kPaperParamCount / n) : std::nan("")},
            {"vertex_error_mm_median", testing::quantile(vertex_errs, 0.5)},
            {"vertex_error_mm_p95", testing::quantile(vertex_errs, 0.95)},
            {"jaw_lag_frames", lag_of(jaw_truth, jaw_est)},
            {"lid_lag_frames", lag_of(lid_truth, lid_est)},
            // A blink that closes on the display too: the lid's and jaw's peaks.
            {"lid_peak",
             {{"truth", *std::max_element(lid_truth.begin(), lid_truth.end())},
              {"estimate", *std::max_element(lid_est.begin(), lid_est.end())}}},
            {"jaw_peak",
             {{"truth", *std::max_element(jaw_truth.begin(), jaw_truth.end())},
              {"estimate", *std::max_element(jaw_est.begin(), jaw_est.end())}}}};
      }
    }
  }
  out["head"] = kDefaultHead;
  out["frames"] = frames;
  return out;
}

}  // namespace mbasic::bench
