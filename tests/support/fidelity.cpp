#include "fidelity.hpp"

#include "mbasic/encoder/analyzer.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

namespace mbasic::testing {
namespace {

constexpr int kMaxLagFrames = 5;  // the mouth signal's lag is searched within +-5 frames
// MediaPipe's face mesh: the inner lips' midpoints (upper, lower).
constexpr std::size_t kInnerLipUpper = 13, kInnerLipLower = 14;

double distance(const Vec2& a, const Vec2& b) { return std::hypot(a.x - b.x, a.y - b.y); }
double eye_distance(const FeaturePointSet& s) {
  return distance(s.at(FeaturePointId::eye_r_outer), s.at(FeaturePointId::eye_l_outer));
}

double lid_aperture(const FeaturePointSet& s, int eye) {
  const auto upper = eye == 0 ? FeaturePointId::lid_r_upper : FeaturePointId::lid_l_upper;
  const auto lower = eye == 0 ? FeaturePointId::lid_r_lower : FeaturePointId::lid_l_lower;
  return distance(s.at(upper), s.at(lower)) / eye_distance(s);
}

nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

}  // namespace

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, q * (v.size() - 1) + 0.5))];
}

Result<cv::VideoCapture> open_clip(const std::string& file) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    return make_error(ErrorCode::not_found, "video " + file + " not found (./mbasic.sh build fetches the clips)");
  cv::VideoCapture cap(file, cv::CAP_FFMPEG);
  if (!cap.isOpened()) return make_error(ErrorCode::io_error, "video " + file + ": OpenCV cannot open it");
  return cap;
}

Result<std::optional<TrackedFace>> track_face(encoder::FeatureExtractor& x, const cv::Mat& frame) {
  auto a = x.analyze(frame);
  if (!a) {
    if (a.error().code == ErrorCode::no_face) return std::optional<TrackedFace>();
    return a.error();
  }
  if (!a->points.core_complete()) return std::optional<TrackedFace>();
  return std::optional<TrackedFace>(TrackedFace{a->points, a->mesh});
}

double mouth_opening(const TrackedFace& t) {
  const double eyes = eye_distance(t.points);
  if (t.mesh.size() > kInnerLipLower) {
    const cv::Point3f d = t.mesh[kInnerLipUpper] - t.mesh[kInnerLipLower];
    return std::hypot(d.x, d.y) / eyes;
  }
  const auto mid = [&](FeaturePointId a, FeaturePointId b) {
    const Vec2 p = t.points.at(a), q = t.points.at(b);
    return Vec2((p.x + q.x) / 2, (p.y + q.y) / 2);
  };
  return distance(mid(FeaturePointId::lip_upper_r, FeaturePointId::lip_upper_l),
                  mid(FeaturePointId::lip_lower_r, FeaturePointId::lip_lower_l)) /
         eyes;
}

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const std::size_t n = std::min(a.size(), b.size());
  if (n < 3) return std::nan("");
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= n, mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < n; ++i)
    sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : std::nan("");
}

int best_lag(const std::vector<double>& camera, const std::vector<double>& display, int max_lag) {
  int best = 0;
  double best_r = -2;
  for (int lag = -max_lag; lag <= max_lag; ++lag) {
    std::vector<double> a, b;
    for (std::size_t i = 0; i < camera.size(); ++i) {
      const long j = static_cast<long>(i) + lag;
      if (j < 0 || j >= static_cast<long>(display.size())) continue;
      a.push_back(camera[i]), b.push_back(display[static_cast<std::size_t>(j)]);
    }
    const double r = pearson(a, b);
    if (std::isfinite(r) && r > best_r) best_r = r, best = lag;
  }
  return best;
}

void FidelitySeries::add(const TrackedFace& camera, const TrackedFace& display) {
  const double eyes = eye_distance(camera.points);
  double sum = 0;
  for (std::size_t k = 0; k < kCorePointCount; ++k)
    sum += distance(camera.points.position[k], display.points.position[k]);
  errors22_.push_back(sum / kCorePointCount / eyes);
  if (!camera.mesh.empty() && camera.mesh.size() == display.mesh.size()) {
    double s = 0;
    for (std::size_t k = 0; k < camera.mesh.size(); ++k)
      s += std::hypot(camera.mesh[k].x - display.mesh[k].x, camera.mesh[k].y - display.mesh[k].y);
    errors468_.push_back(s / camera.mesh.size() / eyes);
  }
  mouth_cam_.push_back(mouth_opening(camera));
  mouth_disp_.push_back(mouth_opening(display));
  for (int e = 0; e < 2; ++e)
    lid_cam_[e].push_back(lid_aperture(camera.points, e)), lid_disp_[e].push_back(lid_aperture(display.points, e));
}

nlohmann::json FidelitySeries::summary() const {
  const auto spread = [](const std::vector<double>& v) {
    return number_or_null(quantile(v, 0.95) - quantile(v, 0.05));
  };
  return {{"frames_compared", errors22_.size()},
          {"reenactment_error_median", number_or_null(quantile(errors22_, 0.5))},
          {"reenactment_error_p90", number_or_null(quantile(errors22_, 0.9))},
          {"reenactment_error_468_median", number_or_null(quantile(errors468_, 0.5))},
          {"reenactment_error_468_p90", number_or_null(quantile(errors468_, 0.9))},
          {"mouth_opening_correlation", number_or_null(pearson(mouth_cam_, mouth_disp_))},
          {"mouth_lag_frames", best_lag(mouth_cam_, mouth_disp_, kMaxLagFrames)},
          {"lid_aperture_correlation",
           {number_or_null(pearson(lid_cam_[0], lid_disp_[0])), number_or_null(pearson(lid_cam_[1], lid_disp_[1]))}},
          // How much the camera's signals move at all: a correlation of a still signal is noise.
          {"mouth_opening_range_camera", spread(mouth_cam_)},
          {"lid_aperture_range_camera", {spread(lid_cam_[0]), spread(lid_cam_[1])}}};
}

}  // namespace mbasic::testing
