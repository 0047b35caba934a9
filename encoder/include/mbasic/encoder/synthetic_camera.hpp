#pragma once
// The synthetic camera: the decoder's renderer dressed as a camera, the encoder's source
// when there is no camera and the ground truth of every end-to-end test. It renders the
// default head (or any head) as a camera would see a person, following a script of
// parameters and poses, and returns with every frame the truth: the 20 parameters, the
// pose, and the 23 points' exact image positions and visibility.

#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"
#include "mbasic/common/gaze.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::encoder {

// A script: keys of parameters and pose at times; between keys everything moves smoothly
// (smoothstep). Files: encoder/data/scripts/*.json ("format": "mbasic-script").
struct ScriptKey {
  double t = 0;  // seconds
  SynthesisParams params;
  double yaw = 0, pitch = 0, roll = 0;  // degrees, as HeadPose::from_euler_deg
  Vec3 translation{0, 0, 600};          // mm
  Gaze gaze;                            // the eyes in the head, inside a human eye's range
};
struct Script {
  std::string name;
  bool loop = true;
  std::vector<ScriptKey> keys;  // increasing t
  double duration() const { return keys.empty() ? 0 : keys.back().t; }
  // The parameters, pose and gaze at time t (seconds).
  void at(double t, SynthesisParams& params, HeadPose& pose, Gaze& gaze) const;
};
Result<Script> parse_script(const nlohmann::json& j);
Result<Script> load_script(const std::string& path);
// talk, expressions, head-turn (files shipped in the tree), or mixed (a seeded random walk).
Result<Script> builtin_script(const std::string& name, std::uint32_t seed);

struct SyntheticCameraOptions {
  int width = 640, height = 480;
  double fps = 30;
  double focal_px = 800;
  std::string script = "talk";  // a built-in name or a path to a script file
  std::string head;             // a built-in head (common/head_model.hpp); empty: the default
  std::uint32_t seed = 1;
  bool cluttered_background = false;
  double noise_sigma = 0;         // Gaussian sensor noise, in 8-bit levels
  double exposure_variation = 0;  // the gain swings by +- this fraction (period 4 s)
};

struct GroundTruth {
  SynthesisParams params;
  HeadPose pose;
  Gaze gaze;
  FeaturePointSet points;  // exact image positions (the irises too); invalid where not visible
};

struct SyntheticFrame {
  cv::Mat bgr;
  std::uint64_t index = 0;
  double time_s = 0;
  GroundTruth truth;
};

class SyntheticCamera {
 public:
  static Result<std::unique_ptr<SyntheticCamera>> create(const SyntheticCameraOptions& options);
  ~SyntheticCamera();
  SyntheticCamera(const SyntheticCamera&) = delete;
  SyntheticCamera& operator=(const SyntheticCamera&) = delete;

  Result<SyntheticFrame> next();
  const PinholeCamera& camera() const noexcept { return camera_; }

 private:
  struct Impl;
  explicit SyntheticCamera(PinholeCamera cam);
  PinholeCamera camera_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mbasic::encoder
