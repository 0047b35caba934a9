#pragma once
// The Cramer-Rao bound of the 20 parameters from points in an image (synth_points.cpp): the
// inverse of the Fisher information A'A / sigma^2 of the image coordinates of the 23 feature
// points (the 22 and the chin) and of `extra` skin vertices (A: their derivatives by central differences of the
// forward model and the projection), over the 20 parameters (pose known) or 20 + 6 (small
// rotations about the camera axes and the translation). Empty where the points do not
// identify the unknowns.
#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/face_model.hpp"

namespace mbasic::bench {

cv::Mat cramer_rao_covariance(const FaceModel& face, const PinholeCamera& camera, const SynthesisParams& params,
                              const HeadPose& pose, const std::vector<std::uint32_t>& extra, bool pose_known,
                              double sigma_px);

}  // namespace mbasic::bench
