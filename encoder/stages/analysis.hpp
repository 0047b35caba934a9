#pragma once
// The capture pipeline's analysis: the extractor's points (undistorted by the camera's
// intrinsics), or the synthetic camera's own (--extractor truth); and the session's camera.
#include <memory>
#include <optional>
#include <string>

#include "mbasic/common/camera.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/camera_intrinsics.hpp"
#include "mbasic/encoder/command_line.hpp"
#include "mbasic/encoder/frame_source.hpp"

namespace mbasic::encoder {

struct AnalysisSettings {
  std::string extractor;    // --extractor (resolved: mesh, pfpe, ..., truth)
  bool tracking = true;     // not --no-tracking
  std::string camera_file;  // --camera
  double hfov_deg = 0;      // --hfov
  static AnalysisSettings from(const EncoderOptions& o) {
    return {o.extractor, !o.no_tracking, o.camera_file, o.hfov_deg};
  }
};

class AnalysisStage {
 public:
  static Result<AnalysisStage> create(const AnalysisSettings& s);
  Result<FeaturePointSet> analyze(const CapturedFrame& f);
  // The session's camera for frames of `size`: --camera's (scaled to the size), --hfov's, or a
  // focal length of one frame width.
  PinholeCamera camera_for(cv::Size size) const;
  Result<CameraIntrinsics> intrinsics_for(cv::Size size) const;
  // The calibration's frames are not the stream's: the track starts again.
  void reset() {
    if (extractor_) extractor_->reset();
  }
  bool from_fallback() const { return from_fallback_; }  // pfpe+dlib: dlib answered the last analysis

 private:
  bool use_truth_ = false;
  std::optional<CameraIntrinsics> intrinsics_;        // --camera
  double hfov_deg_ = 0;                               // --hfov
  std::optional<CameraIntrinsics> frame_intrinsics_;  // for the frames' size
  std::unique_ptr<FeatureExtractor> extractor_;
  bool from_fallback_ = false;
};

}  // namespace mbasic::encoder
