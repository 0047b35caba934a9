#pragma once
// Real photographs for evaluating the extractors: every face dlib finds in a photograph,
// cropped so the face sits at the centre and covers about a sixth of the crop (the paper's
// assumptions (a) and (b)), with dlib's landmarks mapped onto the 22 as the reference.
// Shared by mbasic-bench analyzer and the analyzer's tests.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::test {

struct RealFace {
  std::string image;             // the photograph's file name
  cv::Mat crop;                  // 400x400 BGR
  FeaturePointSet reference;     // dlib's landmarks on the full photograph, in crop pixels
  double centre_x_fraction = 0;  // the face's centre across the photograph, 0 (left) to 1
};

inline constexpr int kRealCropSize = 400;

// Every face `dlib` finds in the photograph `file`, cropped.
Result<std::vector<RealFace>> real_faces_in(encoder::DlibExtractor& dlib, const std::string& file);

// The mean distance of the 22 points from the reference's, over the reference's distance
// between the outer eye corners (NME). Both sets must hold the 22.
double normalised_mean_error(const FeaturePointSet& points, const FeaturePointSet& reference);

}  // namespace mbasic::test
