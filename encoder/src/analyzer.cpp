#include "mbasic/encoder/analyzer.hpp"

#include <opencv2/imgproc.hpp>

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

Result<std::unique_ptr<FeatureExtractor>> make_extractor(std::string_view name, bool tracking, bool background_redetection) {
  if (name == "pfpe" || name == "pfpe-paper") {
    PfpeSettings s;
    s.tracking = tracking;
    s.background_redetection = background_redetection;
    if (name == "pfpe-paper") s.eye_cascade_path.clear();  // the paper's steps alone
    auto pfpe = std::make_unique<PfpeExtractor>(s);
    if (!s.eye_cascade_path.empty() && !pfpe->eye_detector_loaded())
      return make_error(ErrorCode::not_found, std::string("pfpe: OpenCV's eye cascade ") + s.eye_cascade_path +
                                                  " cannot be loaded (Debian's opencv-data installs it)");
    return std::unique_ptr<FeatureExtractor>(std::move(pfpe));
  }
  if (name == "dlib") {
    DlibSettings s;
    s.tracking = tracking;
    auto d = DlibExtractor::create(s);
    if (!d) return d.error();
    return std::unique_ptr<FeatureExtractor>(std::move(*d));
  }
  return make_error(ErrorCode::not_found, "extractor \"" + std::string(name) + "\": known are pfpe, pfpe-paper and dlib");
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
