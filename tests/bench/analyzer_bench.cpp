// mbasic-bench analyzer: the feature point extractors against the synthetic camera's truth,
// on real photographs against dlib's landmarks (NME), and their speed on one core next to
// OpenCV's Haar face detector and the dlib backend, on the same frames.
//
// One file for the suite: its blocks (synthetic, real photographs, speed) share the frames and
// the extractors they are measured on, so that each figure has its peer in the same run.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "bench.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/mesh.hpp"
#include "mbasic/encoder/one_euro.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"
#include "real_faces.hpp"

namespace mbasic::bench {
namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;
using encoder::DlibExtractor;
using encoder::FeatureExtractor;
using encoder::PfpeExtractor;
using encoder::PfpeSettings;

// Where the real photographs come from: dlib's example faces (Debian's libdlib19.1 docs;
// PASCAL VOC images and one press photo, shipped by dlib for its face examples).
constexpr const char* kRealPhotoDir = "/usr/share/doc/libdlib19.1/examples/faces";
// A second set, nearer the use case (one person facing a camera, the face large and sharp):
// the colour photographs of a single real face that Debian ships in OpenCV's documentation
// (opencv-doc) and matplotlib's sample data (python-matplotlib-data). Some are figures of
// several panels: only the faces whose centre lies in [x_from, x_to) of the width count
// (the other panels are the same face filtered, annotated or processed).
struct PortraitPhoto {
  const char* path;
  double x_from, x_to;
};
constexpr const char* kOpenCvDocHtml = "/usr/share/doc/opencv-doc/opencv4/html/";
constexpr std::array<PortraitPhoto, 7> kPortraits{{
    {"05.jpg", 0.0, 1.0 / 3},       // a film still (source panel of a figure)
    {"12.jpg", 0.0, 1.0 / 3},       // a film still looking down (source panel)
    {"227943776_1.jpg", 0.0, 1.0},  // a smiling man, turned
    {"230501201_1.jpg", 0.0, 1.0},  // a man with a goatee, frontal
    {"example.jpg", 0.0, 1.0 / 3},  // a webcam frame, glasses (first panel)
    {"/usr/share/doc/opencv-doc/examples/data/messi5.jpg", 0.0, 1.0},
    {"/usr/share/matplotlib/mpl-data/sample_data/grace_hopper.jpg", 0.0, 1.0},  // glasses
}};

constexpr const char* kHaarCascade = "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml";

struct GroupErrors {
  std::array<double, 6> sum{};
  std::array<int, 6> count{};
  std::array<double, kFeaturePointCount> point_sum{};
  std::array<int, kFeaturePointCount> point_count{};
  void add(FeaturePointId id, double err) {
    const auto g = static_cast<std::size_t>(info(id).group);
    sum[g] += err;
    ++count[g];
    point_sum[index(id)] += err;
    ++point_count[index(id)];
  }
  nlohmann::json groups_json() const {
    nlohmann::json j;
    for (std::size_t g = 0; g < 6; ++g)
      j[std::string(to_string(static_cast<PointGroup>(g)))] =
          count[g] ? nlohmann::json(sum[g] / count[g]) : nlohmann::json(nullptr);
    return j;
  }
  nlohmann::json points_json() const {
    nlohmann::json j;
    for (const auto& row : feature_point_table())
      if (point_count[index(row.id)]) j[std::string(row.name)] = point_sum[index(row.id)] / point_count[index(row.id)];
    return j;
  }
  double mean() const {
    double s = 0;
    int n = 0;
    for (std::size_t g = 0; g < 6; ++g) s += sum[g], n += count[g];
    return n ? s / n : 0;
  }
};

struct SyntheticSequence {
  std::string script;
  std::vector<cv::Mat> frames;
  std::vector<FeaturePointSet> truth;
};

Result<SyntheticSequence> render_sequence(const std::string& script, int frames, std::uint32_t seed, double exposure,
                                          cv::Size size = {640, 480}, const std::string& head = "cgal") {
  encoder::SyntheticCameraOptions so;
  so.head = head;  // CGAL's: the subject pfpe was tuned on; synthetic_makehuman films the default head
  // The same scene at every size: the focal length grows with the width.
  so.width = size.width;
  so.height = size.height;
  so.focal_px *= size.width / 640.0;
  so.script = script;
  so.seed = seed;
  so.cluttered_background = true;
  so.noise_sigma = 3;
  so.exposure_variation = exposure;
  auto cam = encoder::SyntheticCamera::create(so);
  if (!cam) return cam.error();
  SyntheticSequence s;
  s.script = script;
  for (int i = 0; i < frames; ++i) {
    auto f = (*cam)->next();
    if (!f) return f.error();
    s.frames.push_back(f->bgr);
    s.truth.push_back(f->truth.points);
  }
  return s;
}

// A script of the bench's own, written to a temporary file for the camera.
Result<SyntheticSequence> render_script_text(const std::string& name, const std::string& keys, int frames,
                                             std::uint32_t seed) {
  const fs::path script =
      fs::temp_directory_path() / ("mbasic-bench-" + name + "-" + std::to_string(::getpid()) + ".json");
  {
    std::ofstream f(script);
    f << R"({"format": "mbasic-script", "version": 1, "name": ")" << name << R"(", "loop": true, "keys": [)" << keys
      << "]}";
  }
  auto seq = render_sequence(script.string(), frames, seed, 0.0);
  fs::remove(script);
  return seq;
}

// Frames with no face in them: the cluttered background with the head out of view, a
// face-coloured wall, and seeded random clutter.
Result<std::vector<cv::Mat>> faceless_frames(int n, std::uint32_t seed) {
  std::vector<cv::Mat> out;
  const fs::path script = fs::temp_directory_path() / ("mbasic-bench-away-" + std::to_string(::getpid()) + ".json");
  {
    std::ofstream f(script);
    f << R"({"format": "mbasic-script", "version": 1, "name": "away", "keys": [)"
      << R"({"t": 0, "pose": {"yaw": 0, "x": 1500, "z": 600}}, {"t": 10, "pose": {"yaw": 30, "x": -1500, "z": 600}}]})";
  }
  auto seq = render_sequence(script.string(), n / 3, seed, 0.0);
  fs::remove(script);
  if (!seq) return seq.error();
  out = seq->frames;
  std::mt19937 rng(seed);
  cv::RNG cvrng(seed);
  for (int i = 0; i < n / 3; ++i) {
    cv::Mat wall(480, 640, CV_8UC3, cv::Scalar(120 + i % 40, 150 + i % 30, 200));  // BGR: a skin tone
    cv::Mat noise(480, 640, CV_8UC3);
    cvrng.fill(noise, cv::RNG::NORMAL, 0, 3);
    wall += noise;
    out.push_back(wall);
  }
  for (int i = 0; i < n - 2 * (n / 3); ++i) {
    cv::Mat img(480, 640, CV_8UC3, cv::Scalar(170, 180, 190));
    for (int k = 0; k < 25; ++k) {
      const cv::Scalar c(rng() % 256, rng() % 256, rng() % 256);
      const cv::Point a(static_cast<int>(rng() % 640), static_cast<int>(rng() % 480));
      if (k % 2) cv::circle(img, a, static_cast<int>(10 + rng() % 80), c, cv::FILLED);
      else
        cv::rectangle(img, a, a + cv::Point(static_cast<int>(20 + rng() % 200), static_cast<int>(20 + rng() % 200)), c,
                      cv::FILLED);
    }
    out.push_back(img);
  }
  return out;
}

// One extractor over the sequences, as a stream (tracking where it tracks).
struct SyntheticScore {
  GroupErrors err;
  GroupErrors calibrated;  // after the per-point offset of the first frames (kCalibrationFrames)
  int frames = 0, answered = 0, tracked = 0, from_fallback = 0, false_faces = 0, faceless = 0;
  double max_err = 0;
};

// The speaker's neutral calibration removes a constant per-point habit (an extractor's point
// a few pixels off the head model's definition of it): the calibrated error takes each point's
// mean signed error over a sequence's first kCalibrationFrames answered frames off the rest.
constexpr int kCalibrationFrames = 5;

void score_sequences(FeatureExtractor& ex, const std::vector<SyntheticSequence>& seqs,
                     const std::vector<cv::Mat>& faceless, SyntheticScore& s) {
  for (const auto& seq : seqs) {
    ex.reset();
    std::array<Vec2, kFeaturePointCount> offset_sum{};
    std::array<int, kFeaturePointCount> offset_n{};
    int answered_here = 0;
    for (std::size_t i = 0; i < seq.frames.size(); ++i) {
      ++s.frames;
      auto a = ex.analyze(seq.frames[i]);
      if (!a) continue;
      ++s.answered;
      ++answered_here;
      s.tracked += a->tracked ? 1 : 0;
      s.from_fallback += a->from_fallback ? 1 : 0;
      for (const auto& row : feature_point_table()) {
        if (!a->points.valid(row.id) || !seq.truth[i].valid(row.id)) continue;
        const Vec2 d = a->points.at(row.id) - seq.truth[i].at(row.id);
        const double e = glm::length(d);
        s.err.add(row.id, e);
        s.max_err = std::max(s.max_err, e);
        const auto k = index(row.id);
        if (answered_here <= kCalibrationFrames) offset_sum[k] += d, ++offset_n[k];
        else if (offset_n[k])
          s.calibrated.add(row.id, glm::length(d - offset_sum[k] / static_cast<double>(offset_n[k])));
      }
    }
  }
  ex.reset();
  for (const auto& f : faceless) {
    ++s.faceless;
    if (ex.analyze(f)) ++s.false_faces;
  }
}

nlohmann::json synthetic_json(const SyntheticScore& s) {
  return {{"frames", s.frames},
          {"answered", s.answered},
          {"tracked", s.tracked},
          {"answered_by_fallback", s.from_fallback},
          {"mean_err_px", s.err.mean()},
          {"calibrated_mean_err_px", s.calibrated.mean()},
          {"max_err_px", s.max_err},
          {"mean_err_px_by_group", s.err.groups_json()},
          {"mean_err_px_by_point", s.err.points_json()},
          {"faceless_frames", s.faceless},
          {"false_faces", s.false_faces}};
}

using test::RealFace;

// Every face dlib finds in the real photographs (real_faces.hpp).
Result<std::vector<RealFace>> real_faces(DlibExtractor& dlib_ex) {
  std::error_code ec;
  if (!fs::is_directory(kRealPhotoDir, ec))
    return make_error(ErrorCode::not_found,
                      std::string("real photographs: ") + kRealPhotoDir + " not found (package libdlib19.1)");
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(kRealPhotoDir, ec))
    if (e.path().extension() == ".jpg") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  std::vector<RealFace> out;
  for (const auto& file : files) {
    auto faces = test::real_faces_in(dlib_ex, file);
    if (!faces) return faces.error();
    for (auto& f : *faces) out.push_back(std::move(f));
  }
  if (out.empty()) return make_error(ErrorCode::not_found, "real photographs: dlib found no faces");
  return out;
}

Result<std::vector<RealFace>> portrait_faces(DlibExtractor& dlib_ex) {
  std::vector<RealFace> out;
  for (const auto& p : kPortraits) {
    const std::string file = p.path[0] == '/' ? std::string(p.path) : std::string(kOpenCvDocHtml) + p.path;
    std::error_code ec;
    if (!fs::exists(file, ec))
      return make_error(ErrorCode::not_found,
                        "portrait photographs: " + file + " not found (packages opencv-doc, python-matplotlib-data)");
    auto faces = test::real_faces_in(dlib_ex, file);
    if (!faces) return faces.error();
    for (auto& f : *faces)
      if (f.centre_x_fraction >= p.x_from && f.centre_x_fraction < p.x_to) out.push_back(std::move(f));
  }
  if (out.size() != kPortraits.size())
    return make_error(ErrorCode::not_found, "portrait photographs: dlib found " + std::to_string(out.size()) +
                                                " faces, one a photograph expected");
  return out;
}

// dump_dir: each crop written there with the extractor's points (draw_points) and the
// reference's (white rings), to look at.
nlohmann::json score_real(FeatureExtractor& ex, const std::vector<RealFace>& faces, const std::string& dump_dir = "") {
  std::vector<double> nmes;
  int failed = 0, no_answer = 0, by_eye_detector = 0, by_fallback = 0;
  double total_ms = 0;  // the extractor's time over the faces, answered or not
  GroupErrors groups;
  // Per point, the mean signed error of the answered faces in the reference's eye frame, in
  // outer-eye distances: across (toward the image's right along the eye line) and down. A
  // bias is a habit (a corner placed beyond the canthus on every face), not noise.
  std::array<Vec2, kCorePointCount> bias_sum{};
  nlohmann::json per_face = nlohmann::json::array();
  for (const auto& f : faces) {
    ex.reset();
    const auto t0 = Clock::now();
    auto a = ex.analyze(f.crop);
    total_ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (!dump_dir.empty()) {
      cv::Mat shown = a ? encoder::draw_points(f.crop, a->points) : f.crop.clone();
      for (std::size_t k = 0; k < kCorePointCount; ++k) {
        const Vec2 r = f.reference.at(static_cast<FeaturePointId>(k));
        cv::circle(shown, cv::Point(static_cast<int>(r.x), static_cast<int>(r.y)), 4, cv::Scalar(255, 255, 255), 1);
      }
      char name[64];
      std::snprintf(name, sizeof name, "/%02zu_", static_cast<std::size_t>(per_face.size()));
      cv::imwrite(dump_dir + name + fs::path(f.image).stem().string() + ".png", shown);
      fs::create_directories(dump_dir + "/crops");
      cv::imwrite(dump_dir + "/crops" + name + fs::path(f.image).stem().string() + ".png", f.crop);
    }
    const double iod =
        glm::length(f.reference.at(FeaturePointId::eye_r_outer) - f.reference.at(FeaturePointId::eye_l_outer));
    if (!a || !a->points.core_complete()) {
      ++failed;
      ++no_answer;
      per_face.push_back({{"image", f.image}, {"nme", nullptr}, {"error", a ? "incomplete" : a.error().message}});
      continue;
    }
    const Vec2 across =
        (f.reference.at(FeaturePointId::eye_l_outer) - f.reference.at(FeaturePointId::eye_r_outer)) / iod;
    const Vec2 down(-across.y, across.x);
    for (std::size_t k = 0; k < kCorePointCount; ++k) {
      const auto id = static_cast<FeaturePointId>(k);
      const Vec2 e = a->points.at(id) - f.reference.at(id);
      groups.add(id, glm::length(e) / iod);
      bias_sum[k] += Vec2(glm::dot(e, across), glm::dot(e, down)) / iod;
    }
    const double nme = test::normalised_mean_error(a->points, f.reference);
    nmes.push_back(nme);
    if (nme > 0.10) ++failed;
    nlohmann::json row = {{"image", f.image}, {"nme", nme}};
    if (a->eyes_from_eye_detector) row["eyes_from_eye_detector"] = true, ++by_eye_detector;
    if (a->from_fallback) row["from_fallback"] = true, ++by_fallback;
    per_face.push_back(std::move(row));
  }
  double mean = 0;
  for (double v : nmes) mean += v;
  mean = nmes.empty() ? 0 : mean / nmes.size();
  std::vector<double> sorted = nmes;
  std::sort(sorted.begin(), sorted.end());
  nlohmann::json bias = nlohmann::json::object();
  for (std::size_t k = 0; k < kCorePointCount && !nmes.empty(); ++k)
    bias[std::string(feature_point_table()[k].name)] = {{"across", bias_sum[k].x / nmes.size()},
                                                        {"down", bias_sum[k].y / nmes.size()}};
  return {{"faces", faces.size()},
          {"answered", nmes.size()},
          {"no_answer", no_answer},
          {"answered_by_eye_detector", by_eye_detector},
          {"answered_by_fallback", by_fallback},
          {"mean_ms_per_face", faces.empty() ? 0.0 : total_ms / faces.size()},
          {"mean_nme", nmes.empty() ? nlohmann::json(nullptr) : nlohmann::json(mean)},
          {"median_nme", sorted.empty() ? nlohmann::json(nullptr) : nlohmann::json(sorted[sorted.size() / 2])},
          {"failure_rate", faces.empty() ? 0.0 : failed / static_cast<double>(faces.size())},
          {"nme_by_group", groups.groups_json()},
          {"bias_by_point", bias},
          {"per_face", per_face}};
}

// Frames per second of f over the frames (best of three passes: the machine is noisy).
template <typename F>
double fps_of(const std::vector<cv::Mat>& frames, F&& f) {
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = Clock::now();
    for (const auto& fr : frames) f(fr);
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    best = std::max(best, frames.size() / s);
  }
  return best;
}

// Jitter: one real face repeated with fresh sensor noise (sigma 2), as a stream; each point's
// RMS distance about its mean position, averaged over the 22, in the reference's outer-eye
// distances. null when the extractor missed any frame.
nlohmann::json jitter_of(FeatureExtractor& ex, const RealFace& face, int repeats, std::uint32_t seed) {
  cv::RNG rng(seed);
  std::vector<FeaturePointSet> answers;
  ex.reset();
  cv::Mat noisy, noise(face.crop.size(), CV_16SC3);
  for (int i = 0; i < repeats; ++i) {
    rng.fill(noise, cv::RNG::NORMAL, 0, 2);
    face.crop.convertTo(noisy, CV_16SC3);
    noisy += noise;
    noisy.convertTo(noisy, CV_8UC3);
    auto a = ex.analyze(noisy);
    if (a && a->points.core_complete()) answers.push_back(a->points);
  }
  const double iod =
      glm::length(face.reference.at(FeaturePointId::eye_r_outer) - face.reference.at(FeaturePointId::eye_l_outer));
  if (static_cast<int>(answers.size()) != repeats)
    return {{"answered", answers.size()}, {"rms_eye_distances", nullptr}};
  double total = 0;
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    Vec2 mean{0, 0};
    for (const auto& a : answers) mean += a.position[k];
    mean /= static_cast<double>(answers.size());
    double ss = 0;
    for (const auto& a : answers) ss += glm::dot(a.position[k] - mean, a.position[k] - mean);
    total += std::sqrt(ss / answers.size());
  }
  return {{"answered", answers.size()}, {"rms_eye_distances", total / kCorePointCount / iod}};
}

// The filter question on a sequence: the error against the truth over all frames and over the
// fastest tenth (the truth's mean point speed), raw and through the One Euro filter.
nlohmann::json filter_lag(FeatureExtractor& ex, const SyntheticSequence& seq, double fps) {
  std::vector<double> speed(seq.frames.size(), 0.0);
  for (std::size_t i = 1; i < seq.frames.size(); ++i) {
    double sum = 0;
    int n = 0;
    for (std::size_t k = 0; k < kCorePointCount; ++k)
      if ((seq.truth[i].valid_mask >> k & 1u) && (seq.truth[i - 1].valid_mask >> k & 1u))
        sum += glm::length(seq.truth[i].position[k] - seq.truth[i - 1].position[k]), ++n;
    speed[i] = n ? sum / n : 0;
  }
  std::vector<double> sorted = speed;
  std::sort(sorted.begin(), sorted.end());
  const double fast = sorted[sorted.size() * 9 / 10];
  nlohmann::json out;
  for (const bool filtered : {false, true}) {
    ex.reset();
    encoder::PointSetFilter filter;
    double all = 0, fastest = 0;
    int n_all = 0, n_fast = 0;
    for (std::size_t i = 0; i < seq.frames.size(); ++i) {
      auto a = ex.analyze(seq.frames[i]);
      if (!a) continue;
      const FeaturePointSet p = filtered ? filter.filter(a->points, static_cast<double>(i) / fps) : a->points;
      for (std::size_t k = 0; k < kCorePointCount; ++k) {
        if (!(p.valid_mask >> k & 1u) || !(seq.truth[i].valid_mask >> k & 1u)) continue;
        const double e = glm::length(p.position[k] - seq.truth[i].position[k]);
        all += e, ++n_all;
        if (speed[i] >= fast) fastest += e, ++n_fast;
      }
    }
    out[filtered ? "one_euro" : "raw"] = {{"mean_err_px", n_all ? all / n_all : 0.0},
                                          {"fastest_tenth_mean_err_px", n_fast ? fastest / n_fast : 0.0}};
  }
  out["fastest_tenth_from_px_per_frame"] = fast;
  return out;
}

// The learned tracker's rows (mesh), beside dlib's where dlib runs.
Result<nlohmann::json> mesh_rows(const Options& opt, const std::vector<SyntheticSequence>& seqs,
                                 const std::vector<cv::Mat>& faceless, DlibExtractor& dlib_ex,
                                 const std::vector<RealFace>& faces, const std::vector<RealFace>& portraits) {
  nlohmann::json out;
  auto mesh = encoder::MeshExtractor::create();
  if (!mesh) return mesh.error();
  encoder::MeshSettings detect_settings;
  detect_settings.tracking = false;
  auto mesh_detect = encoder::MeshExtractor::create(detect_settings);
  if (!mesh_detect) return mesh_detect.error();
  const int n = opt.quick ? 20 : 150;

  SyntheticScore ms;
  score_sequences(**mesh, seqs, faceless, ms);
  out["synthetic_mesh"] = synthetic_json(ms);
  // The head turned to +-45 degrees of yaw (the bench's own script, not tuned on).
  auto yaw45 = render_script_text(
      "yaw45",
      R"({"t": 0, "pose": {"yaw": 0, "z": 620}}, {"t": 1.5, "pose": {"yaw": 45, "pitch": 5, "z": 620}},)"
      R"({"t": 3, "pose": {"yaw": 0, "z": 620}}, {"t": 4.5, "pose": {"yaw": -45, "pitch": -5, "z": 620}},)"
      R"({"t": 6, "pose": {"yaw": 0, "z": 620}})",
      opt.quick ? 30 : 180, opt.seed);
  if (!yaw45) return yaw45.error();
  const std::vector<SyntheticSequence> turn{*yaw45};
  const std::vector<cv::Mat> none;
  SyntheticScore ym, yd, yp;
  score_sequences(**mesh, turn, none, ym);
  score_sequences(dlib_ex, turn, none, yd);
  encoder::PfpeExtractor pfpe;
  score_sequences(pfpe, turn, none, yp);
  out["yaw45"] = {{"frames", ym.frames},
                  {"mesh", {{"answered", ym.answered}, {"mean_err_px", ym.err.mean()}}},
                  {"dlib", {{"answered", yd.answered}, {"mean_err_px", yd.err.mean()}}},
                  {"pfpe", {{"answered", yp.answered}, {"mean_err_px", yp.err.mean()}}}};

  out["real_mesh"] = score_real(**mesh_detect, faces);
  out["real_mesh"]["tuning"] = "in-sample: the mapping table was chosen on these photographs";
  out["real_portraits_mesh"] = score_real(**mesh_detect, portraits);
  out["real_portraits_mesh"]["tuning"] = "held out: not tuned on";

  // Jitter on the frontal portrait (230501201_1.jpg), mesh and dlib both tracking.
  const RealFace* frontal = nullptr;
  for (const auto& p : portraits)
    if (p.image.find("230501201_1") != std::string::npos) frontal = &p;
  if (!frontal) return make_error(ErrorCode::not_found, "jitter: the portrait 230501201_1.jpg is missing");
  const int repeats = opt.quick ? 10 : 100;
  auto jm = jitter_of(**mesh, *frontal, repeats, opt.seed);
  auto jd = jitter_of(dlib_ex, *frontal, repeats, opt.seed);
  out["jitter"] = {{"image", frontal->image}, {"repeats", repeats}, {"noise_sigma", 2}, {"mesh", jm}, {"dlib", jd}};
  if (jm["rms_eye_distances"].is_number() && jd["rms_eye_distances"].is_number())
    out["jitter"]["mesh_vs_dlib"] = jm["rms_eye_distances"].get<double>() / jd["rms_eye_distances"].get<double>();

  // Does a filter help? The head-turn sequence (seqs[2]), raw and One Euro.
  out["filter_head_turn"] = filter_lag(**mesh, seqs[2], 30.0);

  // Speed, everything from the BGR frame to the 22 points, on the talk frames.
  const auto& frames = seqs[0].frames;
  int sink = 0;
  nlohmann::json speed;
  (*mesh)->reset();
  speed["mesh_tracking_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += (*mesh)->analyze(f) ? 1 : 0; });
  speed["mesh_detect_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += (*mesh_detect)->analyze(f) ? 1 : 0; });
  encoder::DlibSettings dt;
  dt.tracking = false;
  auto dlib_detect = DlibExtractor::create(dt);
  if (!dlib_detect) return dlib_detect.error();
  dlib_ex.reset();
  speed["dlib_tracking_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += dlib_ex.analyze(f) ? 1 : 0; });
  speed["dlib_detect_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += (*dlib_detect)->analyze(f) ? 1 : 0; });
  speed["mesh_tracking_vs_dlib_tracking"] =
      speed["mesh_tracking_fps"].get<double>() / speed["dlib_tracking_fps"].get<double>();
  speed["mesh_detect_vs_dlib_detect"] = speed["mesh_detect_fps"].get<double>() / speed["dlib_detect_fps"].get<double>();
  speed["answered"] = sink;
  out["speed_mesh"] = speed;

  // Every size a webcam gives: the talk script at 640x480, 1280x720, 1920x1080, mesh and pfpe
  // (pfpe through its working-size stage, as make_extractor gives it).
  nlohmann::json sizes = nlohmann::json::object();
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(1280, 720), cv::Size(1920, 1080)}) {
    auto seq = render_sequence("talk", n, opt.seed, 0.0, size);
    if (!seq) return seq.error();
    nlohmann::json row;
    for (const char* name : {"mesh", "pfpe"}) {
      auto ex = encoder::make_extractor(name);
      if (!ex) return ex.error();
      SyntheticScore sc;
      score_sequences(**ex, {*seq}, none, sc);
      (*ex)->reset();
      const double fps = fps_of(seq->frames, [&](const cv::Mat& f) { sink += (*ex)->analyze(f) ? 1 : 0; });
      row[name] = {
          {"answered", sc.answered}, {"frames", sc.frames}, {"mean_err_px", sc.err.mean()}, {"tracking_fps", fps}};
    }
    sizes[std::to_string(size.width) + "x" + std::to_string(size.height)] = row;
  }
  for (const char* name : {"mesh", "pfpe"}) {
    const double base = sizes["640x480"][name]["tracking_fps"].get<double>();
    for (const char* big : {"1280x720", "1920x1080"})
      sizes[big][name]["slowdown_vs_640x480"] = base / sizes[big][name]["tracking_fps"].get<double>();
  }
  out["sizes"] = sizes;
  return out;
}
}  // namespace

// Long: the bench's parts one after the other (synthetic, real, portraits, speed), each a few
// calls.
Result<nlohmann::json> run_analyzer_bench(const Options& opt) {
  cv::setNumThreads(1);  // single core, as the targets say
  const int n = opt.quick ? 20 : 150;
  nlohmann::json out;
  out["frame_size"] = "640x480";
  out["single_thread"] = true;

  std::vector<SyntheticSequence> seqs;
  for (const auto& [script, exposure] :
       {std::pair<const char*, double>{"talk", 0.0}, {"expressions", 0.0}, {"head-turn", 0.0}, {"mixed", 0.15}}) {
    auto s = render_sequence(script, n, opt.seed, exposure);
    if (!s) return s.error();
    seqs.push_back(std::move(*s));
  }
  auto faceless = faceless_frames(opt.quick ? 9 : 60, opt.seed);
  if (!faceless) return faceless.error();

  PfpeExtractor pfpe;
  SyntheticScore ps;
  score_sequences(pfpe, seqs, *faceless, ps);
  out["synthetic"] = synthetic_json(ps);
  out["synthetic"]["sequences"] = {"talk", "expressions", "head-turn", "mixed (exposure +-15%)"};
  out["synthetic"]["conditions"] = "cluttered background, noise sigma 3";

  auto dlib_ex = DlibExtractor::create();
  if (!dlib_ex) return dlib_ex.error();
  SyntheticScore ds;
  score_sequences(**dlib_ex, seqs, *faceless, ds);
  out["synthetic_dlib"] = synthetic_json(ds);

  // The two as one (pfpe+dlib): dlib on the frames PFPE finds no face in.
  auto pfpe_dlib = encoder::make_extractor("pfpe+dlib");
  if (!pfpe_dlib) return pfpe_dlib.error();
  SyntheticScore fs_score;
  score_sequences(**pfpe_dlib, seqs, *faceless, fs_score);
  out["synthetic_pfpe_dlib"] = synthetic_json(fs_score);

  // Real photographs.
  std::vector<RealFace> real_set, portrait_set;
  {
    encoder::DlibSettings ref_settings;
    ref_settings.upsample = 1;  // the photographs' faces are small
    auto ref = DlibExtractor::create(ref_settings);
    if (!ref) return ref.error();
    auto faces = real_faces(**ref);
    if (!faces) return faces.error();
    PfpeExtractor detect_only(PfpeSettings{});
    if (!detect_only.eye_detector_loaded())
      return make_error(ErrorCode::not_found,
                        std::string("eye cascade ") + encoder::kDefaultEyeCascade + " (opencv-data)");
    if (!opt.dump_dir.empty()) fs::create_directories(opt.dump_dir);
    out["real"] = score_real(detect_only, *faces, opt.dump_dir);
    out["real"]["source"] = std::string(kRealPhotoDir) + "/*.jpg, every face dlib finds, cropped to 400x400";
    out["real"]["reference"] = "dlib shape_predictor_68_face_landmarks on the full photograph";
    // The paper's steps alone: the eye detector fallback off.
    PfpeSettings paper_only;
    paper_only.eye_cascade_path.clear();
    PfpeExtractor paper_pfpe(paper_only);
    const auto without = score_real(paper_pfpe, *faces);
    out["real_without_eye_detector"] = {{"answered", without["answered"]},
                                        {"mean_nme", without["mean_nme"]},
                                        {"failure_rate", without["failure_rate"]},
                                        {"mean_ms_per_face", without["mean_ms_per_face"]}};
    // dlib on its own crops: how far a re-run of the reference moves (not an accuracy figure).
    out["real_dlib_on_crops"] = score_real(**dlib_ex, *faces);

    auto portraits = portrait_faces(**ref);
    if (!portraits) return portraits.error();
    if (!opt.dump_dir.empty()) fs::create_directories(opt.dump_dir + "/portraits");
    out["real_portraits"] =
        score_real(detect_only, *portraits, opt.dump_dir.empty() ? "" : opt.dump_dir + "/portraits");
    out["real_portraits"]["source"] =
        "single-face colour photographs of opencv-doc and python-matplotlib-data, cropped to 400x400";
    const auto portraits_without = score_real(paper_pfpe, *portraits);
    // pfpe+dlib on the real faces: how many it answers and at what cost. No NME: the
    // fallback's answers are the reference's own backend on its own crops.
    auto each_alone = encoder::make_extractor("pfpe+dlib", false);
    if (!each_alone) return each_alone.error();
    const auto both = score_real(**each_alone, *faces);
    out["real_pfpe_dlib"] = {{"faces", both["faces"]},
                             {"answered", both["answered"]},
                             {"answered_by_fallback", both["answered_by_fallback"]},
                             {"mean_ms_per_face", both["mean_ms_per_face"]}};
    out["real_portraits_without_eye_detector"] = {{"answered", portraits_without["answered"]},
                                                  {"mean_nme", portraits_without["mean_nme"]},
                                                  {"failure_rate", portraits_without["failure_rate"]}};
    real_set = std::move(*faces);
    portrait_set = std::move(*portraits);
  }
  auto mesh = mesh_rows(opt, seqs, *faceless, **dlib_ex, real_set, portrait_set);
  if (!mesh) return mesh.error();
  out.update(*mesh);

  // The default head (MakeHuman's), which neither analyzer was tuned on: the same scenes and
  // the blink script, pfpe and the learned tracker.
  {
    std::vector<SyntheticSequence> mh;
    for (const auto& [script, exposure] :
         {std::pair<const char*, double>{"talk", 0.0}, {"expressions", 0.0}, {"head-turn", 0.0}, {"blink", 0.0}}) {
      auto s = render_sequence(script, n, opt.seed, exposure, {640, 480}, "makehuman");
      if (!s) return s.error();
      mh.push_back(std::move(*s));
    }
    PfpeExtractor mh_pfpe;
    SyntheticScore mp;
    score_sequences(mh_pfpe, mh, *faceless, mp);
    auto mh_mesh = encoder::MeshExtractor::create();
    if (!mh_mesh) return mh_mesh.error();
    SyntheticScore mm;
    score_sequences(**mh_mesh, mh, *faceless, mm);
    out["synthetic_makehuman"] = {
        {"pfpe", synthetic_json(mp)},
        {"mesh", synthetic_json(mm)},
        {"sequences", {"talk", "expressions", "head-turn", "blink"}},
        {"conditions", "cluttered background, noise sigma 3; neither analyzer tuned on this head"}};
  }

  // Speed on the same frames: the talk sequence.
  const auto& frames = seqs[0].frames;
  PfpeExtractor tracking_pfpe;
  PfpeSettings no_tracking;
  no_tracking.tracking = false;
  PfpeExtractor detect_pfpe(no_tracking);
  cv::CascadeClassifier haar;
  if (!haar.load(kHaarCascade))
    return make_error(ErrorCode::not_found, std::string("Haar cascade ") + kHaarCascade + " (package opencv-data)");
  int sink = 0;
  nlohmann::json speed;
  speed["pfpe_tracking_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += tracking_pfpe.analyze(f) ? 1 : 0; });
  speed["pfpe_detect_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += detect_pfpe.analyze(f) ? 1 : 0; });
  speed["haar_fps"] = fps_of(frames, [&](const cv::Mat& f) {
    cv::Mat grey;
    cv::cvtColor(f, grey, cv::COLOR_BGR2GRAY);
    std::vector<cv::Rect> faces;
    haar.detectMultiScale(grey, faces, 1.1, 3, 0, cv::Size(80, 80));
    sink += static_cast<int>(faces.size());
  });
  {
    encoder::DlibSettings dt;
    dt.tracking = false;
    auto dlib_detect = DlibExtractor::create(dt);
    if (!dlib_detect) return dlib_detect.error();
    speed["dlib_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += (*dlib_detect)->analyze(f) ? 1 : 0; });
    (*dlib_ex)->reset();
    speed["dlib_tracking_fps"] = fps_of(frames, [&](const cv::Mat& f) { sink += (*dlib_ex)->analyze(f) ? 1 : 0; });
  }
  speed["pfpe_tracking_vs_haar"] = speed["pfpe_tracking_fps"].get<double>() / speed["haar_fps"].get<double>();
  speed["pfpe_detect_vs_haar"] = speed["pfpe_detect_fps"].get<double>() / speed["haar_fps"].get<double>();
  // Like with like: tracking against dlib's tracking, full detection against its detection.
  speed["pfpe_tracking_vs_dlib_tracking"] =
      speed["pfpe_tracking_fps"].get<double>() / speed["dlib_tracking_fps"].get<double>();
  speed["pfpe_detect_vs_dlib_detect"] = speed["pfpe_detect_fps"].get<double>() / speed["dlib_fps"].get<double>();
  speed["frames"] = frames.size();
  speed["answered"] = sink;  // keeps the work from being optimised away
  out["speed"] = speed;
  return out;
}

}  // namespace mbasic::bench
