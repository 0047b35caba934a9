#include "calibration.hpp"

#include <algorithm>
#include <optional>

#include <opencv2/imgcodecs.hpp>

namespace mbasic::encoder {
namespace {

// The speaker's neutral face: per point, the median over the calibration frames where it was
// found in most of them.
FeaturePointSet median_points(const std::vector<FeaturePointSet>& sets) {
  FeaturePointSet out;
  for (std::size_t k = 0; k < kMaxPointCount; ++k) {
    std::vector<double> xs, ys;
    for (const auto& s : sets)
      if (s.valid(static_cast<FeaturePointId>(k))) xs.push_back(s.position[k].x), ys.push_back(s.position[k].y);
    if (xs.size() * 2 <= sets.size() || xs.empty()) continue;
    std::nth_element(xs.begin(), xs.begin() + static_cast<std::ptrdiff_t>(xs.size() / 2), xs.end());
    std::nth_element(ys.begin(), ys.begin() + static_cast<std::ptrdiff_t>(ys.size() / 2), ys.end());
    out.set(static_cast<FeaturePointId>(k), Vec2(xs[xs.size() / 2], ys[ys.size() / 2]));
  }
  return out;
}

// How far the points move over sets[first, first + n): the largest range of any coordinate
// of any point valid in all of them.
double points_spread(const std::vector<FeaturePointSet>& sets, std::size_t first, std::size_t n) {
  double spread = 0;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
    bool all = true;
    for (std::size_t i = first; i < first + n; ++i) {
      if (!sets[i].valid(static_cast<FeaturePointId>(k))) {
        all = false;
        break;
      }
      const Vec2 p = sets[i].position[k];
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    if (all) spread = std::max({spread, x1 - x0, y1 - y0});
  }
  return spread;
}

constexpr double kSteadyPx = 2.0;
constexpr int kNeutralJpegQuality = 90;
constexpr std::size_t kMaxNeutralJpegBytes = 400 * 1024;  // under the control channel's cap

}  // namespace

Result<CalibrationOutcome> calibrate(FrameSource& source, AnalysisStage& analysis, const CalibrationSettings& s) {
  CalibrationOutcome out;
  std::vector<CapturedFrame>& held = out.held;
  std::vector<FeaturePointSet> face_sets;
  std::vector<std::size_t> face_at;  // index into held of each face frame
  std::optional<std::size_t> steady_start;
  const auto n_cal = static_cast<std::size_t>(s.frames);
  for (int i = 0; i < s.frames * 4 && !steady_start; ++i) {
    auto f = source.next();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      continue;
    }
    if (auto a = analysis.analyze(*f)) {
      face_sets.push_back(*a);
      face_at.push_back(held.size());
      if (face_sets.size() >= n_cal && points_spread(face_sets, face_sets.size() - n_cal, n_cal) <= kSteadyPx)
        steady_start = face_sets.size() - n_cal;
    }
    held.push_back(std::move(*f));
  }
  if (!steady_start && face_sets.size() >= n_cal) {
    double best = 1e30;
    for (std::size_t w = 0; w + n_cal <= face_sets.size(); ++w)
      if (const double spread = points_spread(face_sets, w, n_cal); spread < best) best = spread, steady_start = w;
  }
  std::vector<FeaturePointSet> neutral_sets;
  cv::Mat neutral_frame;  // the calibration's first frame: the decoders' texture
  if (steady_start) {
    neutral_sets.assign(face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start),
                        face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start + n_cal));
    neutral_frame = held[face_at[*steady_start]].bgr.clone();
  } else if (!face_sets.empty()) {
    neutral_sets = face_sets;
    neutral_frame = held[face_at.front()].bgr.clone();
  }
  if (held.empty()) return make_error(ErrorCode::unavailable, "the source gave no frames");
  protocol::Calibration& calibration = out.calibration;
  const cv::Size size = held.front().bgr.size();
  const PinholeCamera cam = source.camera().value_or(analysis.camera_for(size));
  calibration.fx = cam.fx();
  calibration.fy = cam.fy();
  calibration.cx = cam.cx();
  calibration.cy = cam.cy();
  calibration.width = static_cast<std::uint16_t>(size.width);
  calibration.height = static_cast<std::uint16_t>(size.height);
  calibration.neutral = median_points(neutral_sets);
  if (!s.irises) {
    calibration.neutral.clear(FeaturePointId::iris_r);
    calibration.neutral.clear(FeaturePointId::iris_l);
  }
  if (s.send_neutral_frame && !neutral_frame.empty()) {
    std::vector<std::uint8_t> jpeg;
    if (cv::imencode(".jpg", neutral_frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, kNeutralJpegQuality}) &&
        jpeg.size() < kMaxNeutralJpegBytes)
      calibration.jpeg = jpeg;
  }
  return out;
}

}  // namespace mbasic::encoder
