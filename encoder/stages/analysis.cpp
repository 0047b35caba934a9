#include "analysis.hpp"

namespace mbasic::encoder {

Result<AnalysisStage> AnalysisStage::create(const AnalysisSettings& s) {
  AnalysisStage a;
  a.use_truth_ = s.extractor == "truth";
  if (!s.camera_file.empty()) {
    auto c = load_camera_file(s.camera_file);
    if (!c) return c.error();
    a.intrinsics_ = *c;
  }
  a.hfov_deg_ = s.hfov_deg;
  // The daemon re-detects beside the tracking: a frame's latency is the tracking search's.
  // None at all for the truth.
  if (!a.use_truth_) {
    auto made = make_extractor(s.extractor, s.tracking, true);
    if (!made) return made.error();
    a.extractor_ = std::move(*made);
  }
  return a;
}

Result<FeaturePointSet> AnalysisStage::analyze(const CapturedFrame& f) {
  from_fallback_ = false;
  if (use_truth_) {
    if (!f.truth) return make_error(ErrorCode::invalid_argument, "--extractor truth: the source has no truth");
    return f.truth->points;
  }
  auto a = extractor_->analyze(f.bgr);
  if (!a) return a.error();
  from_fallback_ = a->from_fallback;
  if (!frame_intrinsics_ || frame_intrinsics_->size != f.bgr.size()) {
    auto c = intrinsics_for(f.bgr.size());
    if (!c) return c.error();
    frame_intrinsics_ = *c;
  }
  return undistort_points(a->points, *frame_intrinsics_);
}

PinholeCamera AnalysisStage::camera_for(cv::Size size) const {
  if (auto c = intrinsics_for(size)) {
    if (auto p = pinhole_of(*c, size)) return *p;
  }
  return PinholeCamera::create(size.width, size.width, size.height).value();
}

Result<CameraIntrinsics> AnalysisStage::intrinsics_for(cv::Size size) const {
  if (intrinsics_) return intrinsics_for_frame(*intrinsics_, size);
  if (hfov_deg_ > 0) return intrinsics_from_hfov(hfov_deg_, size);
  CameraIntrinsics none;
  none.fx = none.fy = size.width, none.cx = size.width / 2.0, none.cy = size.height / 2.0;
  none.size = size;
  return none;
}

}  // namespace mbasic::encoder
