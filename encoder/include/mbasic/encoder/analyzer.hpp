#pragma once
// The analyzer: one BGR frame in, the 22 feature points (and the chin when found) out, each
// with a confidence. Two backends behind one interface:
//  - PfpeExtractor: the paper's feature point extractor (section 3.1, ../shared/paper/NOTES.md):
//    face colour from the centre 1/16, chrominance threshold, largest region, holes filled,
//    dark "special objects", eyebrows, eyes, nostrils and mouth by facial proportions; with a
//    tracking mode that searches windows around the previous frame's features.
//  - DlibExtractor: dlib's 68-point shape predictor (Debian's libdlib-data) mapped onto the 22.
// A frame without a face is an answer (ErrorCode::no_face with the reason), never invented
// points; a frame that is not an 8-bit colour image is an error (invalid_argument).

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::encoder {

// The paper's assumptions (a)-(e), checked on every detection and reported. A backend that
// cannot check one (dlib's shape predictor places every point, seen or not: (c), (d)) leaves
// its bit out of `checked`, and reports say "not checked" rather than "met".
struct AssumptionReport {
  static constexpr std::uint8_t kA = 1, kB = 2, kC = 4, kD = 8, kE = 16, kAll = 31;
  std::uint8_t checked = kAll;
  bool face_centred = false;       // (a) the face region covers the image centre
  bool face_large_enough = false;  // (b) the face covers at least 1/16 of the image
  bool features_visible = false;   // (c) eyebrows, eyes and mouth were found
  bool no_dark_glasses = false;    // (d) the eyes are not hidden by one dark region
  bool axis_upright = false;       // (e) the face's axis is within 90 degrees of vertical
  double face_area_fraction = 0;   // face region / image area
  double axis_angle_deg = 0;       // the face axis from vertical (roll), degrees
  // Every assumption the backend checked holds.
  bool all() const noexcept {
    const auto holds = [&](std::uint8_t bit, bool met) { return !(checked & bit) || met; };
    return holds(kA, face_centred) && holds(kB, face_large_enough) && holds(kC, features_visible) &&
           holds(kD, no_dark_glasses) && holds(kE, axis_upright);
  }
};

struct FaceAnalysis {
  FeaturePointSet points;  // image pixels; confidence per point in points.confidence
  AssumptionReport assumptions;
  bool tracked = false;                 // found by the tracking search rather than a full detection
  cv::Rect face_box;                    // the face region's bounding box
  bool eyes_from_eye_detector = false;  // pfpe: the eyes were found by the eye detector fallback
  bool from_fallback = false;           // FallbackExtractor: the fallback backend answered, not the primary
  // mesh: MediaPipe's 468 vertices (frame pixels; z in pixels, towards the camera negative) and
  // the mesh's face score; empty for the other backends.
  std::vector<cv::Point3f> mesh;
  float face_score = 0;
};

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  // One frame (CV_8UC3, BGR). Errors: invalid_argument (empty, grey, wrong depth, too
  // small), no_face (with the reason: which assumption or which feature failed).
  virtual Result<FaceAnalysis> analyze(const cv::Mat& bgr) = 0;
  // Forget the previous frame: the next frame is a full detection.
  virtual void reset() = 0;
  // Another backend saw the face at `box` in the last frame: the next detection may look
  // there first (the whole frame still when it finds nothing there). Default: ignored.
  virtual void expect_face_near(const cv::Rect& box) { (void)box; }
  virtual std::string_view name() const noexcept = 0;
};

// Where Debian's opencv-data puts OpenCV's Haar eye cascade.
inline constexpr const char* kDefaultEyeCascade = "/usr/share/opencv4/haarcascades/haarcascade_eye.xml";

// Tunables of the paper's extractor; the defaults were set on the synthetic camera and the
// real photographs of mbasic-bench analyzer (docs/benchmarks.md).
struct PfpeSettings {
  // |Cr - Cr0|, |Cb - Cb0| within this: face colour (8-bit). A pixel darker than the face
  // (down to a third of its luma) is also judged by its chroma scaled up to the face's luma.
  int chroma_tolerance = 14;
  double dark_fraction = 0.30;     // special objects: luma below this fraction of the face's
  double dark_contrast = 0.40;     // or this fraction of the face's luma darker than its surroundings
  int lip_cr_offset = 22;          // lips: Cr above the face's by at least this much
  double lip_point_offset = 0.10;  // lip outline points: this fraction of the mouth width from its centre
  bool tracking = true;            // search around the previous features instead of detecting
  int redetect_interval = 60;      // a full detection at least every N frames (0: never forced)
  // The periodic re-detection on a second thread, beside the tracking: every frame is
  // answered by the tracking search, and the detection's features replace the track's at the
  // first frame after it is done (the daemon's choice: the re-detection is off the frame's
  // latency; the bench's figures are one core's, with this off).
  bool background_redetection = false;
  double track_margin = 0.18;  // search window margin, as a fraction of the eye distance
  // A frame whose tracking search loses the face gets a full detection at once (true), or
  // is no_face at once, "lost its track", and the next call detects (false: the pfpe+dlib
  // daemon's primary, whose detection then runs beside dlib: FallbackExtractor concurrent).
  bool detect_when_track_lost = true;
  // A learned eye detector for faces the special objects fail on (brow, socket shade and eye
  // one dark object, frowns joining the brows: common on small, soft real faces): OpenCV's
  // Haar eye cascade (opencv-data), run in the face region's upper part only when the
  // paper's brow-and-eye search and the eyes-first search found nothing. Each eye's object
  // is then the dark part of its box and everything after it is the paper's. Empty: off
  // (the paper's steps alone). FaceAnalysis::eyes_from_eye_detector says when it answered.
  std::string eye_cascade_path = kDefaultEyeCascade;
};

class PfpeExtractor final : public FeatureExtractor {
 public:
  explicit PfpeExtractor(PfpeSettings settings = {});
  ~PfpeExtractor() override;
  PfpeExtractor(const PfpeExtractor&) = delete;
  PfpeExtractor& operator=(const PfpeExtractor&) = delete;

  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override;
  void reset() override;
  std::string_view name() const noexcept override { return settings_.eye_cascade_path.empty() ? "pfpe-paper" : "pfpe"; }
  const PfpeSettings& settings() const noexcept { return settings_; }
  // Whether the eye detector fallback is on: a path was given and its cascade loaded.
  bool eye_detector_loaded() const noexcept;
  // How many background re-detections found the face and replaced the track's features.
  std::uint64_t background_redetections() const noexcept;
  // Blocks until a background re-detection in progress is done, and takes its answer now
  // rather than at the next frame (tests; a caller that needs the track settled).
  void wait_for_background_redetection();

 private:
  struct State;
  // The paper's full detection on one image (the frame, or a crop of it); on success the
  // state holds its features for tracking, in the image's coordinates.
  Result<FaceAnalysis> detect(const cv::Mat& bgr);
  // A background re-detection's answer into the track (`wait`: even if it is still running).
  void take_background_answer(bool wait);
  // analyze's steps (pfpe/extractor.cpp): the periodic re-detection started beside the
  // tracking when it is due; the tracking search (nothing: the track is lost); a full
  // detection, around the tracked face first when it is a periodic one.
  void start_background_redetection(const cv::Mat& bgr);
  std::optional<FaceAnalysis> track(const cv::Mat& bgr);
  Result<FaceAnalysis> detect_anew(const cv::Mat& bgr);
  PfpeSettings settings_;
  std::unique_ptr<State> state_;
};

// Where Debian's libdlib-data puts the 68-point model.
inline constexpr const char* kDefaultDlibModel = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";

struct DlibSettings {
  std::string model_path = kDefaultDlibModel;
  int upsample = 0;      // HOG detector pyramid upsampling (1 finds faces down to ~40 px)
  bool tracking = true;  // reuse the previous face box instead of running the detector
  int redetect_interval = 30;
  // While tracking, every Nth frame the detector checks a crop around the box (0: never):
  // the shape predictor answers in any box, so a face that left would get invented points
  // until the next full detection.
  int verify_interval = 5;
};

class DlibExtractor final : public FeatureExtractor {
 public:
  // Loads the model (about a second); not_found / parse_error when it cannot.
  static Result<std::unique_ptr<DlibExtractor>> create(DlibSettings settings = {});
  ~DlibExtractor() override;
  DlibExtractor(const DlibExtractor&) = delete;
  DlibExtractor& operator=(const DlibExtractor&) = delete;

  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override;
  void reset() override;
  void expect_face_near(const cv::Rect& box) override;
  std::string_view name() const noexcept override { return "dlib"; }

  // The raw 68 landmarks of every face the detector finds (evaluation reference).
  struct Face {
    cv::Rect box;
    std::array<Vec2, 68> landmarks;
  };
  Result<std::vector<Face>> detect_all(const cv::Mat& bgr);

 private:
  struct Impl;
  explicit DlibExtractor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Two backends as one: the primary (the paper's extractor: fast while it holds) on every
// frame it answers, the fallback (dlib: slower, robust) where the primary finds no face. While
// the fallback holds the face, the primary is tried again every `retry_interval` frames (a
// full detection), and its answer takes the face back. FaceAnalysis::from_fallback says which
// answered. A frame neither finds a face in is no_face with both reasons.
// concurrent (the daemon's choice): when the primary has to run its full detection (it lost
// the face it tracked, or it is retried while the fallback holds the face), the fallback's
// answer for that frame is computed at the same time, on a second thread, so the frame costs
// the slower of the two, not their sum; the primary's answer is taken if it has one. The
// answers are those without it. A primary given here must say at once when it loses its
// track, not detect first (PfpeSettings::detect_when_track_lost false): the loss is the cue.
class FallbackExtractor final : public FeatureExtractor {
 public:
  FallbackExtractor(std::unique_ptr<FeatureExtractor> primary, std::unique_ptr<FeatureExtractor> fallback,
                    int retry_interval = 30, bool concurrent = false);
  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override;
  void reset() override;
  std::string_view name() const noexcept override { return name_; }
  // Whether the fallback held the face at the last frame.
  bool on_fallback() const noexcept { return on_fallback_; }

 private:
  // The fallback's answer for a frame the primary has none for (why: the primary's reason).
  Result<FaceAnalysis> take_fallback(Result<FaceAnalysis> fallback_answer, const Error& why);
  // The primary's full detection and the fallback beside it (concurrent).
  Result<FaceAnalysis> detect_beside_fallback(const cv::Mat& bgr);
  std::unique_ptr<FeatureExtractor> primary_, fallback_;
  int retry_interval_;
  bool concurrent_;
  std::string name_;
  bool on_fallback_ = false;
  int frames_on_fallback_ = 0;           // since the primary was last tried
  std::optional<cv::Rect> primary_box_;  // the primary's face at its last answer
};

// A working resolution in front of another backend: a frame wider than `max_width` is
// shrunk (INTER_AREA) to that width before the backend sees it, and the points, the face box
// and the mesh are mapped back to the frame's pixels; smaller frames pass untouched (pfpe's
// answers at 640x480 are its own). pfpe and dlib were made for 640x480; webcams give
// 1280x720 and 1920x1080 by default.
class ResizingExtractor final : public FeatureExtractor {
 public:
  ResizingExtractor(std::unique_ptr<FeatureExtractor> inner, int max_width);
  Result<FaceAnalysis> analyze(const cv::Mat& bgr) override;
  void reset() override { inner_->reset(); }
  void expect_face_near(const cv::Rect& box) override;
  std::string_view name() const noexcept override { return inner_->name(); }
  FeatureExtractor& inner() noexcept { return *inner_; }

 private:
  std::unique_ptr<FeatureExtractor> inner_;
  int max_width_;
  double scale_ = 1.0;  // frame pixels per working pixel, of the last frame
  cv::Mat small_, halved_;
};

// `in` shrunk to `size` (smaller in both axes): exact halves with the area filter, then
// bilinear for the rest; `scratch` is reused between calls.
void shrink(const cv::Mat& in, cv::Mat& out, cv::Mat& scratch, cv::Size size);

// The working width of pfpe and dlib (ResizingExtractor).
inline constexpr int kClassicWorkingWidth = 640;

// How often to look for a face that is not there. A search that finds nothing costs the
// extractor its whole detection (pfpe: 17-24 ms on a face it cannot find; pfpe+dlib adds
// dlib's, about 30 ms at 640x480), so a camera on an empty room, or on a face no backend
// finds, would take a core and fall behind its frames. The first `grace` searches in a row
// without a face are every frame's (a turned head lost for a few frames is searched for at
// once); after k > grace of them, min(k - grace, max_skip) frames pass unsearched; a face
// found resets it (max_skip 4: one frame in five searched once the face is gone for a while,
// found again within a sixth of a second at 30 frames/s). max_skip 0: every frame searched.
class FaceSearchPacer {
 public:
  explicit FaceSearchPacer(int max_skip, int grace = 3) noexcept
      : max_skip_(max_skip > 0 ? max_skip : 0), grace_(grace > 0 ? grace : 0) {}
  // Once a frame: whether to search this one.
  bool search_this_frame() noexcept {
    if (to_skip_ == 0) return true;
    --to_skip_;
    return false;
  }
  // What the search of this frame found.
  void searched(bool face_found) noexcept {
    misses_ = face_found ? 0 : misses_ + 1;
    const int over = misses_ > grace_ ? misses_ - grace_ : 0;
    to_skip_ = over < max_skip_ ? over : max_skip_;
  }

 private:
  int max_skip_, grace_;
  int misses_ = 0;
  int to_skip_ = 0;
};

// The 68 iBUG landmarks mapped onto the feature point table (../shared/FEATURE-POINTS.md).
FeaturePointSet points_from_ibug68(const std::array<Vec2, 68>& landmarks);

// "mesh" (MeshExtractor, mbasic/encoder/mesh.hpp: BlazeFace and MediaPipe's face mesh, the
// lids from the iris landmark model), "mesh-plain" (the mesh's own lids, without that model),
// "pfpe", "pfpe-paper" (pfpe without the eye detector fallback: the paper's steps alone),
// "dlib" or "pfpe+dlib" (FallbackExtractor: pfpe, dlib where it finds no face; pfpe retried
// every 5th frame while dlib holds the face, every frame without tracking), with their
// default settings (tracking on unless told otherwise).
// background_redetection: PfpeSettings::background_redetection (pfpe only).
Result<std::unique_ptr<FeatureExtractor>> make_extractor(std::string_view name, bool tracking = true,
                                                         bool background_redetection = false);

// What "auto" means for a source (a --source string): the mesh on cameras, video files and
// GStreamer pipelines, pfpe on the synthetic camera. Any other name is returned as it is.
std::string_view resolve_extractor(std::string_view name, std::string_view source);

// The frame checks every backend makes first (empty, channels, depth, minimum size).
Result<void> check_frame(const cv::Mat& bgr);

// Draws the points (and their names' letters) on a copy of the frame.
cv::Mat draw_points(const cv::Mat& bgr, const FeaturePointSet& points);

}  // namespace mbasic::encoder
