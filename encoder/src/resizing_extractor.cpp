// ResizingExtractor: a backend made for 640x480 fed frames of any size.
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::encoder {

void shrink(const cv::Mat& in, cv::Mat& out, cv::Mat& scratch, cv::Size size) {
  // OpenCV's area filter is fast for exact halves (0.23 ms for 1280x720 here) and slow
  // otherwise (3.6 ms for 1920x1080 by three): halve while a half is still at least the
  // target, then the rest (less than 2x) bilinear.
  const cv::Mat* src = &in;
  while (src->cols >= 2 * size.width && src->rows >= 2 * size.height) {
    cv::Mat& dst = src == &scratch ? out : scratch;
    cv::resize(*src, dst, cv::Size(src->cols / 2, src->rows / 2), 0, 0, cv::INTER_AREA);
    src = &dst;
  }
  if (src->size() == size) {
    if (src != &out) src->copyTo(out);
    return;
  }
  cv::Mat tmp;
  cv::resize(*src, src == &out ? tmp : out, size, 0, 0, cv::INTER_LINEAR);
  if (src == &out) out = tmp;
}

ResizingExtractor::ResizingExtractor(std::unique_ptr<FeatureExtractor> inner, int max_width)
    : inner_(std::move(inner)), max_width_(max_width > 0 ? max_width : 1) {}

void ResizingExtractor::expect_face_near(const cv::Rect& box) {
  const double k = 1.0 / scale_;
  inner_->expect_face_near(cv::Rect(static_cast<int>(box.x * k), static_cast<int>(box.y * k),
                                    static_cast<int>(box.width * k), static_cast<int>(box.height * k)));
}

Result<FaceAnalysis> ResizingExtractor::analyze(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  if (bgr.cols <= max_width_) {
    scale_ = 1.0;
    return inner_->analyze(bgr);
  }
  const int h = std::max(1, static_cast<int>(std::lround(static_cast<double>(bgr.rows) * max_width_ / bgr.cols)));
  shrink(bgr, small_, halved_, cv::Size(max_width_, h));
  scale_ = static_cast<double>(bgr.cols) / max_width_;
  auto a = inner_->analyze(small_);
  if (!a) return a;
  // Pixel centres: working pixel u covers frame pixels [u * s, (u + 1) * s).
  const auto back = [&](Vec2 p) { return (p + 0.5) * scale_ - 0.5; };
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if ((a->points.valid_mask >> i) & 1u) a->points.position[i] = back(a->points.position[i]);
  const auto& b = a->face_box;
  a->face_box = cv::Rect(static_cast<int>(b.x * scale_), static_cast<int>(b.y * scale_),
                         static_cast<int>(b.width * scale_), static_cast<int>(b.height * scale_));
  for (auto& p : a->mesh) {
    const Vec2 q = back(Vec2{p.x, p.y});
    p = {static_cast<float>(q.x), static_cast<float>(q.y), static_cast<float>(p.z * scale_)};
  }
  return a;
}

}  // namespace mbasic::encoder
