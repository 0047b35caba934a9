#pragma once
// The reenactment measures (mbasic-bench fidelity, mbasic-loopback on a file source): the
// same tracker's answer on a camera frame and on the display's frame of it, frame by frame,
// summarised as docs/benchmarks.md ("Fidelity on real video") defines them.
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::encoder {
class FeatureExtractor;
}

namespace mbasic::testing {

// One tracker answer: the 22 (+ chin) points, and the face mesh's 468 vertices when the
// tracker has them (empty otherwise).
struct TrackedFace {
  FeaturePointSet points;
  std::vector<cv::Point3f> mesh;
};

// A real clip for reading: not_found (with where the set-up puts the clips) or io_error.
Result<cv::VideoCapture> open_clip(const std::string& file);

// The tracker's whole face on a frame: none where it finds no face or misses some of the 22;
// its other errors (a bad frame) as errors.
Result<std::optional<TrackedFace>> track_face(encoder::FeatureExtractor& tracker, const cv::Mat& frame);

class FidelitySeries {
 public:
  // One frame the tracker found a whole face in on both sides.
  void add(const TrackedFace& camera, const TrackedFace& display);
  std::size_t size() const noexcept { return errors22_.size(); }
  // reenactment_error_median/_p90 (22 points; _468_ the mesh's), mouth_opening_correlation,
  // lid_aperture_correlation [right, left], mouth_lag_frames, and the camera signals'
  // 5-95% ranges (mouth_opening_range_camera, lid_aperture_range_camera).
  nlohmann::json summary() const;

 private:
  std::vector<double> errors22_, errors468_, mouth_cam_, mouth_disp_;
  std::vector<double> lid_cam_[2], lid_disp_[2];
};

// The mouth's opening over the outer-eye distance: the mesh's inner-lip midpoints (vertices
// 13, 14) where there is a mesh, else the lip points' midpoints.
double mouth_opening(const TrackedFace& f);
// The q-quantile (nearest rank, rounded); NaN for no samples.
double quantile(std::vector<double> v, double q);
// Pearson's correlation; NaN for fewer than 3 samples or a constant signal.
double pearson(const std::vector<double>& a, const std::vector<double>& b);
// The lag in samples (display behind camera, positive) of the best correlation within +-max_lag.
int best_lag(const std::vector<double>& camera, const std::vector<double>& display, int max_lag);

}  // namespace mbasic::testing
