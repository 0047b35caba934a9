#pragma once
// Test support: the second judge of the displayed face. dlib's HOG face detector and its
// 68-point shape predictor (Debian's libdlib-data), run on camera frames and on the display's
// frames alike, with the cascade's answer kept at sub-pixel precision (dlib's own
// full_object_detection rounds each point to a whole pixel: 0.3 px of noise on a 100 px eye
// distance, the size of a small brow movement). The system never runs it when it judges
// (the fidelity bench refuses a dlib-based extractor beside it).
#include <array>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core/mat.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::testing {

struct JudgedFace {
  std::array<Vec2, 68> landmarks;  // iBUG's 68, frame pixels
  FeaturePointSet points;          // the 22 + chin from them (../shared/FEATURE-POINTS.md)
};

class DlibJudge {
 public:
  // The model file (default: Debian's); an error when it is missing or not a shape predictor.
  static Result<DlibJudge> create(const std::string& model_path = {});
  DlibJudge(DlibJudge&&) noexcept;
  DlibJudge& operator=(DlibJudge&&) noexcept;
  ~DlibJudge();

  // The face on a BGR frame: the detector near the last face first (a crop around it), the
  // whole frame when that finds none; the face nearest the centre of several. None: no face.
  Result<std::optional<JudgedFace>> judge(const cv::Mat& bgr);
  // Forgets the last face (a new clip).
  void reset();

 private:
  struct Impl;
  explicit DlibJudge(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mbasic::testing
