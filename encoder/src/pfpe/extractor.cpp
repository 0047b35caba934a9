// PfpeExtractor (analyzer.hpp): the paper's extractor with tracking. A full detection
// (detect.cpp) finds the features; the frames after it search only in windows around them,
// and a periodic re-detection, on a second thread beside the tracking when asked, keeps the
// track honest. Detection: face colour from the centre 1/16 -> chrominance threshold -> the
// largest region at the centre -> holes and contour hollows filled -> dark or
// non-face-coloured "special objects" -> the highest pair is the eyebrows -> the eyes below
// them -> nostrils and mouth where facial proportions put them (when the special objects
// give no eyes: OpenCV's eye detector in the face's upper part, then the same steps).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <optional>

#include <sched.h>
#include <opencv2/imgproc.hpp>

#include "steps.hpp"

namespace mbasic::encoder {

using namespace pfpe;

Result<void> check_frame(const cv::Mat& bgr) {
  if (bgr.empty()) return make_error(ErrorCode::invalid_argument, "empty frame");
  if (bgr.depth() != CV_8U) return make_error(ErrorCode::invalid_argument, "frame is not 8-bit");
  if (bgr.channels() != 3)
    return make_error(ErrorCode::invalid_argument, bgr.channels() == 1
                                                       ? "grey-scale frame: the analyzer needs colour (BGR)"
                                                       : "frame is not 3-channel BGR");
  if (bgr.cols < 64 || bgr.rows < 48) return make_error(ErrorCode::invalid_argument, "frame smaller than 64x48");
  return {};
}

namespace {
// The extractor a background re-detection runs: full detections, none of its own beside them.
std::unique_ptr<PfpeExtractor> make_background_extractor(const PfpeSettings& s) {
  PfpeSettings detect_only = s;
  detect_only.tracking = false;
  detect_only.background_redetection = false;
  return std::make_unique<PfpeExtractor>(detect_only);
}
}  // namespace

PfpeExtractor::PfpeExtractor(PfpeSettings settings)
    : settings_(std::move(settings)), state_(std::make_unique<State>()) {
  // A cascade that does not load leaves the fallback off; make_extractor reports it.
  if (!settings_.eye_cascade_path.empty()) {
    try {
      state_->eye_cascade.load(settings_.eye_cascade_path);
    } catch (const cv::Exception&) {
      state_->eye_cascade = cv::CascadeClassifier();
    }
  }
  // The background re-detection's extractor now, not at the first re-detection: loading its
  // eye cascade (a 340 kB XML file) takes milliseconds, which would land on that frame.
  if (settings_.background_redetection && settings_.tracking) state_->background = make_background_extractor(settings_);
}
bool PfpeExtractor::eye_detector_loaded() const noexcept { return !state_->eye_cascade.empty(); }
PfpeExtractor::~PfpeExtractor() = default;
std::uint64_t PfpeExtractor::background_redetections() const noexcept { return state_->background_adopted; }
void PfpeExtractor::wait_for_background_redetection() { take_background_answer(true); }

void PfpeExtractor::take_background_answer(bool wait) {
  State& st = *state_;
  if (!st.pending.valid()) return;
  if (!wait && st.pending.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  auto found = st.pending.get();
  if (st.pending_stale) return;
  if (found && st.last) st.last = std::move(*found), ++st.background_adopted;
  else if (!found) st.frames_since_detection = settings_.redetect_interval;
  if (found) st.region_tolerance = st.background->state_->region_tolerance;
}
void PfpeExtractor::reset() {
  if (state_->pending.valid()) state_->pending.wait();
  state_->pending = {};
  state_->last.reset();
  state_->region_tolerance = 0;
}

namespace {
// Where a periodic re-detection looks: the tracked face with a margin of a quarter of its
// size (a face moves little in the frames of a track that held).
cv::Rect redetection_crop(const cv::Rect& face_box, const cv::Size& size) {
  return grow(face_box, std::max(face_box.width, face_box.height) / 4, size);
}

// Converts only `work` of the frame into the tracking's buffers: outside it the frame reads
// as white, neither dark, face- nor lip-coloured. The buffers persist between frames; only
// the last frame's work area is whitened again.
void convert_work_area(const cv::Mat& bgr, const cv::Rect& work, cv::Mat& ycrcb, cv::Mat& luma, cv::Rect& last_work) {
  const cv::Size size = bgr.size();
  if (ycrcb.size() != size) {
    ycrcb = cv::Mat(size, CV_8UC3, cv::Scalar(255, 128, 128));
    luma = cv::Mat(size, CV_8UC1, cv::Scalar(255));
  } else {
    ycrcb(last_work).setTo(cv::Scalar(255, 128, 128));
    luma(last_work).setTo(cv::Scalar(255));
  }
  last_work = work;
  cv::Mat roi = ycrcb(work), lroi = luma(work);
  cv::cvtColor(bgr(work), roi, cv::COLOR_BGR2YCrCb);
  cv::extractChannel(roi, lroi, 0);
}

// A brow's or an eye's object in a window `margin` around its last one: the candidate
// nearest the old centroid with a similar size (half to twice), within the margin, not cut
// by the window. The mask covers the window and half a black-hat kernel around it, so that
// the window's border does not change what counts as dark inside it.
std::optional<Blob> follow_object(const Blob& old, const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& work,
                                  const FaceColour& colour, const PfpeSettings& s, int margin, int blackhat_kernel,
                                  int min_area) {
  const cv::Size size = ycrcb.size();
  const cv::Rect win = grow(old.box, margin, size) & work;
  if (win.area() == 0) return std::nullopt;
  const cv::Rect padded = grow(win, blackhat_kernel / 2 + 1, size) & work;
  const cv::Mat objects = object_mask(ycrcb, luma, padded, colour, s, blackhat_kernel)(win - padded.tl());
  auto cands = blobs_of(objects, win.tl(), min_area);
  const Blob* best = nullptr;
  double best_d = 1e18;
  for (const auto& b : cands) {
    const double r = b.area() / static_cast<double>(old.area());
    if (r < 0.5 || r > 2.0) continue;
    const cv::Point2d dd = b.centroid - old.centroid;
    const double dist = std::hypot(dd.x, dd.y);
    if (dist < best_d) best_d = dist, best = &b;
  }
  if (!best || best_d > margin || (best->box & win) != best->box || best->box.x == win.x || best->box.y == win.y ||
      best->box.br().x == win.br().x || best->box.br().y == win.br().y)
    return std::nullopt;
  return *best;
}

// A crop the extractor can analyze (check_frame's smallest frame).
bool worth_a_detection(const cv::Rect& crop) { return crop.width >= 64 && crop.height >= 48; }

// Features found in a crop, moved to the frame's coordinates (the crop's corner at `off`).
void offset_features(TrackedFeatures& tf, cv::Point off) {
  const cv::Point2d offd(off.x, off.y);
  tf.frame.origin += offd;
  tf.face_box += off;
  for (auto& b : tf.blobs) {
    for (auto& p : b.pixels) p += off;
    b.box += off;
    b.centroid += offd;
  }
}
}  // namespace

Result<FaceAnalysis> PfpeExtractor::analyze(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  const PfpeSettings& s = settings_;
  State& st = *state_;
  // A background re-detection that is done: a face found replaces the track's features (it
  // saw a frame or two ago: the tracking search's windows allow for that motion); none found
  // makes this frame a full detection.
  take_background_answer(false);
  start_background_redetection(bgr);
  // Tracking, unless a re-detection is due. (A re-detection still running beside the
  // tracking when the next one is due: tracked on, the one running will answer.)
  if (s.tracking && st.last &&
      (s.redetect_interval <= 0 || st.frames_since_detection < s.redetect_interval || st.pending.valid())) {
    if (auto a = track(bgr)) return std::move(*a);
    // Lost: a full detection, below, unless the caller has a faster answer for this frame.
    if (!s.detect_when_track_lost) {
      st.last.reset();
      st.frames_since_detection = 0;
      st.pending_stale = st.pending.valid();
      return no_face("pfpe lost its track");
    }
  }
  return detect_anew(bgr);
}

void PfpeExtractor::start_background_redetection(const cv::Mat& bgr) {
  const PfpeSettings& s = settings_;
  const cv::Size size = bgr.size();
  State& st = *state_;
  // Time for the periodic re-detection, beside the tracking: on a crop around the tracked
  // face (as detect_anew's), on the worker, while this frame is tracked.
  if (s.background_redetection && s.tracking && st.last && s.redetect_interval > 0 && !st.pending.valid() &&
      st.frames_since_detection >= s.redetect_interval) {
    const cv::Rect around = redetection_crop(st.last->face_box, size);
    if (worth_a_detection(around)) {
      if (!st.background) st.background = make_background_extractor(s);
      st.background->state_->region_tolerance = st.region_tolerance;
      st.frames_since_detection = 0;
      st.pending_stale = false;
      st.pending =
          std::async(std::launch::async, [crop = bgr(around).clone(), off = around.tl(), bg = st.background.get()]() {
            // Scheduled as idle work (SCHED_IDLE: it runs only when nothing else wants the CPU):
            // the tracking of the next frames, and on a shared machine the decoder's work, go
            // first; the detection takes the idle time between frames.
            const sched_param idle{};
            (void)::sched_setscheduler(0, SCHED_IDLE, &idle);
            std::optional<TrackedFeatures> out;
            if (bg->analyze(crop) && bg->state_->last) {
              out = *bg->state_->last;
              offset_features(*out, off);
            }
            return out;
          });
    }
  }
}

// The tracking search: the same searches as a detection's, only in windows around the last
// features; nothing when the track is lost.
std::optional<FaceAnalysis> PfpeExtractor::track(const cv::Mat& bgr) {
  const PfpeSettings& s = settings_;
  const cv::Size size = bgr.size();
  State& st = *state_;
  const TrackedFeatures& prev = *st.last;
  const int margin = static_cast<int>(std::lround(s.track_margin * prev.eye_distance)) + 2;
  cv::Rect all = grow(prev.face_box, 0, size);
  // Only the face is converted: every window of this frame's searches lies in `work`.
  const double d0 = prev.eye_distance;
  const cv::Rect work = grow(window_rect(prev.frame, -1.3 * d0, 1.3 * d0, -0.9 * d0, 2.4 * d0, size), margin, size);
  convert_work_area(bgr, work, st.ycrcb, st.luma, st.last_work);
  const cv::Mat& ycrcb = st.ycrcb;
  const cv::Mat& luma = st.luma;
  TrackedFeatures tf = prev;
  // The face colour follows the lighting: the skin between the eyes and the nose.
  const cv::Rect bridge = window_rect(prev.frame, -0.12 * prev.eye_distance, 0.12 * prev.eye_distance,
                                      0.12 * prev.eye_distance, 0.3 * prev.eye_distance, size) &
                          work;
  bool lost = bridge.area() < 4;
  if (!lost) {
    const FaceColour now = median_colour(ycrcb, bridge);
    if (std::abs(now.cr - prev.colour.cr) < s.chroma_tolerance &&
        std::abs(now.cb - prev.colour.cb) < s.chroma_tolerance)
      tf.colour.y = now.y;
    else lost = true;
  }
  const int min_area = min_object_area(prev.eye_distance);
  for (int k = brow_r; k <= eye_l && !lost; ++k) {
    auto found = follow_object(prev.blobs[static_cast<std::size_t>(k)], ycrcb, luma, work, tf.colour, s, margin,
                               prev.blackhat_kernel, min_area);
    if (!found) {
      lost = true;
      break;
    }
    tf.blobs[static_cast<std::size_t>(k)] = std::move(*found);
  }
  if (!lost) {
    tf.frame = frame_from_eyes(tf.blobs[eye_r], tf.blobs[eye_l]);
    const cv::Point2d de = tf.blobs[eye_l].centroid - tf.blobs[eye_r].centroid;
    tf.eye_distance = std::hypot(de.x, de.y);
    std::string why;
    const auto low = std::abs(tf.eye_distance / prev.eye_distance - 1) < 0.2
                         ? find_lower_face(ycrcb, tf.frame, tf.eye_distance, tf.colour, s, why)
                         : std::nullopt;
    if (low) {
      tf.blobs[nostrils] = low->nostrils_union;
      tf.blobs[mouth] = low->mouth;
      const cv::Point2d shift = tf.frame.origin - prev.frame.origin;
      tf.face_box =
          cv::Rect(all.x + static_cast<int>(shift.x), all.y + static_cast<int>(shift.y), all.width, all.height) &
          cv::Rect(cv::Point(0, 0), size);
      bool ok = false;
      FaceAnalysis a = points_from(tf, *low, ycrcb, luma, s, why, ok);
      if (ok) {
        a.tracked = true;
        st.last = tf;
        ++st.frames_since_detection;
        return a;
      }
    }
  }
  return std::nullopt;
}

// A full detection. A periodic re-detection (the track still holds) looks first around the
// face it tracks.
Result<FaceAnalysis> PfpeExtractor::detect_anew(const cv::Mat& bgr) {
  const PfpeSettings& s = settings_;
  const cv::Size size = bgr.size();
  State& st = *state_;
  // A periodic re-detection (the track still holds) looks only around the face it tracks:
  // the same steps on a crop with that face at its centre (a margin of a quarter of its size:
  // a face moves little in 60 frames of a track that held), a fraction of the work. When
  // that finds nothing, the whole frame.
  std::optional<cv::Rect> around;
  if (s.tracking && st.last && s.redetect_interval > 0 && st.frames_since_detection >= s.redetect_interval) {
    around = redetection_crop(st.last->face_box, size);
  }
  st.last.reset();
  st.frames_since_detection = 0;
  st.pending_stale = st.pending.valid();  // this detection is newer than a background one
  // Not when the crop is most of the frame: the frame itself is hardly more work.
  if (around && worth_a_detection(*around) && around->area() * 5 < size.area() * 4) {
    auto a = detect(bgr(*around));
    if (a) {
      const cv::Point off = around->tl();
      for (std::size_t k = 0; k < kFeaturePointCount; ++k)
        if (a->points.valid(static_cast<FeaturePointId>(k))) a->points.position[k] += Vec2(off.x, off.y);
      a->face_box += off;
      a->assumptions.face_area_fraction *= around->area() / static_cast<double>(size.area());
      offset_features(*st.last, off);
      return a;
    }
    st.last.reset();
  }
  return detect(bgr);
}

}  // namespace mbasic::encoder
