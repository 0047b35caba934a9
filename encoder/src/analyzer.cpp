#include "mbasic/encoder/analyzer.hpp"

#include <algorithm>
#include <future>

#include <opencv2/imgproc.hpp>

#include "mbasic/encoder/mesh.hpp"

namespace mbasic::encoder {

FeaturePointSet points_from_ibug68(const std::array<Vec2, 68>& landmarks) {
  FeaturePointSet out;
  for (const auto& row : feature_point_table()) {
    const auto a = row.ibug68[0], b = row.ibug68[1];
    const Vec2 p = b < 0 ? landmarks[static_cast<std::size_t>(a)]
                         : 0.5 * (landmarks[static_cast<std::size_t>(a)] + landmarks[static_cast<std::size_t>(b)]);
    out.set(row.id, p, 1.0f);
  }
  return out;
}

// pfpe+dlib: while dlib holds the face, pfpe tries again every 5th frame. Each try that fails
// costs pfpe's full detection (17-24 ms on a face it cannot find); on the bench's synthetic
// sequences dlib answered 68 / 85 / 100 / 144 of 600 frames at 2 / 5 / 10 / 30 (mean error
// 2.5 / 3.5 / 3.9 / 4.5 px: dlib's own is 9.4 there).
constexpr int kFallbackRetryInterval = 5;

namespace {
Result<std::unique_ptr<PfpeExtractor>> make_pfpe(const PfpeSettings& s) {
  auto pfpe = std::make_unique<PfpeExtractor>(s);
  if (!s.eye_cascade_path.empty() && !pfpe->eye_detector_loaded())
    return make_error(ErrorCode::not_found, std::string("pfpe: OpenCV's eye cascade ") + s.eye_cascade_path +
                                                " cannot be loaded (Debian's opencv-data installs it)");
  return pfpe;
}
}  // namespace

namespace {
// pfpe and dlib at their working resolution (every size a webcam gives).
std::unique_ptr<FeatureExtractor> at_working_size(std::unique_ptr<FeatureExtractor> inner) {
  return std::make_unique<ResizingExtractor>(std::move(inner), kClassicWorkingWidth);
}
}  // namespace

Result<std::unique_ptr<FeatureExtractor>> make_extractor(std::string_view name, bool tracking,
                                                         bool background_redetection) {
  PfpeSettings pfpe;
  pfpe.tracking = tracking;
  pfpe.background_redetection = background_redetection;
  if (name == "pfpe" || name == "pfpe-paper") {
    if (name == "pfpe-paper") pfpe.eye_cascade_path.clear();  // the paper's steps alone
    auto p = make_pfpe(pfpe);
    if (!p) return p.error();
    return at_working_size(std::move(*p));
  }
  if (name == "dlib") {
    DlibSettings s;
    s.tracking = tracking;
    auto d = DlibExtractor::create(s);
    if (!d) return d.error();
    return at_working_size(std::move(*d));
  }
  if (name == "mesh" || name == "mesh-plain") {
    MeshSettings s;
    s.tracking = tracking;
    s.eye_model = name == "mesh";  // mesh-plain: the mesh's own lids, without the eye model's cost
    auto m = MeshExtractor::create(s);
    if (!m) return m.error();
    return std::unique_ptr<FeatureExtractor>(std::move(*m));
  }
  if (name == "pfpe+dlib") {
    // The daemon's (a second thread allowed, tracking): pfpe's detections after a lost track
    // and its retries run beside dlib's answer for the frame, not before it.
    const bool concurrent = background_redetection && tracking;
    pfpe.detect_when_track_lost = !concurrent;
    auto primary = make_pfpe(pfpe);
    if (!primary) return primary.error();
    auto fallback = make_extractor("dlib", tracking, false);
    if (!fallback) return fallback.error();
    // Without tracking every frame stands alone: the primary first on each.
    return at_working_size(std::make_unique<FallbackExtractor>(std::move(*primary), std::move(*fallback),
                                                               tracking ? kFallbackRetryInterval : 1, concurrent));
  }
  return make_error(ErrorCode::not_found,
                    "extractor \"" + std::string(name) +
                        "\": known are auto, mesh, mesh-plain, pfpe, pfpe-paper, dlib and pfpe+dlib");
}

std::string_view resolve_extractor(std::string_view name, std::string_view source) {
  if (name != "auto") return name;
  // The synthetic camera films the decoder's own head, where the paper's extractor was made.
  return source.rfind("synthetic", 0) == 0 ? "pfpe" : "mesh";
}

FallbackExtractor::FallbackExtractor(std::unique_ptr<FeatureExtractor> primary,
                                     std::unique_ptr<FeatureExtractor> fallback, int retry_interval, bool concurrent)
    : primary_(std::move(primary)),
      fallback_(std::move(fallback)),
      retry_interval_(std::max(1, retry_interval)),
      concurrent_(concurrent) {
  name_ = std::string(primary_->name()) + "+" + std::string(fallback_->name());
}

void FallbackExtractor::reset() {
  primary_->reset();
  fallback_->reset();
  primary_box_.reset();
  on_fallback_ = false;
  frames_on_fallback_ = 0;
}

Result<FaceAnalysis> FallbackExtractor::analyze(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  // The fallback holds the face: it answers until the primary's next try.
  if (on_fallback_ && ++frames_on_fallback_ < retry_interval_) {
    auto b = fallback_->analyze(bgr);
    if (b) {
      b->from_fallback = true;
      return b;
    }
    if (b.error().code != ErrorCode::no_face) return b.error();
    on_fallback_ = false;  // lost there too: the primary, then a fresh fallback detection
    fallback_->reset();
  }
  frames_on_fallback_ = 0;
  if (concurrent_ && on_fallback_) return detect_beside_fallback(bgr);  // the retry
  auto a = primary_->analyze(bgr);
  if (a) {
    if (on_fallback_) fallback_->reset(), on_fallback_ = false;
    primary_box_ = a->face_box;
    return a;
  }
  if (a.error().code != ErrorCode::no_face) return a.error();
  // The primary lost a face it had at the last frame: the fallback looks there first (a
  // full frame's detection is dlib's slowest step).
  const bool lost_track = !on_fallback_ && primary_box_.has_value();
  if (lost_track && primary_box_->area() > 0) fallback_->expect_face_near(*primary_box_);
  primary_box_.reset();
  if (concurrent_ && lost_track) return detect_beside_fallback(bgr);  // its detection, now
  return take_fallback(fallback_->analyze(bgr), a.error());
}

Result<FaceAnalysis> FallbackExtractor::detect_beside_fallback(const cv::Mat& bgr) {
  // Two backends, two threads, one frame read by both.
  auto detection = std::async(std::launch::async, [this, &bgr] { return primary_->analyze(bgr); });
  auto b = fallback_->analyze(bgr);
  auto a = detection.get();
  if (a) {
    fallback_->reset();  // its answer is not taken: it forgets this frame
    on_fallback_ = false;
    primary_box_ = a->face_box;
    return a;
  }
  if (a.error().code != ErrorCode::no_face) return a.error();
  return take_fallback(std::move(b), a.error());
}

Result<FaceAnalysis> FallbackExtractor::take_fallback(Result<FaceAnalysis> b, const Error& why) {
  if (b) {
    on_fallback_ = true;
    b->from_fallback = true;
    return b;
  }
  on_fallback_ = false;
  if (b.error().code != ErrorCode::no_face) return b.error();
  return make_error(ErrorCode::no_face, std::string(primary_->name()) + ": " + why.message + "; " +
                                            std::string(fallback_->name()) + ": " + b.error().message);
}

cv::Mat draw_points(const cv::Mat& bgr, const FeaturePointSet& points) {
  cv::Mat out = bgr.clone();
  for (const auto& row : feature_point_table()) {
    if (!points.valid(row.id)) continue;
    const Vec2 p = points.at(row.id);
    // Sub-pixel circles (4 fractional bits) so a reader sees where the point really is.
    const cv::Point q(static_cast<int>(std::lround(p.x * 16)), static_cast<int>(std::lround(p.y * 16)));
    cv::circle(out, q, 2 * 16, cv::Scalar(0, 255, 0), 1, cv::LINE_AA, 4);
    cv::putText(out, std::string(1, row.letter), cv::Point(q.x / 16 + 3, q.y / 16 - 3), cv::FONT_HERSHEY_PLAIN, 0.7,
                cv::Scalar(255, 255, 0), 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace mbasic::encoder
