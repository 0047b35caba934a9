#include "mbasic/encoder/synthetic_camera.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "mbasic/common/data_dir.hpp"
#include "mbasic/common/json_file.hpp"
#include "mbasic/decoder/gl_context.hpp"
#include "mbasic/decoder/renderer.hpp"

namespace mbasic::encoder {
namespace {

double smooth(double t) { return t * t * (3 - 2 * t); }

Error script_error(const std::string& what) { return make_error(ErrorCode::parse_error, "script: " + what); }

}  // namespace

void Script::at(double t, SynthesisParams& params, HeadPose& pose, Gaze& gaze) const {
  const auto hold = [&](const ScriptKey& k) {
    params = k.params;
    pose = HeadPose::from_euler_deg(k.yaw, k.pitch, k.roll, k.translation);
    gaze = k.gaze;
  };
  if (keys.size() == 1 || t <= keys.front().t) return hold(keys.front());
  if (loop && duration() > 0) t = std::fmod(t, duration());
  std::size_t i = 0;
  while (i + 1 < keys.size() && keys[i + 1].t < t) ++i;
  if (i + 1 >= keys.size()) return hold(keys.back());
  const auto& a = keys[i];
  const auto& b = keys[i + 1];
  const double s = smooth(std::clamp((t - a.t) / std::max(1e-9, b.t - a.t), 0.0, 1.0));
  for (std::size_t k = 0; k < kParamCount; ++k)
    params.value[k] = a.params.value[k] + s * (b.params.value[k] - a.params.value[k]);
  pose = HeadPose::from_euler_deg(a.yaw + s * (b.yaw - a.yaw), a.pitch + s * (b.pitch - a.pitch),
                                  a.roll + s * (b.roll - a.roll), a.translation + s * (b.translation - a.translation));
  gaze = {a.gaze.yaw_deg + s * (b.gaze.yaw_deg - a.gaze.yaw_deg),
          a.gaze.pitch_deg + s * (b.gaze.pitch_deg - a.gaze.pitch_deg)};
}

Result<Script> parse_script(const nlohmann::json& j) {
  if (!j.is_object() || j.value("format", "") != "mbasic-script")
    return script_error("not an \"mbasic-script\" object");
  if (j.value("version", 0) != 1) return script_error("only version 1 is known");
  Script s;
  s.name = j.value("name", "unnamed");
  s.loop = j.value("loop", true);
  auto keys = j.find("keys");
  if (keys == j.end() || !keys->is_array() || keys->empty()) return script_error("needs a non-empty \"keys\" list");
  for (const auto& k : *keys) {
    ScriptKey key;
    if (!k.is_object() || !k.contains("t") || !k["t"].is_number()) return script_error("every key needs a time \"t\"");
    key.t = k["t"].get<double>();
    if (!std::isfinite(key.t) || key.t < 0 || key.t > 3600) return script_error("key time outside 0..3600 s");
    if (!s.keys.empty() && key.t <= s.keys.back().t) return script_error("key times must increase");
    if (auto p = k.find("params"); p != k.end()) {
      if (!p->is_object()) return script_error("\"params\" must be an object");
      for (auto it = p->begin(); it != p->end(); ++it) {
        auto id = param_from_name(it.key());
        if (!id) return script_error("unknown parameter \"" + it.key() + "\"");
        if (!it.value().is_number()) return script_error("parameter \"" + it.key() + "\" is not a number");
        key.params[*id] = it.value().get<double>();
      }
      if (auto v = validate(key.params); !v) return script_error(v.error().message);
    }
    if (auto p = k.find("pose"); p != k.end()) {
      if (!p->is_object()) return script_error("\"pose\" must be an object");
      for (auto it = p->begin(); it != p->end(); ++it) {
        if (!it.value().is_number()) return script_error("pose \"" + it.key() + "\" is not a number");
        const double v = it.value().get<double>();
        if (it.key() == "yaw") key.yaw = v;
        else if (it.key() == "pitch") key.pitch = v;
        else if (it.key() == "roll") key.roll = v;
        else if (it.key() == "x") key.translation.x = v;
        else if (it.key() == "y") key.translation.y = v;
        else if (it.key() == "z") key.translation.z = v;
        else return script_error("unknown pose key \"" + it.key() + "\"");
      }
      if (std::abs(key.yaw) > 90 || std::abs(key.pitch) > 90 || std::abs(key.roll) > 180 || !(key.translation.z >= 100))
        return script_error("pose outside yaw/pitch +-90, roll +-180, z >= 100 mm");
    }
    if (auto g = k.find("gaze"); g != k.end()) {
      if (!g->is_object()) return script_error("\"gaze\" must be an object");
      for (auto it = g->begin(); it != g->end(); ++it) {
        if (!it.value().is_number()) return script_error("gaze \"" + it.key() + "\" is not a number");
        const double v = it.value().get<double>();
        if (it.key() == "yaw") key.gaze.yaw_deg = v;
        else if (it.key() == "pitch") key.gaze.pitch_deg = v;
        else return script_error("unknown gaze key \"" + it.key() + "\"");
      }
      const Gaze c = clamped(key.gaze);
      if (c.yaw_deg != key.gaze.yaw_deg || c.pitch_deg != key.gaze.pitch_deg)
        return script_error("gaze outside a human eye's range (yaw +-" + std::to_string(int(kGazeMaxSideDeg)) +
                            ", pitch -" + std::to_string(int(kGazeMaxUpDeg)) + " up to +" +
                            std::to_string(int(kGazeMaxDownDeg)) + " down, degrees)");
    }
    s.keys.push_back(key);
  }
  return s;
}

Result<Script> load_script(const std::string& path) {
  auto j = read_json_file(path, "script");
  if (!j) return j.error();
  auto s = parse_script(*j);
  if (!s) return make_error(s.error().code, path + ": " + s.error().message);
  return s;
}

Result<Script> builtin_script(const std::string& name, std::uint32_t seed) {
  if (name == "talk" || name == "expressions" || name == "head-turn" || name == "blink" || name == "asymmetry" ||
      name == "gaze") {
    auto s = load_script((data_dir() / "scripts" / (name + ".json")).string());
    if (!s) return make_error(s.error().code, s.error().message + data_dir_hint());
    return s;
  }
  if (name != "mixed")
    return make_error(
        ErrorCode::not_found,
        "unknown script \"" + name + "\" (talk, expressions, head-turn, blink, asymmetry, gaze, mixed or a file)");
  // A seeded random walk: every half second, a few muscles, the jaw and the pose move on.
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Script s;
  s.name = "mixed";
  s.loop = false;
  double yaw = 0, pitch = 0;
  for (int i = 0; i <= 120; ++i) {
    ScriptKey k;
    k.t = 0.5 * i;
    for (int m = 0; m < 3; ++m) k.params.value[rng() % kMuscleCount] = 0.8 * u(rng);
    k.params[Param::jaw] = 0.6 * u(rng);
    yaw = std::clamp(yaw + 16 * (u(rng) - 0.5), -25.0, 25.0);
    pitch = std::clamp(pitch + 8 * (u(rng) - 0.5), -10.0, 10.0);
    k.yaw = yaw;
    k.pitch = pitch;
    k.translation = Vec3(30 * (u(rng) - 0.5), 20 * (u(rng) - 0.5), 560 + 80 * u(rng));
    s.keys.push_back(k);
  }
  return s;
}

// ---------------------------------------------------------------------------------------

struct SyntheticCamera::Impl {
  SyntheticCameraOptions options;
  std::unique_ptr<decoder::GlContext> gl;
  HeadModel head;
  std::unique_ptr<FaceModel> face;
  std::unique_ptr<decoder::HeadRenderer> renderer;
  Script script;
  cv::Mat clutter;
  cv::RNG noise_rng;  // per camera: the same seed gives the same frames
  std::uint64_t index = 0;
  std::vector<glm::vec3> positions;
};

SyntheticCamera::SyntheticCamera(PinholeCamera cam) : camera_(cam) {}
SyntheticCamera::~SyntheticCamera() = default;

Result<std::unique_ptr<SyntheticCamera>> SyntheticCamera::create(const SyntheticCameraOptions& o) {
  if (!(o.fps > 0 && o.fps <= 240))
    return make_error(ErrorCode::invalid_argument, "synthetic camera: fps must be in (0, 240]");
  if (!(o.noise_sigma >= 0 && o.noise_sigma <= 64))
    return make_error(ErrorCode::invalid_argument, "synthetic camera: noise sigma must be in [0, 64]");
  if (!(o.exposure_variation >= 0 && o.exposure_variation < 1))
    return make_error(ErrorCode::invalid_argument, "synthetic camera: exposure variation must be in [0, 1)");
  auto cam = PinholeCamera::create(o.focal_px, o.width, o.height);
  if (!cam) return make_error(cam.error().code, "synthetic camera: " + cam.error().message);
  auto script = o.script.find('/') != std::string::npos || o.script.find(".json") != std::string::npos
                    ? load_script(o.script)
                    : builtin_script(o.script, o.seed);
  if (!script) return script.error();
  std::unique_ptr<SyntheticCamera> sc(new SyntheticCamera(*cam));
  sc->impl_ = std::make_unique<Impl>();
  Impl& m = *sc->impl_;
  m.options = o;
  m.script = std::move(*script);
  m.noise_rng = cv::RNG(o.seed);
  auto gl = decoder::create_headless_context();
  if (!gl) return gl.error();
  m.gl = std::move(*gl);
  auto head = o.head.empty() ? load_default_head_model() : load_built_in_head(o.head);
  if (!head) return head.error();
  m.head = std::move(*head);
  m.face = std::make_unique<FaceModel>(m.head);
  auto renderer = decoder::HeadRenderer::create(m.head, *cam);
  if (!renderer) return renderer.error();
  m.renderer = std::move(*renderer);
  if (o.cluttered_background) {
    // A seeded scene behind the person: shelves, frames and lamps of many colours.
    m.clutter = cv::Mat(o.height, o.width, CV_8UC3, cv::Scalar(150, 160, 170));
    std::mt19937 bg(o.seed ^ 0x5eedu);
    std::uniform_int_distribution<int> x(0, o.width), y(0, o.height), c(30, 230), r(5, 60);
    for (int i = 0; i < 40; ++i) {
      const cv::Scalar colour(c(bg), c(bg), c(bg));
      if (i % 3) cv::rectangle(m.clutter, cv::Point(x(bg), y(bg)), cv::Point(x(bg), y(bg)), colour, cv::FILLED);
      else cv::circle(m.clutter, cv::Point(x(bg), y(bg)), r(bg), colour, cv::FILLED);
    }
  }
  return sc;
}

Result<SyntheticFrame> SyntheticCamera::next() {
  Impl& m = *impl_;
  SyntheticFrame f;
  f.index = m.index++;
  f.time_s = f.index / m.options.fps;
  m.script.at(f.time_s, f.truth.params, f.truth.pose, f.truth.gaze);
  m.face->deform(f.truth.params, m.positions);
  turn_eyes(m.head, f.truth.gaze, m.positions);
  decoder::RenderOptions ro;
  ro.background = m.options.cluttered_background ? glm::vec3(1.0f, 0.0f, 1.0f) : glm::vec3(0.55f, 0.6f, 0.65f);
  auto img = m.renderer->render(m.positions, f.truth.pose, ro);
  if (!img) return img.error();
  f.bgr = *img;
  if (m.options.cluttered_background) {
    // The key colour (magenta) never occurs on the lit head: replace it by the scene.
    cv::Mat mask;
    cv::inRange(f.bgr, cv::Scalar(255, 0, 255), cv::Scalar(255, 0, 255), mask);
    m.clutter.copyTo(f.bgr, mask);
  }
  if (m.options.exposure_variation > 0) {
    const double gain = 1.0 + m.options.exposure_variation * std::sin(2 * kPi * f.time_s / 4.0);
    f.bgr.convertTo(f.bgr, -1, gain, 0);
  }
  if (m.options.noise_sigma > 0) {
    cv::Mat noise(f.bgr.size(), CV_16SC3);
    m.noise_rng.fill(noise, cv::RNG::NORMAL, 0, m.options.noise_sigma);
    cv::Mat wide;
    f.bgr.convertTo(wide, CV_16SC3);
    wide += noise;
    wide.convertTo(f.bgr, CV_8UC3);
  }
  // The truth: each point where it projects, valid only where the skin there faces the camera.
  const auto& normals = m.renderer->last_normals();
  const auto points = m.head.feature_positions(m.positions);
  for (std::size_t i = 0; i < kShapePointCount; ++i) {
    const Vec3 pc = f.truth.pose.head_to_camera.apply(points[i]);
    const auto px = camera_.project(pc);
    if (!px || !camera_.in_image(*px)) continue;
    const auto& tri = m.head.triangles[m.head.feature_points[i].triangle];
    const glm::vec3 nf = glm::normalize(normals[tri[0]] + normals[tri[1]] + normals[tri[2]]);
    const Vec3 n = f.truth.pose.head_to_camera.rotation * Vec3(nf.x, nf.y, nf.z);
    if (glm::dot(n, glm::normalize(pc)) > 0.2) continue;  // turned away from the camera
    f.truth.points.set(static_cast<FeaturePointId>(i), *px, 1.0f);
  }
  // The irises where the eyes look, valid where the eye's front faces the camera.
  const auto irises = iris_centres(m.head, f.truth.gaze);
  const Mat3 turn = gaze_rotation(f.truth.gaze);
  for (int e = 0; e < 2; ++e) {
    const Vec3 pc = f.truth.pose.head_to_camera.apply(irises[e]);
    const auto px = camera_.project(pc);
    if (!px || !camera_.in_image(*px)) continue;
    const Vec3 n = f.truth.pose.head_to_camera.rotation * (turn * Vec3(0.0, 0.0, 1.0));
    if (glm::dot(n, glm::normalize(pc)) > -0.2) continue;
    f.truth.points.set(e == 0 ? FeaturePointId::iris_r : FeaturePointId::iris_l, *px, 1.0f);
  }
  return f;
}

}  // namespace mbasic::encoder
