// BlazeFace's post-processing: the anchors of MediaPipe's SSD scheme for the 128 x 128 front
// model, the decoding of its regressions, and its weighted non-maximum suppression.
#include <algorithm>
#include <cmath>

#include "mbasic/encoder/mesh.hpp"

namespace mbasic::encoder {

namespace {
// MediaPipe's face_detection_short_range anchors: strides 8, 16, 16, 16 on a 128 x 128 input;
// each stride's layer gives 2 anchors per cell (aspect ratio 1 and the interpolated scale), and
// consecutive layers of one stride share a grid.
constexpr int kInputSize = 128;
constexpr std::array<int, 4> kStrides{8, 16, 16, 16};
constexpr int kAnchorsPerLayer = 2;
// MediaPipe clips the logits before its sigmoid.
constexpr float kScoreClip = 100.0f;
constexpr int kValuesPerAnchor = 16;  // box (4) + 6 key points (12)
}  // namespace

std::vector<Anchor> blazeface_front_anchors() {
  std::vector<Anchor> anchors;
  std::size_t layer = 0;
  while (layer < kStrides.size()) {
    const int stride = kStrides[layer];
    std::size_t same = layer;
    while (same < kStrides.size() && kStrides[same] == stride) ++same;
    const int per_cell = kAnchorsPerLayer * static_cast<int>(same - layer);
    const int grid = kInputSize / stride;
    for (int y = 0; y < grid; ++y)
      for (int x = 0; x < grid; ++x)
        for (int k = 0; k < per_cell; ++k)
          anchors.push_back({(static_cast<float>(x) + 0.5f) / static_cast<float>(grid),
                             (static_cast<float>(y) + 0.5f) / static_cast<float>(grid)});
    layer = same;
  }
  return anchors;
}

std::vector<FaceDetection> decode_blazeface(std::span<const float> raw_scores, std::span<const float> raw_boxes,
                                            std::span<const Anchor> anchors, float input_size, float min_score) {
  std::vector<FaceDetection> out;
  if (raw_scores.size() != anchors.size() || raw_boxes.size() != anchors.size() * kValuesPerAnchor || input_size <= 0)
    return out;
  for (std::size_t i = 0; i < anchors.size(); ++i) {
    const float logit = std::clamp(raw_scores[i], -kScoreClip, kScoreClip);
    const float score = 1.0f / (1.0f + std::exp(-logit));
    if (!(score >= min_score)) continue;
    const float* r = raw_boxes.data() + i * kValuesPerAnchor;
    const Anchor& a = anchors[i];
    const float cx = a.x + r[0] / input_size, cy = a.y + r[1] / input_size;
    const float w = r[2] / input_size, h = r[3] / input_size;
    if (!(w > 0 && h > 0) || !std::isfinite(cx) || !std::isfinite(cy)) continue;
    FaceDetection d;
    d.score = score;
    d.box = {cx - w / 2, cy - h / 2, w, h};
    for (std::size_t k = 0; k < d.keypoints.size(); ++k)
      d.keypoints[k] = {a.x + r[4 + 2 * k] / input_size, a.y + r[5 + 2 * k] / input_size};
    out.push_back(d);
  }
  return out;
}

float box_iou(const cv::Rect2f& a, const cv::Rect2f& b) noexcept {
  const float inter = (a & b).area();
  const float uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0f;
}

std::vector<FaceDetection> weighted_nms(std::vector<FaceDetection> candidates, float iou) {
  std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.score > b.score; });
  std::vector<FaceDetection> out;
  std::vector<bool> taken(candidates.size(), false);
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    if (taken[i]) continue;
    // The cluster's members, by score: a weighted mean of their boxes and key points.
    float total = 0;
    cv::Point2f tl{0, 0}, br{0, 0};
    std::array<cv::Point2f, 6> kp{};
    for (std::size_t j = i; j < candidates.size(); ++j) {
      if (taken[j] || box_iou(candidates[i].box, candidates[j].box) <= iou) continue;
      taken[j] = true;
      const auto& c = candidates[j];
      total += c.score;
      tl += c.score * c.box.tl();
      br += c.score * c.box.br();
      for (std::size_t k = 0; k < kp.size(); ++k) kp[k] += c.score * c.keypoints[k];
    }
    FaceDetection merged = candidates[i];  // the best one's score, as MediaPipe keeps it
    if (total > 0) {
      merged.box = cv::Rect2f(tl / total, br / total);
      for (std::size_t k = 0; k < kp.size(); ++k) merged.keypoints[k] = kp[k] / total;
    }
    out.push_back(merged);
  }
  return out;
}

}  // namespace mbasic::encoder
